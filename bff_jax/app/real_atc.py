"""The paper's experiment on the real ATC mall: priors from some hours of a day, curves on other hours.

One prior network per input resolution, trained on the floor field of the
training hours' `_train` files and validated on their `_test` files; then,
on all files of the evaluation hours, the curves of FF, BFF(uniform),
BFF(each trained prior), BFF(the shipped simulation priors) and BFF(oracle),
where the oracle prior is the floor field of the training hours itself
(uniform where they have no data). The models of the curves are built from
the first n observations taken as whole trajectories (hour after hour, train
file before test file, person after person), with alpha as set and fitted by
empirical Bayes, and from the first n in time order (as a robot collects them).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax.app import pipeline
from bff_jax.app.pipeline import Environment, NamedPrior
from bff_jax.app.rundir import PRETRAINED_PREFIX, RunDir, run_dir
from bff_jax.app.settings import Settings
from bff_jax.floor_field import floor_field
from bff_jax.io import atc_hourly, datasets
from bff_jax.likelihood import FF, UNIFORM, Curves
from bff_jax.tables import markdown_table
from bff_jax.trajectories import people_seen

DEFAULT_OUT = Path("runs/real_atc")
DEFAULT_TRAIN_HOURS = "9-14"
DEFAULT_TEST_HOURS = "15-20"
TRAIN_HOURS = atc_hourly.parse_hours(DEFAULT_TRAIN_HOURS)
TEST_HOURS = atc_hourly.parse_hours(DEFAULT_TEST_HOURS)
DEFAULT_SIM_PRIORS = "pretrained:sim-mall"
# Cells with fewer training observations are noisy targets; leaving them out gave +5 points at n = 0 (README).
DEFAULT_MIN_CELL_COUNT = 10
NAME = "ATC"
DATASET = "ATC pedestrian tracking (Brscic et al., IEEE THMS 2013)"
CITATION = (
    'D. Brščić, T. Kanda, T. Ikeda and T. Miyashita, "Person tracking in large public spaces using 3-D range '
    'sensors", IEEE Transactions on Human-Machine Systems 43(6), 522-534, 2013'
)
TERMS = "the ATC dataset is for research purposes only; its files are not redistributed here"
ORACLE = "oracle"
CLIFF_NOTE = "given; built from the whole day, test hours included"


def cliff_label(path: str | Path) -> str:
    """The Table I row of a CLiFF-map file of the mall."""
    return f"CLiFF-map {Path(path).name} ({CLIFF_NOTE})"


ORDERS = {
    "trajectory": "person after person in order of first appearance, reading the files hour after hour and "
    "the _train file before the _test file; each person's samples, from every file, together in time order",
    "time": "all observations of the evaluation hours sorted by time (stable)",
}


def set_name(priors: str | Path) -> str:
    """The tag of a prior set's Table I rows: NAME for `pretrained:NAME`, else the folder's name."""
    text = str(priors)
    return text.removeprefix(PRETRAINED_PREFIX) if text.startswith(PRETRAINED_PREFIX) else Path(text).name


ORACLE_UNIFORM_WEIGHT = 1e-3


def oracle_prior(grid, tracks, k: int, hours: str) -> NamedPrior:
    """The floor field of `tracks` as a prior, uniform in cells they never visit.

    Mixed with uniform at weight `ORACLE_UNIFORM_WEIGHT` so that no direction
    has probability 0 (a Dirichlet with a zero entry has no marginal
    likelihood to fit alpha by).
    """
    ff = np.asarray(floor_field(pipeline.counts_of(grid, tracks, k)), np.float64)
    ff = np.where(ff.sum(-1, keepdims=True) > 0, ff, 1.0 / k)
    prior = ((1 - ORACLE_UNIFORM_WEIGHT) * ff + ORACLE_UNIFORM_WEIGHT / k).astype(np.float32)
    source = {
        "kind": "oracle",
        "floor_field_of": f"hours {hours} (_train files, the networks' training target)",
        "uniform_weight": ORACLE_UNIFORM_WEIGHT,
    }
    return NamedPrior(prior, source)


def ff_overtakes(curves: Curves, people: np.ndarray) -> dict[str, dict | None]:
    """Per BFF model, the first n > 0 (and people) where FF is above it; None where it never is."""
    ff = curves.values[FF]
    out: dict[str, dict | None] = {}
    for name, values in curves.values.items():
        if name in (FF, UNIFORM):
            continue
        ahead = np.flatnonzero((ff > values) & (curves.n > 0))
        out[name] = None if not ahead.size else {"n": int(curves.n[ahead[0]]), "people": int(people[ahead[0]])}
    return out


def curve_table(record: dict, models: list[str]) -> str:
    """n, people and L of the given models at every n of a curves record, as Markdown."""
    header = ["n", "people", *models]
    body = [
        [f"{n:,}", f"{p:,}", *(f"{record['L'][m][i]:.4f}" for m in models)]
        for i, (n, p) in enumerate(zip(record["n"], record["people"]))
    ]
    return markdown_table(header, body)


def hours_argument(text: str) -> tuple[int, ...]:
    """An argparse type for hours of the day ("9-14", "15,17"): `atc_hourly.parse_hours` with argparse's error."""
    try:
        return atc_hourly.parse_hours(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err).removeprefix("hours: ")) from None


def _check_hours(train_hours, test_hours) -> None:
    for name, hours in (("train_hours", train_hours), ("test_hours", test_hours)):
        if not hours:
            raise ValueError(f"{name}: no hours given")
    common = sorted(set(train_hours) & set(test_hours))
    if common:
        raise ValueError(f"train_hours and test_hours overlap in hours {atc_hourly.format_hours(common)}")


def run(
    settings: Settings,
    workdir: str | Path,
    data_dir: str | Path,
    train_hours: tuple[int, ...] | str = TRAIN_HOURS,
    test_hours: tuple[int, ...] | str = TEST_HOURS,
    sim_priors: str | Path | None = DEFAULT_SIM_PRIORS,
    progress: bool = True,
    cliffs: Sequence[str | Path] = (),
) -> dict:
    """Train, map, score and write everything under `workdir` (resumes from its checkpoints); the curves records.

    Args:
      settings: training and evaluation settings.
      workdir: the results folder.
      data_dir: a folder in the hourly ATC layout (`bff_jax.io.atc_hourly`).
      train_hours, test_hours: hours of the day, disjoint (or text such as "9-14").
      sim_priors: a run folder or `pretrained:<name>` whose priors get Table I
        rows too (None: none).
      cliffs: CLiFF-map files (XML or CSV) of the mall, each a Table I row
        beside FF and BFF, marked as built from the whole day.

    Raises ValueError for missing or malformed data, overlapping hours and
    checkpoints made with other settings.
    """
    train_hours, test_hours = atc_hourly.parse_hours_of(train_hours), atc_hourly.parse_hours_of(test_hours)
    cliff_maps = pipeline.read_cliffs(cliffs)
    _check_hours(train_hours, test_hours)
    sim, sim_tag = None, ""
    if sim_priors is not None:
        sim, sim_tag = run_dir(sim_priors), " " + set_name(sim_priors)
        if not sim.has_trained_priors():
            raise ValueError(f"sim_priors: {sim.path} holds no trained priors (settings.json and priors/<res>/)")
    train_text, test_text = atc_hourly.format_hours(train_hours), atc_hourly.format_hours(test_hours)
    k = settings.net.k
    out = RunDir(Path(workdir))
    occupancy = atc_hourly.load_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, settings.grid_resolution)
    train = atc_hourly.load_hours(data_dir, train_hours, ("train",), settings.min_speed)
    val = atc_hourly.load_hours(data_dir, train_hours, ("test",), settings.min_speed)
    test = atc_hourly.load_hours(data_dir, test_hours, atc_hourly.PARTS, settings.min_speed)
    label = f"ATC, hours {test_text} (priors from hours {train_text})"
    env = Environment(NAME, label, occupancy, grid, test.tracks, test.tracks)
    parts = {"train": train, "validation": val, "evaluation": test}
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": f"{DATASET}, research use only",
        "citation": CITATION,
        "terms": TERMS,
        "train_hours": train_text,
        "test_hours": test_text,
        "files": {name: list(p.files) for name, p in parts.items()},
        "missing_files": {name: list(p.missing) for name, p in parts.items() if p.missing},
        "observations": {name: len(p.tracks) for name, p in parts.items()},
        "dropped_slow": {name: p.tracks.n_slow for name, p in parts.items()},
        "dropped_non_finite": {name: p.tracks.n_dropped for name, p in parts.items()},
        "min_speed": settings.min_speed,
    }
    for name, p in parts.items():
        if p.missing:
            print(f"real_atc: {name}: no file for {', '.join(p.missing)} (left out)")
    written = [out.write_settings(settings.to_dict() | {"data_source": source})]
    try:
        networks = pipeline.train_priors(out, occupancy, grid, train.tracks, val.tracks, settings, progress)
    except ValueError as err:
        raise ValueError(f"{err} (to start afresh, choose another --out or remove {out.path})") from None
    priors: dict[str, pipeline.Prior] = dict(
        pipeline.map_priors(networks, env, out, k, expected_net=settings.net, progress=progress)
    )
    learned = list(priors)
    if sim is not None:
        priors |= pipeline.map_priors(sim.prior_dirs(), env, out, k, progress=progress, tag=sim_tag)
    priors[ORACLE] = oracle_prior(grid, train.tracks, k, train_text)

    fixed = {name: pipeline.cliff_model(c, path, env, cliff_label(path)) for name, (path, c) in cliff_maps.items()}
    time_env = dataclasses.replace(env, fit=test.tracks[np.argsort(test.tracks.time, kind="stable")])
    alphas = list(dict.fromkeys([settings.alpha, "fit"]))
    runs = {(order, alpha): (time_env if order == "time" else env, alpha) for order in ORDERS for alpha in alphas}
    records: dict[tuple[str, object], dict[str, Any]] = {}
    for (order, alpha), (e, a) in runs.items():
        s = dataclasses.replace(settings, alpha=a)
        curves = pipeline.evaluate(e, priors, s)
        people = people_seen(e.fit.person_id, curves.n)
        records[order, alpha] = pipeline.curves_record(e, curves, s, source, priors) | {
            "order": order,
            "order_rule": ORDERS[order],
            "people": people.tolist(),
            "ff_overtakes": ff_overtakes(curves, people),
            "paper_counterpart": "ATC-S",
            "train_hours": train_text,
            "test_hours": test_text,
        }
        if fixed:
            records[order, alpha]["fixed_models"] = {n: pipeline.add_reached(f, curves) for n, f in fixed.items()}
        suffix = ("" if order == "trajectory" else "_time") + ("" if a == settings.alpha else "_alpha_fit")
        written.append(out.write_json(out.curves_file(f"atc_real{suffix}"), records[order, alpha]))

    main = records["trajectory", settings.alpha]
    panels = {f"trajectory order, alpha {a}": records["trajectory", a] for a in alphas}
    written.append(pipeline.fig3(panels, out.fig3_file, [f"{label}\nwhole trajectories, alpha {a}" for a in alphas]))
    time_panels = {f"{o} order": records[o, settings.alpha] for o in ORDERS}
    written.append(
        pipeline.fig3(
            time_panels,
            out.path / "fig3_time_order.png",
            [f"ATC hours {test_text}: {o} order, alpha {settings.alpha}" for o in ORDERS],
        )
    )
    table = pipeline.write_table(out, {NAME: main})
    best = max(learned, key=lambda name: main["L"][f"BFF({name})"][0])
    models = [FF, UNIFORM, f"BFF({best})", f"BFF({ORACLE})"]
    steps = out.path / "curves_atc_real.md"
    written.append(out.write_text(steps, curve_table(main, models)))
    written += [*out.table_files, pipeline.fig4(env, best, priors[best], settings, out.fig4_file("atc_real"))]
    written += list(networks.values())
    overtakes = main["ff_overtakes"][f"BFF({best})"]
    when = "never" if overtakes is None else f"at n = {overtakes['n']:,} ({overtakes['people']:,} people)"
    print(pipeline.summary(f"real_atc: {label}", settings, source, table, out, written))
    print(f"FF overtakes the best learned prior ({best}) {when}")
    return {f"{order} alpha {alpha}": r for (order, alpha), r in records.items()}
