"""The independent verification: plants that share no code with the NLP model, the sampled closed
loop and its figures."""
