"""Benchmarks at the paper's scale: `python -m benchmarks.bench [--preset P] [--set sections=core,network]`."""
