"""Simulated scenes for the embedded default: floor plans, rasterisation, JuPedSim crowds.

Needs the optional `scenes` dependencies (shapely, and jupedsim installed with
--no-deps); see the README. The rest of bff_jax does not import this package.
"""
