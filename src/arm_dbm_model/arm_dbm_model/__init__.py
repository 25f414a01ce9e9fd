"""Data-based models: SRIV, structure search, SDP models, inversion and the DBM feedforward node."""
