"""One transfer table on scenes no network saw: prior sets against uniform and the floor field, held out and in-sample.

Scenes come from the registry (`bff_jax.io.registry`): the real scenes
found under `shared`, the simulated library and a corpus's test buildings.
Held out (the table's first part): each scene's people split into pool and
evaluation (its own split where it has one: the ATC afternoon's `_train` and
`_test` files), models built from the first n pool people and scored on
the evaluation people with the log score (`bff_jax.heldout`); the columns
are the log score at n = 0, the % of the way from uniform to the evaluation
people's own floor field, and the people at which the smoothed floor field
(uniform prior, alpha 1; and with alpha by empirical Bayes) first matches
BFF ("never" within the pool). Beside it the paper's protocol: L at n = 0
and the mean L over the models after each of the first 50 whole
trajectories, scored on all of the scene's tracks (in-sample). A set's
resolution is the one with the lowest validation loss in its own run, so no
test scene chooses anything. A set trained on ATC (its morning hours) is
scored on the ATC afternoon too, marked as having seen the building.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bff_jax import plots
from bff_jax.errors import ConfigError
from bff_jax.heldout import ALPHA_RULES, FF, FF_EB, FF_ONE, UNIFORM, HeldoutCurves, bff_name, heldout_curves
from bff_jax.io import corpus, registry
from bff_jax.likelihood import FF as PAPER_FF
from bff_jax.likelihood import UNIFORM as PAPER_UNIFORM
from bff_jax.likelihood import Alpha, likelihood_curves, percent_of_range
from bff_jax.trajectories import by_person_order, trajectory_ends
from experiments.common import pipeline
from experiments.common.rundir import RunDir, run_dir
from experiments.common.settings import preset
from experiments.transfer_table.config import Config

TRAJECTORIES = 50
ALPHA: Alpha = "fit-people"
RAW_ALPHA: Alpha = "fit"
# The held-out curves: the paper's fixed alpha = 5 (the CLI's default: it wins the table alpha_rules.md makes)
# and each rule that fits alpha (bff_jax.heldout.ALPHA_RULES).
RULES: tuple[str | float, ...] = (5.0, "eb-people", "eb", "heldout", "eb-flat")
MAIN_RULE = RULES[0]
DEFAULT_ROW = "corpus"  # the row whose BFF curves the figures draw with every alpha rule


@dataclasses.dataclass(frozen=True)
class Scene:
    name: str
    loaded: registry.Scene
    env: pipeline.Environment


def _scene(loaded: registry.Scene, cell: float) -> Scene:
    grid = loaded.grid(cell)
    t = loaded.tracks[by_person_order(loaded.tracks.person_id, loaded.tracks.time)]
    env = pipeline.Environment(loaded.entry.name, loaded.entry.description, loaded.occupancy, grid, t, t)
    return Scene(loaded.entry.name, loaded, env)


def scenes(shared: Path | None, corpus_dir: Path | None, cell: float = 1.0) -> list[Scene]:
    """The scenes that are there: the simulated library always, real ones from `shared`, corpus test buildings."""
    loaded = [registry.load_scene("sim-kth")]
    if shared is not None:
        missing = [e for e in registry.REAL if not (shared / str(e.folder)).is_dir()]
        if len(missing) == len(registry.REAL):
            what = "no such folder" if not shared.is_dir() else "holds none of the real scenes' folders"
            raise ConfigError(f"shared: {shared}: {what} (../shared/data holds thor/, ewap/, ...)")
        if missing:
            names = ", ".join(f"{e.name} ({e.folder}/)" for e in missing)
            print(f"transfer_table: {shared} lacks {names}: left out", file=sys.stderr, flush=True)
        loaded += [registry.load_scene(e.name, shared) for e in registry.REAL if e not in missing]
    if corpus_dir is not None:
        loaded += [registry.load_scene(e) for e in registry.corpus_entries(corpus_dir)]
    return [_scene(s, cell) for s in loaded]


def heldout_of(scene: Scene, priors: Mapping[str, np.ndarray]) -> HeldoutCurves:
    """The scene's held-out curves for these priors, over the pool's people."""
    pool, ev = scene.loaded.pool_tracks(), scene.loaded.evaluation_tracks()
    return heldout_curves(
        scene.env.grid,
        (pool.x, pool.y, pool.motion_angle, pool.person_id, pool.time),
        (ev.x, ev.y, ev.motion_angle, ev.person_id),
        priors=priors,
        alphas=RULES,
    )


def _mean_over_people(values: np.ndarray) -> float:
    """The mean over the curve's sizes with at least one person (the n = 0 prior is the same for every rule)."""
    return float(np.mean(values[1:])) if values.size > 1 else float(values[0])


def heldout_scores(curves: HeldoutCurves, name: str) -> dict:
    """One row's held-out numbers: log score, Brier loss and L at n = 0, catch-up people, alpha rules' means."""
    model = UNIFORM if name == "uniform" else bff_name(name, MAIN_RULE)
    row = curves.summary(model) | {
        "own_ff_log": curves.upper["log"],
        "pool_people": curves.n_pool_people,
        "eval_people": curves.n_eval_people,
        "eval_observations": curves.n_eval,
    }
    if name == "uniform":
        return row
    return row | {
        "rules_mean_log": {str(rule): _mean_over_people(curves.scores[bff_name(name, rule)]["log"]) for rule in RULES}
    }


def paper_scores(scene: Scene, priors: Mapping[str, np.ndarray]) -> dict[str, dict]:
    """The paper's protocol, in-sample: per prior (and "uniform") L and % at n = 0, and the mean L over the
    models after each of the first 50 trajectories, BFF's and FF's, with alpha `ALPHA` and ("_raw") `RAW_ALPHA`."""
    env = scene.env
    ends = trajectory_ends(env.fit.person_id)[:TRAJECTORIES]
    sizes = np.concatenate([[0], ends])
    fit = (env.fit.x, env.fit.y, env.fit.motion_angle)
    curves, raw = (
        likelihood_curves(env.grid, fit, fit, sizes, priors, alpha=a, fit_person_id=env.fit.person_id)
        for a in (ALPHA, RAW_ALPHA)
    )
    uniform = float(curves.values[PAPER_UNIFORM][0])
    out = {}
    for name in ["uniform", *priors]:
        key = PAPER_UNIFORM if name == "uniform" else f"BFF({name})"
        values = curves.values[key]
        out[name] = {
            "L0": float(values[0]),
            "percent0": percent_of_range(float(values[0]), uniform, curves.upper_bound),
            "mean_L_50": float(np.mean(values[1:])),
            "mean_L_50_raw": float(np.mean(raw.values[key][1:])),
            "mean_L_50_ff": float(np.mean(curves.values[PAPER_FF][1:])),
            "trajectories": int(ends.size),
            "observations_50": int(sizes[-1]),
            "upper_bound": curves.upper_bound,
        }
    return out


def parse_rows(texts: tuple[str, ...]) -> dict[str, list[str]]:
    """name -> runs of each `NAME=RUN[+RUN...]`; ConfigError for a malformed one or the name 'uniform'."""
    rows = {}
    for text in texts:
        name, sep, runs = text.partition("=")
        if not sep or not name.strip() or not runs.strip():
            raise ConfigError(f"rows: expected NAME=RUN[+RUN...], got {text!r}")
        if name.strip() == "uniform":
            raise ConfigError("rows: 'uniform' is the table's own row; name yours otherwise")
        if name.strip() in rows:
            raise ConfigError(f"rows: the row {name.strip()!r} is named twice")
        paths = [r.strip() for r in runs.split("+")]
        if not all(paths):
            raise ConfigError(f"rows: an empty run in {text!r} (NAME=RUN[+RUN...])")
        rows[name.strip()] = paths
    return rows


def _runs(rows: dict[str, list[str]]) -> tuple[dict[str, list[tuple[RunDir, float]]], dict]:
    runs: dict[str, list[tuple[RunDir, float]]] = {}
    entries = {}
    for row, paths in rows.items():
        runs[row] = []
        for path in paths:
            run_ = run_dir(path, "rows")
            if not run_.has_trained_priors():
                raise ConfigError(f"row {row!r}: {path} holds no trained priors")
            runs[row].append((run_, run_.best_resolution()))
        folders = [d.path.resolve() for d, _ in runs[row]]
        if len(set(folders)) < len(folders):
            print(f"transfer_table: row {row!r} names a run twice: its spread is not over seeds", file=sys.stderr)
        entries[row] = [
            {"run": str(p), "resolution": r, "saw": sorted(d.seen_scenes())} for p, (d, r) in zip(paths, runs[row])
        ]
    return runs, entries


def run(config: Config, workdir: Path) -> dict:
    """Score every row's runs on every scene; write table_transfer.md and .json, the curves and figures."""
    rows = parse_rows(config.rows)
    k: int = preset("cpu").net.k
    shared = Path(config.shared) if config.shared else None
    corpus_dir = Path(config.corpus) if config.corpus else corpus.default_corpus_dir()
    table_scenes = scenes(shared, corpus_dir, config.cell)
    runs, entries = _runs(rows)
    out = RunDir(workdir)
    record: dict = {
        "alpha": ALPHA,
        "raw_alpha": RAW_ALPHA,
        "heldout_alpha": MAIN_RULE,
        "rules": [str(r) for r in RULES],
        "trajectories": TRAJECTORIES,
        "cell": config.cell,
        "scenes": [s.name for s in table_scenes],
        "registry": {s.name: s.loaded.entry.to_dict() for s in table_scenes},
        "rows": {"uniform": {"runs": [], "scores": {}, "heldout": {}}}
        | {row: {"runs": e, "scores": {}, "heldout": {}} for row, e in entries.items()},
    }
    for s in table_scenes:
        priors = _scene_priors(s, runs, k, config.progress)
        paper = paper_scores(s, priors)
        curves = heldout_of(s, priors)
        out.write_json(out.path / "curves" / f"{registry_slug(s.name)}.json", curves.to_dict() | {"scene": s.name})
        shown = [UNIFORM, FF, FF_ONE, FF_EB, *(bff_name(p, MAIN_RULE) for p in priors)]
        shown += [bff_name(p, rule) for p in priors if p == DEFAULT_ROW for rule in ("eb-people", "heldout")]
        fig = plots.heldout_figure({s.name: curves}, [f"{s.name}: {s.loaded.entry.description}"], models=shown)
        plots.save_figure(fig, out.path / "figures" / f"{registry_slug(s.name)}_log.png")
        rows_and_runs: list[tuple[str, list]] = [("uniform", [None]), *runs.items()]
        for row, row_runs in rows_and_runs:
            keys = ["uniform"] if row == "uniform" else [_key(row, i, len(row_runs)) for i in range(len(row_runs))]
            record["rows"][row]["scores"][s.name] = [paper[key] for key in keys if key in paper]
            record["rows"][row]["heldout"][s.name] = [heldout_scores(curves, key) for key in keys if key in paper]
        if config.progress:
            print(f"transfer_table: {s.name} done", flush=True)
    record["git_commit"] = pipeline.git_commit()
    out.write_json(out.path / "table_transfer.json", record)
    out.write_text(out.path / "table_transfer.md", table(record))
    out.write_text(out.path / "alpha_rules.md", alpha_table(record))
    out.write_json(out.path / "alpha_rules.json", rule_summary(record))
    print(table(record))
    print(alpha_table(record))
    print(f"wrote {out.path}/table_transfer.md, alpha_rules.md and .json, table_transfer.json, curves/, figures/")
    return record


def registry_slug(name: str) -> str:
    return name.replace(":", "_")


def _key(row: str, i: int, runs: int) -> str:
    """A prior's name in the curves: the row's, with "#i" where the row has several runs."""
    return row if runs == 1 else f"{row}#{i}"


def _scene_priors(scene: Scene, runs: dict, k: int, progress: bool) -> dict[str, np.ndarray]:
    """`_key` -> the prior of each row's i-th run on the scene (a run that saw ATC skips the ATC scene)."""
    priors = {}
    unknown = scene.loaded.entry.unknown
    for row, row_runs in runs.items():
        for i, (run_, resolution) in enumerate(row_runs):
            networks = {resolution: run_.prior_dir(resolution)}
            maps = pipeline.map_priors(networks, scene.env, None, k, progress=progress, unknown=unknown)
            priors[_key(row, i, len(row_runs))] = next(iter(maps.values())).prior
    return priors


def _cell(values: list, fmt: str) -> str:
    if not values:
        return ""
    if any(v is None for v in values):
        return (
            "never"
            if all(v is None for v in values)
            else "/".join("never" if v is None else format(v, fmt) for v in values)
        )
    if len(values) == 1:
        return format(values[0], fmt)
    return f"{format(np.mean(values), fmt)} ({format(min(values), fmt)}..{format(max(values), fmt)})"


def _wins(bff: list[float], ff: list[float]) -> str:
    return "yes" if bff and min(b - f for b, f in zip(bff, ff)) >= 0 else "no" if bff else "-"


def table(record: dict) -> str:
    """Markdown: the held-out table (log score, catch-up people), then the paper's in-sample protocol."""
    a, raw = record["alpha"], record["raw_alpha"]
    lines = [
        f"**Held out** (models from the first n pool people, scored on the evaluation people; alpha "
        f"{record['heldout_alpha']}; {record['cell']:g} m cells). Log score in nats/obs (higher is better); % of "
        "the way from uniform to the evaluation people's own floor field; the people at which the smoothed "
        "floor field (uniform prior, alpha 1 / alpha by empirical Bayes) first matches BFF, read at the curve's "
        "sizes (0, 1, 2, 5, 10, 20, 50, ...), 'never' "
        "within the pool; trained rows: mean (min..max) over their runs.",
        "",
        "| scene | prior | pool / eval. people | log score, n = 0 | % to own FF | "
        "Brier loss (lower is better), n = 0 | FF smoothed (α=1) catches up at | FF smoothed (EB) catches up at | "
        "raw FF by held-out L at |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in record["scenes"]:
        for row, entry in record["rows"].items():
            h = entry["heldout"][scene]
            row = row + (" (saw this scene)" if any(scene in r["saw"] for r in entry["runs"]) else "")
            people = f"{h[0]['pool_people']} / {h[0]['eval_people']}" if h else ""
            catch = [
                _cell([s[key] for s in h], ".0f") if row != "uniform" else ""
                for key in ("ff_smoothed_catches_up", "ff_eb_catches_up", "ff_catches_up_by_heldout_L")
            ]
            lines.append(
                f"| {scene} | {row} | {people} | {_cell([s['log0'] for s in h], '.3f')} | "
                f"{_cell([s['log_percent0'] for s in h], '.1f')} | {_cell([s['brier0'] for s in h], '.3f')} | "
                + " | ".join(catch)
                + " |"
            )
    lines += [
        "",
        f"**Paper's protocol** (in-sample: models after each of the first {record['trajectories']} whole "
        f"trajectories, scored on all of the scene's tracks, alpha {a} and {raw}; L, higher is better).",
        "",
        f"| scene | prior | L at n = 0 | % at n = 0 | mean L, 50 trajectories, {a} | BFF >= FF | "
        f"mean L, {raw} | BFF >= FF | FF's mean L |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in record["scenes"]:
        for row, entry in record["rows"].items():
            scores = entry["scores"][scene]
            row = row + (" (saw this scene)" if any(scene in r["saw"] for r in entry["runs"]) else "")
            bff, bff_raw = [s["mean_L_50"] for s in scores], [s["mean_L_50_raw"] for s in scores]
            ff = [s["mean_L_50_ff"] for s in scores]
            lines.append(
                f"| {scene} | {row} | {_cell([s['L0'] for s in scores], '.4f')} | "
                f"{_cell([s['percent0'] for s in scores], '.1f')} | {_cell(bff, '.4f')} | {_wins(bff, ff)} | "
                f"{_cell(bff_raw, '.4f')} | {_wins(bff_raw, ff)} | {_cell(ff, '.4f')} |"
            )
    return "\n".join(lines) + "\n"


def alpha_table(record: dict) -> str:
    """Markdown: per row, each alpha rule's held-out log score averaged over the curve's sizes n >= 1, per scene,
    and its mean gain over the paper's fixed alpha = 5."""
    rules = record["rules"]
    lines = [
        "Alpha rules under the held-out log score (nats/obs, mean over the curve's sizes with n >= 1 pool "
        f"people; rules: {', '.join(rules)}; `ALPHA_RULES` of bff_jax.heldout: {', '.join(ALPHA_RULES)}).",
        "",
        "| prior | scene | " + " | ".join(rules) + " | best |",
        "|---|---|" + "---|" * (len(rules) + 1),
    ]
    for row, entry in record["rows"].items():
        if row == "uniform":
            continue
        for scene in record["scenes"]:
            h = entry["heldout"][scene]
            if not h:
                continue
            means = {r: float(np.mean([s["rules_mean_log"][r] for s in h])) for r in rules}
            best = max(means, key=lambda r: means[r])
            lines.append(f"| {row} | {scene} | " + " | ".join(f"{means[r]:.4f}" for r in rules) + f" | {best} |")
    summary = rule_summary(record)
    lines += ["", "| rule | scenes won | mean gain over α = 5, nats/obs |", "|---|---|---|"]
    lines += [f"| {r} | {s['wins']} of {s['cases']} | {s['gain_over_5']:+.4f} |" for r, s in summary.items()]
    return "\n".join(lines) + "\n"


def rule_summary(record: dict) -> dict[str, dict]:
    """Per rule: on how many (row, scene) cases it has the best held-out log score, and its mean gain over α = 5."""
    rules = record["rules"]
    wins = dict.fromkeys(rules, 0)
    gains: dict[str, list[float]] = {r: [] for r in rules}
    cases = 0
    for row, entry in record["rows"].items():
        for h in entry["heldout"].values() if row != "uniform" else []:
            if not h:
                continue
            means = {r: float(np.mean([s["rules_mean_log"][r] for s in h])) for r in rules}
            wins[max(means, key=lambda r: means[r])] += 1
            for r in rules:
                gains[r].append(means[r] - means["5.0"])
            cases += 1
    return {
        r: {"wins": wins[r], "cases": cases, "gain_over_5": float(np.mean(gains[r])) if gains[r] else 0.0}
        for r in rules
    }
