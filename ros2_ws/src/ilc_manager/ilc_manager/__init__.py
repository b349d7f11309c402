"""ILC manager: learning memory, Table II metrics, experiment runners and node."""
