"""Many runs: one planner of seeds x teachers x presets x variations, executors,
aggregation and statistics."""
