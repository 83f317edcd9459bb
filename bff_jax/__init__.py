"""Bayesian Floor Field maps of dynamics in JAX.

The names here are the numerical core (grid, direction bins, counts, the
Dirichlet posterior and the `DirichletMap` pytree, the metric and its curves)
and the readers and writers of `bff_jax.io`. The prior network is in
`bff_jax.prior` (flax, optax, orbax), the shipped networks in
`bff_jax.pretrained`, the `bff` command in `bff_jax.cli`.

Every name is imported when first used (`from bff_jax import posterior`
works as usual): `import bff_jax` alone loads neither JAX nor NumPy, so the
command line answers `--help` at once.
"""

from __future__ import annotations

import importlib
import sys
import types

# The module that defines each public name.
_MODULES = {
    "bff_jax.cliff_maps": (
        "CliffMap",
        "cliff_from_probabilities",
        "cliff_prior",
        "cliff_to_grid",
        "observation_likelihood",
        "wrapped_normal_bins",
    ),
    "bff_jax.defaults": ("DEFAULT_ALPHA",),
    "bff_jax.directions": ("bin_centres", "bin_vectors", "direction_bins"),
    "bff_jax.dirichlet": ("DirichletMap",),
    "bff_jax.errors": ("BffError", "ConfigError", "FormatError", "InputError"),
    "bff_jax.floor_field": ("count_outside", "cumulative_counts", "floor_field", "transition_counts"),
    "bff_jax.grid": ("Grid",),
    "bff_jax.io.cliff": ("read_cliff", "read_cliff_csv", "read_cliff_xml", "write_cliff_csv", "write_cliff_xml"),
    "bff_jax.io.maps": ("OccupancyMap", "read_ros_map", "write_ros_map"),
    "bff_jax.io.tracks": (
        "Tracks",
        "iter_atc_raw_csv",
        "iter_curated_csv",
        "iter_headerless_csv",
        "read_atc_raw_csv",
        "read_atc_subsampled",
        "read_curated_csv",
        "read_headerless_csv",
        "read_kth_csv",
        "write_curated_csv",
    ),
    "bff_jax.likelihood": (
        "Curves",
        "LikelihoodReport",
        "average_likelihood",
        "curves_from_counts",
        "likelihood_curves",
        "likelihood_report",
        "percent_of_range",
        "sample_sizes",
    ),
    "bff_jax.heldout": ("HeldoutCurves", "heldout_curves", "people_sizes", "split_people"),
    "bff_jax.scores": ("ScoreReport", "brier_score", "log_score", "score_report", "scores_from_counts"),
    "bff_jax.periods": ("all_day_maps", "fit_period_alphas", "hierarchical_posterior", "period_counts", "period_index"),
    "bff_jax.posterior": ("dirichlet_posterior_mean", "posterior", "uniform_prior"),
    "bff_jax.streaming": ("StreamedCounts", "stream_counts", "stream_curves"),
    "bff_jax.trajectories": ("motion_angles_from_positions", "speeds_from_positions"),
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'bff_jax' has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module type: a submodule named as a public function (`posterior`, `floor_field`) does not
    take the function's place when it is imported, as it would on a plain module."""

    def __setattr__(self, name: str, value) -> None:
        if name in _WHERE and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
