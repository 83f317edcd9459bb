"""`bff update`: the Bayesian update of a prior or a posterior with observed tracks (counts add up)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bff_jax.cli import options, periods
from bff_jax.errors import ConfigError, InputError

OUTPUT_SUFFIXES = ("_uncertainty.png",)  # beside OUT.png, with --png


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("update", help="Bayesian update of a prior or a posterior with observed tracks (counts add up)")
    p.add_argument("--prior", required=True, help="prior or posterior model file (.npz)")
    options.add_tracks(p)
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--alpha",
        type=options.non_negative,
        help="concentration, in pseudo-observations (default: the one in the --prior file)",
    )
    group.add_argument(
        "--fit-alpha",
        action="store_true",
        help="refit alpha by empirical Bayes on all the counts, old and new (with a weak prior around 5; held out, "
        "the fixed default did better on most real scenes: docs/scores.md)",
    )
    group.add_argument(
        "--fit-alpha-people",
        action="store_true",
        help="refit alpha on effective counts (each person once per cell; held out, the better of the two fits "
        "on the real scenes, but still below the fixed default on most: docs/scores.md), stored per cell",
    )
    p.add_argument("--out", required=True, help="posterior model file to write (.npz)")
    p.add_argument("--png", action="store_true", help="also write OUT.png and OUT_uncertainty.png")
    p.add_argument("--map", help="ROS map YAML drawn under the PNGs (default: none)")
    p.add_argument(
        "--csv",
        type=options.suffixed(".csv", "export"),
        help="also export x, y (metres), p0..p7 to this CSV (default: none)",
    )
    periods.add_arguments(p)
    return p


def run(args) -> list[Path]:
    import numpy as np

    from bff_jax.floor_field import transition_counts
    from bff_jax.io.maps import read_ros_map
    from bff_jax.io.model_file import export_csv, load_model, save_model

    periods.check_options(args)
    if args.map is not None and not args.png:
        raise ConfigError("--map: only with --png (the map is drawn under the figures)")
    model = load_model(args.prior)
    tracks = options.read_tracks(args)
    occupancy = read_ros_map(args.map) if args.png and args.map else None  # read before anything is written
    if occupancy is not None:
        options.warn_if_apart(args.map, occupancy, model.grid)
    before = model.n_observations
    origin = "a prior" if before == 0 else f"a posterior with {before:,} observations already in"
    print(f"{args.prior}: {origin}, alpha {options.alpha_text(model.dirichlet.alpha)}")
    counts = np.asarray(transition_counts(model.grid, tracks.x, tracks.y, tracks.motion_angle, model.k))
    n_inside = int(counts.sum())
    if n_inside == 0:
        raise options.off_grid(args, tracks, model.grid)
    try:
        updated = model.dirichlet.update(counts)
    except InputError as err:
        raise InputError(f"{args.tracks}: cannot add its counts to {args.prior}: {err}") from None
    people = _people_after(model, tracks, args)
    updated, how = _with_alpha(args, updated, people, before + n_inside)
    step = {
        "tracks": str(args.tracks),
        "observations": len(tracks),
        "observations_on_grid": n_inside,
        "dropped_non_finite": tracks.n_dropped,
        "dropped_slow": tracks.n_slow,
        "min_speed": args.min_speed,
        "alpha": np.asarray(updated.alpha).tolist(),
        "alpha_fitted": "counts" if args.fit_alpha else "people" if args.fit_alpha_people else False,
    }
    cells = dict(model.cells) | ({"people": people} if people is not None else {})
    save_model(args.out, updated, model.grid, periods.with_step(model.provenance, step), cells=cells)
    print(
        f"alpha {options.alpha_text(updated.alpha)} ({how}); {n_inside:,} of {len(tracks):,} observations on the "
        f"grid; {before + n_inside:,} in the posterior"
    )
    written = [Path(args.out)]
    if args.period is not None:
        written += periods.update_periods(args, model, tracks, updated.alpha, step)
    else:
        periods.warn_stale(Path(args.out), [])
    if args.png:
        written += _pngs(updated, model.grid, occupancy, Path(args.out))
    if args.csv:
        written.append(export_csv(load_model(args.out), args.csv))
    return written


def _with_alpha(args, updated, people, total: int):
    """(the updated map with the alpha the options ask for, how it was chosen)."""
    from bff_jax.alpha import fit_alpha

    if args.fit_alpha:
        how = f"refitted by empirical Bayes on all {total:,} observations"
        return updated.with_alpha(fit_alpha(updated.prior, updated.counts)), how
    if args.fit_alpha_people:
        updated, global_alpha = _effective_alpha(updated, people)
        how = (
            f"alpha {global_alpha:.4g} fitted on effective counts (each person once per cell), "
            "stored per cell as alpha N / P"
        )
        return updated, how
    if args.alpha is not None:
        return updated.with_alpha(args.alpha), "given by --alpha"
    return updated, f"kept from {args.prior}"


def _people_after(model, tracks, args):
    """People seen per cell, the file's (a prior starts at none) plus the tracks'; None when the file
    holds counts without them (made before people were kept), which `--fit-alpha-people` refuses."""
    import numpy as np

    from bff_jax.effective_counts import people_per_cell

    stored = model.cells.get("people")
    if stored is None and model.n_observations:
        if args.fit_alpha_people:
            raise InputError(
                f"{args.prior}: holds {model.n_observations:,} observations but no people per cell (cell_people); "
                "--fit-alpha-people needs them: update the prior with all the tracks instead"
            )
        return None
    new = people_per_cell(model.grid, tracks.person_id, tracks.x, tracks.y).astype(np.int64)
    total = new if stored is None else np.asarray(stored, np.int64) + new
    if total.max(initial=0) > np.iinfo(np.int32).max:
        raise InputError(
            f"{args.prior}: with --tracks {args.tracks}, a cell would hold {int(total.max()):,} people, more than "
            f"the {np.iinfo(np.int32).max:,} a model file keeps"
        )
    return total.astype(np.int32)


def _effective_alpha(dirichlet, people) -> tuple:
    """The map with alpha fitted on effective counts, stored per cell as alpha N / P (the same posterior mean)."""
    import numpy as np

    from bff_jax.alpha import fit_alpha
    from bff_jax.effective_counts import effective_counts

    counts = np.asarray(dirichlet.counts)
    alpha = fit_alpha(dirichlet.prior, effective_counts(counts, people))
    n = counts.sum(-1)
    per_cell = np.where(people > 0, alpha * n / np.maximum(people, 1), alpha).astype(np.float32)
    return dirichlet.with_alpha(per_cell), alpha


def _pngs(updated, grid, occupancy, out: Path) -> list[Path]:
    """OUT.png (the posterior mean as arrows) and OUT_uncertainty.png (variance, entropy, information gain)."""
    import warnings

    import numpy as np

    from bff_jax import plots

    title = f"posterior, alpha {options.alpha_text(updated.alpha)}"
    fig = plots.map_of_dynamics_figure({title: np.asarray(updated.mean())}, grid, occupancy)
    written = [plots.save_figure(fig, out.with_suffix(".png"))]
    import jax

    with jax.enable_x64(True):  # float64: float32 entropies of busy cells (concentrations past 1e4) lose digits
        wide = jax.tree.map(lambda a: np.asarray(a, np.float64) if np.issubdtype(a.dtype, np.floating) else a, updated)
        variance, entropy, gain = (
            np.asarray(v) for v in (wide.variance().sum(-1), wide.entropy(), wide.information_gain())
        )
    undefined = int((~np.isfinite(entropy) | ~np.isfinite(gain) | ~np.isfinite(variance)).sum())
    if undefined:
        warnings.warn(
            f"{out.stem}_uncertainty.png: entropy or information gain undefined in {undefined} of {entropy.size} "
            "cells, left blank (a direction with no count and alpha * prior = 0 makes the Dirichlet improper)",
            stacklevel=1,
        )
    fig = plots.uncertainty_figure(variance, entropy, gain, grid, occupancy)
    written.append(plots.save_figure(fig, out.with_name(out.stem + "_uncertainty.png")))
    return written
