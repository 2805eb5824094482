"""One run: Model 1 and Model 2, the plan, the loop, lock-step, checkpoints."""
