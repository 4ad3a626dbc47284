"""The NLP: the transcription of the problem, its constraint rows and bounds, the structured
derivatives, the compiled functions and the IPOPT stage."""
