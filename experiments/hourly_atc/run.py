"""Time-of-day maps on the real ATC mall: an all-day map from the morning, a BFF per afternoon hour.

The all-day map is the BFF of every file of the all-day hours (9-14) with the
learned prior (the shipped `atc-real` network at 1 m/px, its best on hours
15-20; it was trained on the `_train` files of those same hours 9-14), its
alpha fitted by empirical Bayes. For each evaluation hour, models are built
from the first n observations (time order) of that hour's `_train` file and
scored on its `_test` file:

- (a) the all-day BFF: the learned prior with the all-day counts and the
  hour's n observations pooled, at the all-day alpha (a flat map that knows
  no time of day);
- (b) the hourly FF: the floor field of the hour's n observations;
- (c) the hourly BFF: Dir(alpha_t x all-day map) updated with the hour's n
  observations, alpha_t fitted by empirical Bayes at every n;
- and, for the log score (the raw floor field's is minus infinity once a
  test observation meets a bin it never saw), the hourly FF smoothed with a
  uniform prior and alpha = 1.

The _train and _test files of an hour hold different people, so every score
is held out; each is reported as L (the paper's), log score (nats/obs) and
Brier loss (lower is better).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from bff_jax import plots
from bff_jax.alpha import fit_alpha
from bff_jax.errors import ConfigError, InputError
from bff_jax.floor_field import count_outside, cumulative_counts, floor_field, transition_counts
from bff_jax.io import atc_hourly, datasets
from bff_jax.likelihood import FF, curves_from_counts, percent_of_range
from bff_jax.periods import HOUR_S, all_day_maps, period_counts, period_index
from bff_jax.posterior import dirichlet_posterior_mean, uniform_prior
from bff_jax.scores import scores_from_counts
from bff_jax.tables import markdown_table
from experiments.common import pipeline, rundir, scenes
from experiments.common.pipeline import Environment
from experiments.common.rundir import RunDir
from experiments.hourly_atc.config import Config

SIZES = (0, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
ALL_DAY, HOURLY_FF, HOURLY_BFF = "(a) all-day BFF", "(b) hourly FF", "(c) hourly BFF"
SMOOTHED_FF = "(b') hourly FF smoothed (α=1)"
TABLE_N = (0, 100, 1_000, 10_000)


def sizes_for(n: int) -> np.ndarray:
    """SIZES up to n, and n itself last."""
    return np.array(sorted({s for s in SIZES if s < n} | {n}), np.int64)


def hour_check(tracks, hour: int, utc_offset_h: float) -> dict:
    """How many of an hour file's observations have a local time (their timestamps + offset) in that hour."""
    local = period_index(tracks.time, HOUR_S, utc_offset_h * HOUR_S)
    counts = np.bincount(local, minlength=24)
    return {
        "observations": len(tracks),
        "in_the_file_hour": int(counts[hour]),
        "other_hours": int(len(tracks) - counts[hour]),
    }


def hour_curves(env: Environment, learned: np.ndarray, base: np.ndarray, alpha: float, sizes: np.ndarray) -> dict:
    """The three models' L at every n for one hour (fit: the hour's _train file; evaluation: its _test file)."""
    grid, fit, ev = env.grid, env.fit, env.evaluation
    k = learned.shape[-1]
    cum = np.asarray(cumulative_counts(grid, fit.x, fit.y, fit.motion_angle, sizes, k))
    e = np.asarray(transition_counts(grid, ev.x, ev.y, ev.motion_angle, k))
    n_out = count_outside(grid, fit.x, fit.y)
    all_day_map = np.asarray(all_day_maps(learned, np.zeros((1, *base.shape), np.int32), alpha, base))[0]
    args = (sizes, grid, len(ev), len(fit), n_out)
    pooled = curves_from_counts(cum + base[None], e, *args, priors={"all-day": learned}, alpha=alpha)
    hourly = curves_from_counts(cum, e, *args, priors={"hourly": all_day_map}, alpha="fit")
    uniform = float(hourly.values["BFF(uniform)"][0])
    values = {
        ALL_DAY: pooled.values["BFF(all-day)"],
        HOURLY_FF: hourly.values[FF],
        HOURLY_BFF: hourly.values["BFF(hourly)"],
    }
    alpha_t = hourly.alphas["BFF(hourly)"]
    models = {
        ALL_DAY: lambda t: dirichlet_posterior_mean(learned, cum[t] + base, alpha),
        HOURLY_FF: lambda t: floor_field(cum[t]),
        SMOOTHED_FF: lambda t: dirichlet_posterior_mean(uniform_prior(k, grid.shape), cum[t], 1.0),
        HOURLY_BFF: lambda t: dirichlet_posterior_mean(all_day_map, cum[t], alpha_t[t]),
    }
    proper = {
        name: [scores_from_counts(np.asarray(model(t), np.float64), e, len(ev)) for t in range(sizes.size)]
        for name, model in models.items()
    }
    return {
        "n": sizes.tolist(),
        "L": {name: np.asarray(v).tolist() for name, v in values.items()},
        "log": {name: [r.log_score for r in rows] for name, rows in proper.items()},
        "brier": {name: [r.brier for r in rows] for name, rows in proper.items()},
        "n_zero": {name: [r.n_zero for r in rows] for name, rows in proper.items()},
        "percent": {
            name: [percent_of_range(float(x), uniform, hourly.upper_bound) for x in v] for name, v in values.items()
        },
        "alpha_t": hourly.alphas["BFF(hourly)"].tolist(),
        "uniform": uniform,
        "upper_bound": hourly.upper_bound,
        "n_fit": len(fit),
        "n_eval": len(ev),
    }


def figure(records: dict[int, dict], title: str, score: str = "L") -> Figure:
    """One panel per hour: a score of the models against n (log axis, n = 0 drawn at the left edge)."""
    columns = min(3, len(records))
    rows = -(-len(records) // columns)
    fig = Figure(figsize=(4.6 * columns, 3.6 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).ravel()
    styles = {
        ALL_DAY: {"color": "tab:blue"},
        HOURLY_FF: {"color": "black"},
        SMOOTHED_FF: {"color": "black", "ls": ":"},
        HOURLY_BFF: {"color": "tab:red"},
    }
    for ax, (hour, r) in zip(axes, records.items()):
        n = np.maximum(np.asarray(r["n"], float), 10.0)
        for name, values in r[score].items():
            finite = np.where(np.isfinite(values), values, np.nan)
            ax.plot(n, finite, label=name, marker=".", **styles[name])
        if score == "L":
            ax.axhline(r["upper_bound"], color="black", ls="--", lw=1, label="upper bound")
        ax.set_xscale("log")
        ax.set_title(f"{hour}:00-{hour + 1}:00 (test file: {r['n_eval']:,} obs.)", fontsize=10)
        ax.set_xlabel("observations of the hour used n (n = 0 at 10)")
        ax.set_ylabel({"L": "average likelihood L", "log": "log score, nats/obs", "brier": "Brier loss"}[score])
        ax.grid(alpha=0.3)
    for ax in axes[len(records) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    return fig


def _per_hour(records: dict[int, dict], key: str, cell) -> str:
    """A table with a row per hour and model of r[key], each cell `cell(r, name, i)` at the table's n and at all
    of the hour."""
    header = ["hour", "model", *(f"n = {n:,}" for n in TABLE_N), "all of the hour"]
    body = []
    for hour, r in records.items():
        for name in r[key]:
            cells = []
            for n in (*TABLE_N, r["n"][-1]):
                i = r["n"].index(n) if n in r["n"] else None
                cells.append("" if i is None else cell(r, name, i))
            body.append([f"{hour}", name, *cells[:-1], f"{cells[-1]} at n = {r['n'][-1]:,}"])
    return markdown_table(header, body)


def table(records: dict[int, dict]) -> str:
    """Per hour and model: L (and % from uniform to the hour's upper bound) at a few n and at all of the hour."""
    return _per_hour(records, "L", lambda r, name, i: f"{r['L'][name][i]:.4f} ({r['percent'][name][i]:.0f} %)")


def log_table(records: dict[int, dict]) -> str:
    """Per hour and model: the log score (nats/obs) and Brier loss at the table's n and at all of the hour."""
    return _per_hour(records, "log", lambda r, name, i: f"{r['log'][name][i]:.3f} / {r['brier'][name][i]:.3f}")


def mean_table(records: dict[int, dict]) -> str:
    """The mean over hours of each model's % at the table's n."""
    header = ["model", *(f"n = {n:,}" for n in TABLE_N)]
    names = list(next(iter(records.values()))["L"])
    body = []
    for name in names:
        cells = []
        for n in TABLE_N:
            values = [r["percent"][name][r["n"].index(n)] for r in records.values() if n in r["n"]]
            cells.append(f"{np.mean(values):.1f}" if values else "")
        body.append([name, *cells])
    return markdown_table(header, body)


def run(config: Config, workdir: Path) -> dict:
    """Map the learned prior, build the all-day map, score the three models per hour; write everything.

    Returns hour -> its record. InputError for missing data, ConfigError for overlapping hours or unknown priors.
    """
    if config.data_dir is None:
        raise ConfigError("data_dir is required: the hourly ATC folder (--set data_dir=../shared/data/atc-20121024)")
    all_day_hours, hours = _hours(config)
    network = _network(config)
    seen = rundir.run_dir(config.priors, "priors").seen_atc_hours(config.data_dir) & set(hours)
    if seen:
        seen_text = atc_hourly.format_hours(sorted(seen))
        raise ConfigError(
            f"priors: {config.priors} was trained on ATC hours {seen_text} of this day, which "
            "hours would score: choose hours it never saw or other priors"
        )
    data_dir, offset = config.data_dir, config.utc_offset
    files = atc_hourly.hour_files(data_dir)
    if not any((h, "train") in files and (h, "test") in files for h in hours):  # before the prior map
        raise InputError(f"{data_dir}: none of hours {atc_hourly.format_hours(hours)} has both files")
    lacking = [h for h in hours if (h, "train") not in files or (h, "test") not in files]
    if lacking:
        print(
            f"hourly_atc: hours {atc_hourly.format_hours(lacking)} lack a _train or _test file in {data_dir}: left out",
            file=sys.stderr,
        )
    occupancy = atc_hourly.load_map(data_dir)
    grid = datasets.floor_field_grid(occupancy, datasets.ATC_GRID_ORIGIN, 1.0)
    day = atc_hourly.load_hours(data_dir, all_day_hours, atc_hourly.PARTS, config.min_speed)
    env0 = Environment("ATC", "ATC", occupancy, grid, day.tracks, day.tracks)
    learned_map = pipeline.map_priors({config.resolution: network}, env0, None, 8, progress=config.progress)
    learned = np.asarray(next(iter(learned_map.values())).prior, np.float64)
    local = period_index(day.tracks.time, HOUR_S, offset * HOUR_S)
    per_hour = np.asarray(period_counts(grid, day.tracks.x, day.tracks.y, day.tracks.motion_angle, local, 24))
    base = per_hour.sum(0)
    alpha = fit_alpha(learned, base)
    records, checks = {}, {}
    for hour in hours:
        if hour in lacking:
            continue
        fit = atc_hourly.load_hours(data_dir, [hour], ("train",), config.min_speed).tracks
        fit = fit[np.argsort(fit.time, kind="stable")]
        ev = atc_hourly.load_hours(data_dir, [hour], ("test",), config.min_speed).tracks
        checks[hour] = hour_check(fit, hour, offset)
        env = Environment("ATC", f"ATC {hour} h", occupancy, grid, fit, ev)
        records[hour] = hour_curves(env, learned, base, alpha, sizes_for(len(fit))) | {"hour_check": checks[hour]}
    if not records:
        raise InputError(f"{data_dir}: none of hours {atc_hourly.format_hours(hours)} has both files")
    day_text = atc_hourly.format_hours(all_day_hours)
    source = {
        "data_dir": str(data_dir),
        "dataset": f"{scenes.ATC_DATASET}, research use only",
        "citation": scenes.ATC_CITATION,
        "terms": scenes.ATC_TERMS,
        "all_day_hours": day_text,
        "all_day_files": list(day.files),
        "all_day_observations": int(len(day.tracks)),
        "all_day_counts_per_local_hour": {str(h): int(c) for h, c in enumerate(per_hour.sum((1, 2, 3))) if c},
        "all_day_alpha": alpha,
        "priors": f"{config.priors} at {config.resolution:g} m/px",
        "utc_offset_h": offset,
        "min_speed": config.min_speed,
        "grid": grid.to_dict(),
        "git_commit": pipeline.git_commit(),
    }
    title = f"ATC: all-day map from hours {day_text} (alpha {alpha:.3g}), models per hour from its _train file"
    _write(RunDir(workdir), records, checks, source, title, offset)
    return records


def _hours(config: Config) -> tuple[tuple[int, ...], tuple[int, ...]]:
    try:
        all_day_hours, hours = atc_hourly.parse_hours(config.all_day_hours), atc_hourly.parse_hours(config.hours)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    common = sorted(set(all_day_hours) & set(hours))
    if common:
        raise ConfigError(f"all_day_hours and hours overlap in hours {atc_hourly.format_hours(common)}")
    return all_day_hours, hours


def _network(config: Config) -> Path:
    """The checkpoint folder of the learned prior at config.resolution."""
    source_run = rundir.run_dir(config.priors, "priors")
    if not source_run.has_trained_priors():
        raise ConfigError(f"priors: {source_run.path} holds no trained priors")
    networks = source_run.prior_dirs()
    if config.resolution not in networks:
        have = ", ".join(f"{r:g}" for r in networks)
        raise ConfigError(f"resolution: {config.priors} has no prior at {config.resolution:g} m/px; it has {have}")
    return networks[config.resolution]


def _write(out: RunDir, records: dict, checks: dict, source: dict, title: str, offset: float) -> None:
    record = {"schema": "bff_jax.hourly/1", "source": source, "hours": {str(h): r for h, r in records.items()}}
    written = [
        out.write_json(out.path / "hourly_atc.json", record),
        out.write_text(
            out.path / "hourly_atc.md",
            table(records)
            + "\nMean % over the hours:\n\n"
            + mean_table(records)
            + "\nHeld-out log score, nats/obs (higher is better) / Brier loss (lower is better):\n\n"
            + log_table(records),
        ),
        plots.save_figure(figure(records, title), out.path / "hourly_atc.png"),
        plots.save_figure(figure(records, title, "log"), out.path / "hourly_atc_log.png"),
    ]
    print(f"== hourly_atc: {title} ==")
    print(table(records))
    print(mean_table(records))
    print(log_table(records))
    for hour, c in checks.items():
        print(
            f"hour {hour}: {c['other_hours']:,} of {c['observations']:,} observations of its _train file have a "
            f"local time (UTC{offset:+g}) in another hour"
        )
    print("wrote " + ", ".join(str(p) for p in written))
