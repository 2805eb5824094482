"""What a run leaves: its directory, lock, summary, report, plots, TensorBoard logs."""
