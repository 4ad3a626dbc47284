"""The control law's form: the polynomial basis in the state and the exported gain table."""
