"""Finite-element inverse dynamics (section 4, corrected), motor model eq. 18-19, FEM feedforward node."""
