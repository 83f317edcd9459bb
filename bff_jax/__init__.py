"""Bayesian Floor Field maps of dynamics in JAX.

The names here are the numerical core (grid, direction bins, counts, the
Dirichlet posterior and the `DirichletMap` pytree, the metric and its curves) and the readers of
`bff_jax.io`. The prior network is in `bff_jax.prior` (flax, optax, orbax),
the experiments, figures and the `bff` command in `bff_jax.app`; importing
this package loads neither.
"""

from bff_jax.cliff_maps import (
    CliffMap,
    cliff_from_probabilities,
    cliff_prior,
    cliff_to_grid,
    observation_likelihood,
    wrapped_normal_bins,
)
from bff_jax.directions import bin_centres, bin_vectors, direction_bins
from bff_jax.dirichlet import DEFAULT_ALPHA, DirichletMap
from bff_jax.floor_field import count_outside, cumulative_counts, floor_field, transition_counts
from bff_jax.grid import Grid
from bff_jax.io.cliff import read_cliff, read_cliff_csv, read_cliff_xml, write_cliff_csv, write_cliff_xml
from bff_jax.io.maps import OccupancyMap, read_ros_map, write_ros_map
from bff_jax.io.tracks import (
    Tracks,
    iter_atc_raw_csv,
    iter_curated_csv,
    iter_headerless_csv,
    read_atc_raw_csv,
    read_atc_subsampled,
    read_curated_csv,
    read_headerless_csv,
    read_kth_csv,
    write_curated_csv,
)
from bff_jax.likelihood import (
    Curves,
    LikelihoodReport,
    average_likelihood,
    curves_from_counts,
    likelihood_curves,
    likelihood_report,
    percent_of_range,
    sample_sizes,
)
from bff_jax.periods import all_day_maps, fit_period_alphas, hierarchical_posterior, period_counts, period_index
from bff_jax.posterior import dirichlet_posterior_mean, posterior, uniform_prior
from bff_jax.streaming import StreamedCounts, stream_counts, stream_curves
from bff_jax.trajectories import motion_angles_from_positions, speeds_from_positions

__all__ = [
    "DEFAULT_ALPHA",
    "CliffMap",
    "Curves",
    "DirichletMap",
    "Grid",
    "LikelihoodReport",
    "OccupancyMap",
    "StreamedCounts",
    "Tracks",
    "all_day_maps",
    "average_likelihood",
    "bin_centres",
    "bin_vectors",
    "cliff_from_probabilities",
    "cliff_prior",
    "cliff_to_grid",
    "count_outside",
    "cumulative_counts",
    "curves_from_counts",
    "direction_bins",
    "dirichlet_posterior_mean",
    "fit_period_alphas",
    "floor_field",
    "hierarchical_posterior",
    "iter_atc_raw_csv",
    "iter_curated_csv",
    "iter_headerless_csv",
    "likelihood_curves",
    "likelihood_report",
    "motion_angles_from_positions",
    "observation_likelihood",
    "percent_of_range",
    "period_counts",
    "period_index",
    "posterior",
    "read_atc_raw_csv",
    "read_atc_subsampled",
    "read_cliff",
    "read_cliff_csv",
    "read_cliff_xml",
    "read_curated_csv",
    "read_headerless_csv",
    "read_kth_csv",
    "read_ros_map",
    "sample_sizes",
    "speeds_from_positions",
    "stream_counts",
    "stream_curves",
    "transition_counts",
    "uniform_prior",
    "wrapped_normal_bins",
    "write_cliff_csv",
    "write_cliff_xml",
    "write_curated_csv",
    "write_ros_map",
]
