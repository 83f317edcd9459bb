"""Benchmarks of bff_jax, and the PyTorch twin of its network. Never imported by the library."""
