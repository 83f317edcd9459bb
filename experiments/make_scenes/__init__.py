"""Regenerate the embedded default data: a simulated mall (two days) and library."""
