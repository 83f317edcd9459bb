"""`bff curve`: the held-out curve of a user's own prior and tracks: models from n pool people, scored on the rest."""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
import warnings
from pathlib import Path

from bff_jax.cli import options
from bff_jax.defaults import ALPHA_RULES as RULES
from bff_jax.defaults import DEFAULT_ALPHA, MAX_ALPHA, MISSING_POLICIES, SPLITS
from bff_jax.errors import ConfigError, InputError

DEFAULT_RULES = (f"{DEFAULT_ALPHA:g}", "eb-people", "heldout")
SCORES = ("log", "L", "brier")


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "curve",
        help="held-out curve: models from the first n people of a pool, scored on other people (log score, "
        "Brier loss, L), with a figure",
    )
    p.add_argument(
        "--prior",
        required=True,
        action="append",
        help="prior model file (.npz, from bff prior); repeat for several priors on one grid",
    )
    options.add_tracks(p, purpose="tracks to split into pool and evaluation people (or the pool, with --eval-tracks)")
    p.add_argument(
        "--eval-tracks",
        help="score on these tracks instead (same format options as --tracks); --tracks is then the whole pool "
        "(default: none, --split divides --tracks)",
    )
    p.add_argument(
        "--split",
        choices=SPLITS,
        default="alternate",
        help="how people split into pool and evaluation: alternate (default: in order of first appearance, "
        "alternately), random (half, by --seed), time (the first half to appear are the pool)",
    )
    p.add_argument("--seed", type=options.whole(0), default=None, help="seed of --split random (default 0)")
    p.add_argument(
        "--alpha",
        action="append",
        help=f"an alpha rule for the BFF curves: {', '.join(RULES)}, or a number; repeat for several "
        f"(default {', '.join(DEFAULT_RULES)}: the paper's fixed 5, which wins on the real scenes, and two fits)",
    )
    p.add_argument("--people", help="pool sizes n, comma-separated (default 0, 1, 2, 5, 10, 20, 50, ... and all)")
    p.add_argument("--score", choices=SCORES, default="log", help="the figure's score (default log)")
    p.add_argument(
        "--missing",
        choices=MISSING_POLICIES,
        default="uniform",
        help="what an observation off the grid or in a cell without a model scores: uniform (default) 1/k, "
        "skip: left out, zero: probability 0",
    )
    p.add_argument("--out", required=True, type=options.suffixed(".png", "figure"), help="figure to write (.png)")
    p.add_argument(
        "--json",
        type=options.suffixed(".json", "curves file"),
        help="also write the curves to this JSON file (default: none)",
    )
    return p


def _rules(values) -> tuple:
    rules: list[str | float] = []
    for text in values or DEFAULT_RULES:
        if text in RULES:
            rules.append(text)
            continue
        try:
            number = options.to_float(text)
        except ValueError:
            raise ConfigError(f"--alpha {text}: expected one of {', '.join(RULES)} or a number >= 0") from None
        if not 0 <= number <= MAX_ALPHA:
            raise ConfigError(f"--alpha {text}: a fixed alpha must be a number in 0..{MAX_ALPHA:g}")
        rules.append(number)
    if len(set(rules)) < len(rules):
        twice = next(r for i, r in enumerate(rules) if r in rules[:i])
        raise ConfigError(
            f"--alpha {twice:g}: given twice" if isinstance(twice, float) else f"--alpha {twice}: given twice"
        )
    return tuple(rules)


def _people(text: str | None):
    if text is None:
        return None
    values = [v.strip() for v in text.split(",")]
    if not all(v.isdigit() and v.isascii() for v in values):
        raise ConfigError(f"--people {text:.60}: expected whole numbers of people, comma-separated")
    if any(len(v) > 18 for v in values):
        raise ConfigError(f"--people {text:.60}: a size past 10^18 people")
    sizes = [int(v) for v in values]
    if any(b <= a for a, b in itertools.pairwise(sizes)):
        raise ConfigError(f"--people {text:.60}: sizes must increase (each size once)")
    return sizes


def _priors(paths: list[str]):
    from bff_jax.io.model_file import load_model

    models = {}
    for path in paths:
        name = Path(path).stem
        if name in models:
            raise ConfigError(f"--prior {path}: two priors named {name}; rename one (curves are named by the file)")
        models[name] = load_model(path)
        if models[name].kind != "prior":
            raise ConfigError(
                f"--prior {path}: a {models[name].kind}: the curves build BFF from a prior and the pool's people "
                "(its counts would be left out); give the prior it was made from"
            )
    grids = {m.grid for m in models.values()}
    if len(grids) != 1:
        raise InputError(f"--prior: {', '.join(paths)} lie on different grids; give priors of one map and cell")
    return models, grids.pop()


def _check_skipped_cells(args, models) -> None:
    """ConfigError for --missing skip or zero over a prior whose network skipped cells (--cells free): the
    curves score those cells as the uniform prior the file holds there, not as cells without a model."""
    import numpy as np

    if args.missing == "uniform":
        return
    for name, model in models.items():
        computed = model.cells.get("computed")
        if computed is not None and not np.asarray(computed, bool).all():
            skipped = int((~np.asarray(computed, bool)).sum())
            raise ConfigError(
                f"--missing {args.missing}: --prior {name}'s network skipped {skipped:,} cells (--cells free), which "
                "the curves would score as uniform models; use --missing uniform, or a prior made with --cells all"
            )


def _split(args, tracks):
    from bff_jax.heldout import split_people

    if args.eval_tracks is None:
        try:
            pool = split_people(tracks.person_id, tracks.time, args.split, args.seed)
        except InputError as err:
            raise InputError(f"--tracks {args.tracks}: {err}") from None
        return tracks[pool], tracks[~pool]
    same = Path(args.eval_tracks).resolve() == Path(args.tracks).resolve()
    with contextlib.suppress(OSError):  # a hard link is the same file too
        same = same or os.path.samefile(args.eval_tracks, args.tracks)
    if same:
        raise ConfigError(f"--eval-tracks {args.eval_tracks}: is also --tracks; held-out scores need other people")
    evaluation = options.read_tracks(_eval_args(args))
    _check_apart(args, tracks, evaluation)
    return tracks, evaluation


def _check_apart(args, pool, evaluation) -> None:
    """ConfigError where every row of --eval-tracks is a row of --tracks (the same person, time and place: a
    copy); a warning where some are."""
    import numpy as np

    def rows(t):
        return np.rec.fromarrays([t.person_id, t.time, t.x, t.y])

    shared = int(np.isin(rows(evaluation), rows(pool)).sum())
    if shared and shared == len(evaluation):
        raise ConfigError(
            f"--eval-tracks {args.eval_tracks}: every row is a row of --tracks (a copy?); held-out scores need "
            "other people"
        )
    if shared:
        warnings.warn(
            f"--eval-tracks {args.eval_tracks}: {shared:,} of its {len(evaluation):,} rows are rows of --tracks "
            "(person, time and place): their scores are not held out",
            stacklevel=2,
        )


def _eval_args(args) -> argparse.Namespace:
    """The arguments with --eval-tracks as --tracks: for reading it, and for messages that name it."""
    return argparse.Namespace(**{**vars(args), "tracks": args.eval_tracks})


def run(args):
    from bff_jax import plots
    from bff_jax._files import atomic_path
    from bff_jax.heldout import bff_name

    if args.eval_tracks is not None and (args.split != "alternate" or args.seed is not None):
        raise ConfigError("--split, --seed: only without --eval-tracks (then the tracks are split by people)")
    if args.seed is not None and args.split != "random":
        raise ConfigError(f"--seed: only with --split random (--split {args.split} draws nothing)")
    args.seed = 0 if args.seed is None else args.seed
    rules, people = _rules(args.alpha), _people(args.people)
    models, grid = _priors(args.prior)
    _check_skipped_cells(args, models)
    tracks = options.read_tracks(args)
    pool, evaluation = _split(args, tracks)
    if len(pool) == 0 or len(evaluation) == 0:
        raise InputError(f"--tracks {args.tracks}: the split leaves no pool or no evaluation observations")
    try:
        curves = _curves(args, grid, pool, evaluation, people, models, rules)
    except InputError as err:
        text = str(err)
        given = {"people": args.people, "priors": ", ".join(args.prior), "tracks": args.tracks}
        option = next((o for o in given if text.startswith(o)), "tracks")
        raise InputError(
            f"--{option.removesuffix('s') if option == 'priors' else option} {given[option]}: {text}"
        ) from None
    if curves.n_eval_outside == curves.n_eval:
        raise options.off_grid(args if args.eval_tracks is None else _eval_args(args), evaluation, grid)
    people = len(set(evaluation.person_id.tolist()))
    title = f"{Path(args.tracks).name}: {curves.n_pool_people} pool, {people} evaluation people"
    plots.save_figure(plots.heldout_figure({"tracks": curves}, [title], args.score), Path(args.out))
    if args.json:
        import json

        with atomic_path(Path(args.json)) as tmp:
            tmp.write_text(json.dumps(curves.to_dict(), indent=1) + "\n")
    _print(curves, [bff_name(name, rules[0]) for name in models], args.score)
    print(f"wrote {args.out}" + (f" and {args.json}" if args.json else ""))
    return curves


def _curves(args, grid, pool, evaluation, people, models, rules):
    """`heldout_curves` of the pool and evaluation tracks for the priors and alpha rules."""
    from bff_jax.heldout import heldout_curves

    # Two files may number their people independently: person ids tell them apart only within one file.
    ids = (evaluation.person_id,) if args.eval_tracks is None else ()
    return heldout_curves(
        grid,
        (pool.x, pool.y, pool.motion_angle, pool.person_id, pool.time),
        (evaluation.x, evaluation.y, evaluation.motion_angle, *ids),
        people,
        {name: m.dirichlet.prior for name, m in models.items()},
        rules,
        args.missing,
        k=next(iter(models.values())).k,
        concentrations={name: m.dirichlet.alpha for name, m in models.items() if m.dirichlet.alpha.ndim == 2},
    )


def _print(curves, main: list[str], score: str) -> None:
    from bff_jax.heldout import FF, FF_EB, FF_ONE, UNIFORM
    from bff_jax.scores import LABELS
    from bff_jax.tables import markdown_table

    names = [UNIFORM, FF, FF_ONE, FF_EB, *[n for n in curves.scores if n not in (UNIFORM, FF, FF_ONE, FF_EB)]]
    rows = []
    for t, n in enumerate(curves.people):
        rows.append([str(n), str(curves.observations[t])] + [f"{curves.scores[m][score][t]:.4f}" for m in names])
    print(f"held-out {LABELS[score]}, on {curves.n_eval} observations of the evaluation people:")
    print(markdown_table(["people n", "observations", *names], rows), end="")
    for name in main:
        at = curves.catch_up(name, FF_ONE)
        print(
            f"{name}: the smoothed floor field (α=1) "
            + ("never catches up" if at is None else f"catches up at n = {at}")
        )
