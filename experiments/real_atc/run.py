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

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax.errors import ConfigError
from bff_jax.floor_field import floor_field
from bff_jax.io import atc_hourly, datasets
from bff_jax.likelihood import FF, UNIFORM, Curves
from bff_jax.pretrained import PREFIX
from bff_jax.tables import markdown_table
from bff_jax.trajectories import people_seen
from experiments.common import pipeline, scenes
from experiments.common.pipeline import Environment, NamedPrior
from experiments.common.rundir import RunDir, run_dir
from experiments.real_atc.config import Config

NAME = "ATC"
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
    return text.removeprefix(PREFIX) if text.startswith(PREFIX) else Path(text).name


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


def _hours(config: Config) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The training and evaluation hours of the configuration; ConfigError if they are empty or overlap."""
    hours = []
    for name in ("train_hours", "test_hours"):
        try:
            hours.append(atc_hourly.parse_hours(getattr(config, name)))
        except ValueError as err:
            raise ConfigError(f"{name}: {str(err).removeprefix('hours: ')}") from None
    train_hours, test_hours = hours
    common = sorted(set(train_hours) & set(test_hours))
    if common:
        raise ConfigError(f"train_hours and test_hours overlap in hours {atc_hourly.format_hours(common)}")
    return train_hours, test_hours


def run(config: Config, workdir: Path) -> dict:
    """Train, map, score and write everything under `workdir` (resumes from its checkpoints); the curves records.

    Raises InputError for missing or malformed data, ConfigError for
    overlapping hours and checkpoints made with other settings.
    """
    if config.data_dir is None:
        raise ConfigError("data_dir is required: the hourly ATC folder (--set data_dir=../shared/data/atc-20121024)")
    data_dir = config.data_dir
    train_hours, test_hours = _hours(config)
    if config.priors is not None:
        seen = run_dir(config.priors, "priors").seen_atc_hours(data_dir) & set(test_hours)
        if seen:
            seen_text = atc_hourly.format_hours(sorted(seen))
            raise ConfigError(
                f"priors: {config.priors} was trained on ATC hours {seen_text} of this day, "
                "which test_hours would score: choose test hours it never saw or other priors"
            )
    cliff_maps = pipeline.read_cliffs(config.cliff)
    sim = _sim_priors(config.sim_priors)
    out = RunDir(workdir)
    env, parts, source = _load(config, data_dir, train_hours, test_hours)
    pipeline.given_priors(config.priors)  # a refused --set priors leaves the work folder as it was
    pipeline.check_networks_fit(config, [env.occupancy])
    training = (*pipeline.TRAINING_FIELDS, "data_dir", "train_hours")  # its data_source names the test hours too
    written = [out.write_settings(config.to_dict() | {"data_source": source}, training)]

    def train():
        try:
            return pipeline.train_priors(
                out, env.occupancy, env.grid, parts["train"].tracks, parts["validation"].tracks, config, config.progress
            )
        except ConfigError as err:
            raise ConfigError(f"{err} (to start afresh, choose another --workdir or remove {out.path})") from None

    networks, config = pipeline.trained_or_given(config.priors, train, config)
    k = config.net.k
    priors: dict[str, pipeline.Prior] = dict(
        pipeline.map_priors(networks, env, out, k, expected_net=config.net, progress=config.progress)
    )
    learned = list(priors)
    if sim is not None:
        tag = " " + set_name(str(config.sim_priors))
        priors |= pipeline.map_priors(sim.prior_dirs(), env, out, k, progress=config.progress, tag=tag)
    priors[ORACLE] = oracle_prior(env.grid, parts["train"].tracks, k, source["train_hours"])
    fixed = {name: pipeline.cliff_model(c, path, env, cliff_label(path)) for name, (path, c) in cliff_maps.items()}
    fixed_maps = {cliff_label(path): pipeline.cliff_probabilities(c, env) for path, c in cliff_maps.values()}
    held_env, how = _heldout_env(config, data_dir, test_hours, env)
    held, part = pipeline.heldout_record(held_env, priors, config, fixed_maps, how)
    records = _curves(config, env, priors, fixed, source, out, written, part)
    main = records["trajectory", config.alpha]
    written.append(pipeline.heldout_figure({NAME: held}, {NAME: main}, out.heldout_figure_file))
    written += _figures(config, records, out, source)
    table = pipeline.write_table(out, {NAME: main})
    best = max(learned, key=lambda name: main["L"][f"BFF({name})"][0])
    models = [FF, UNIFORM, f"BFF({best})", f"BFF({ORACLE})"]
    written.append(out.write_text(out.path / "curves_atc_real.md", curve_table(main, models)))
    written += [*out.table_files, pipeline.fig4(env, best, priors[best], config, out.fig4_file("atc_real"))]
    written += list(networks.values())
    overtakes = main["ff_overtakes"][f"BFF({best})"]
    when = "never" if overtakes is None else f"at n = {overtakes['n']:,} ({overtakes['people']:,} people)"
    print(pipeline.summary(f"real_atc: {env.label}", config, source, table, out, written))
    print(f"FF overtakes the best learned prior ({best}) {when}")
    return {f"{order} alpha {alpha}": r for (order, alpha), r in records.items()}


def _sim_priors(text: str | None) -> RunDir | None:
    """The run of priors trained elsewhere that get Table I rows too (None: none)."""
    if text is None or text.lower() == "none":
        return None
    sim = run_dir(text, "sim_priors")
    if not sim.has_trained_priors():
        raise ConfigError(f"sim_priors: {sim.path} holds no trained priors (settings.json and priors/<res>/)")
    return sim


def _load(config: Config, data_dir: str, train_hours, test_hours) -> tuple[Environment, dict, dict]:
    """(the evaluation environment, the train/validation/evaluation parts, the data source record)."""
    train_text, test_text = atc_hourly.format_hours(train_hours), atc_hourly.format_hours(test_hours)
    occupancy = atc_hourly.load_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, config.grid_resolution)
    parts = {
        "train": atc_hourly.load_hours(data_dir, train_hours, ("train",), config.min_speed),
        "validation": atc_hourly.load_hours(data_dir, train_hours, ("test",), config.min_speed),
        "evaluation": atc_hourly.load_hours(data_dir, test_hours, atc_hourly.PARTS, config.min_speed),
    }
    test = parts["evaluation"].tracks
    trained = f"priors from hours {train_text}" if config.priors is None else f"priors {config.priors}"
    label = f"ATC, hours {test_text} ({trained})"
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": f"{scenes.ATC_DATASET}, research use only",
        "citation": scenes.ATC_CITATION,
        "terms": scenes.ATC_TERMS,
        "train_hours": train_text,
        "test_hours": test_text,
        "files": {name: list(p.files) for name, p in parts.items()},
        "missing_files": {name: list(p.missing) for name, p in parts.items() if p.missing},
        "observations": {name: len(p.tracks) for name, p in parts.items()},
        "dropped_slow": {name: p.tracks.n_slow for name, p in parts.items()},
        "dropped_non_finite": {name: p.tracks.n_dropped for name, p in parts.items()},
        "min_speed": config.min_speed,
    }
    for name, p in parts.items():
        if p.missing:
            print(f"real_atc: {name}: no file for {', '.join(p.missing)} (left out)")
    return Environment(NAME, label, occupancy, grid, test, test), parts, source


def _heldout_env(config: Config, data_dir: str, test_hours, env: Environment) -> tuple[Environment, str]:
    """The evaluation hours held out: their _train files' people as pool, their _test files' as evaluation
    (a person in both, walking across an hour's end, stays in the pool)."""
    pool, ev = (atc_hourly.load_hours(data_dir, test_hours, (p,), config.min_speed).tracks for p in atc_hourly.PARTS)
    ev = ev[~np.isin(ev.person_id, pool.person_id)]
    text = atc_hourly.format_hours(test_hours)
    return dataclasses.replace(
        env, fit=pool, evaluation=ev
    ), f"pool: the _train files of hours {text}; evaluation: their _test files"


def _curves(config: Config, env: Environment, priors, fixed, source, out: RunDir, written: list, heldout: dict) -> dict:
    """The curves records of both orders, at the configured alpha and fitted, the main one with `heldout`;
    each also written to `out`."""
    time_env = dataclasses.replace(env, fit=env.fit[np.argsort(env.fit.time, kind="stable")])
    alphas = list(dict.fromkeys([config.alpha, "fit"]))
    records: dict[tuple[str, object], dict[str, Any]] = {}
    for order in ORDERS:
        e = time_env if order == "time" else env
        for a in alphas:
            s = dataclasses.replace(config, alpha=a)
            curves = pipeline.evaluate(e, priors, s)
            people = people_seen(e.fit.person_id, curves.n)
            record = pipeline.curves_record(e, curves, s, source, priors) | {
                "order": order,
                "order_rule": ORDERS[order],
                "people": people.tolist(),
                "ff_overtakes": ff_overtakes(curves, people),
                "paper_counterpart": "ATC-S",
                "train_hours": source["train_hours"],
                "test_hours": source["test_hours"],
            }
            if fixed:
                record["fixed_models"] = {n: pipeline.add_reached(f, curves) for n, f in fixed.items()}
            if (order, a) == ("trajectory", config.alpha):
                record |= heldout
            suffix = ("" if order == "trajectory" else "_time") + ("" if a == config.alpha else "_alpha_fit")
            written.append(out.write_json(out.curves_file(f"atc_real{suffix}"), record))
            records[order, a] = record
    return records


def _figures(config: Config, records: dict, out: RunDir, source: dict) -> list[Path]:
    """Fig. 3 by alpha (trajectory order) and by order (the configured alpha)."""
    alphas = list(dict.fromkeys([config.alpha, "fit"]))
    label = records["trajectory", config.alpha]["label"]
    panels = {f"trajectory order, alpha {a}": records["trajectory", a] for a in alphas}
    by_alpha = pipeline.fig3(panels, out.fig3_file, [f"{label}\nwhole trajectories, alpha {a}" for a in alphas])
    time_panels = {f"{o} order": records[o, config.alpha] for o in ORDERS}
    titles = [f"ATC hours {source['test_hours']}: {o} order, alpha {config.alpha}" for o in ORDERS]
    return [by_alpha, pipeline.fig3(time_panels, out.path / "fig3_time_order.png", titles)]
