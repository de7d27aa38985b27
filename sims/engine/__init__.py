"""What runs: the model, the closed loops, batches of members, and `run_scenario` (one run, end to end)."""
