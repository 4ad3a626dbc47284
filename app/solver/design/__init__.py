"""The controller design: the tracking gains from the NLP solution (Galerkin, Riccati) and the tracking stages."""
