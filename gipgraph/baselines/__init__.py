"""The paper's own optimiser, kept as the baseline to beat."""
