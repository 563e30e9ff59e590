"""Experiments: the YAML spec, its loader and error wording, sweeps, building and running
plans of many runs on executors, and aggregation of their results."""
