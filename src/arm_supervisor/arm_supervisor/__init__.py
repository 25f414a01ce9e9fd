"""Open-loop supervisor, joint servo, recorder, replay, echo and the FEM-vs-DBM comparison report."""
