"""Table I, or transfer_real's leave-one-out table, over runs that differ only in their seed: mean and spread."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from bff_jax.errors import ConfigError
from bff_jax.tables import markdown_table
from experiments.common.rundir import RunDir
from experiments.seed_table.config import Config


def _rows(run: RunDir) -> dict:
    path = run.table_files[1]
    try:
        return json.loads(path.read_text())["rows"]
    except OSError:
        raise ConfigError(f"{path}: no Table I (has the run finished?)") from None
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path}: not a Table I record ({err!r})") from None


def _differences(settings: list[dict], ignore=()) -> set[str]:
    """Settings (dotted names) that differ between runs, leaving out the seed, the data's local path, the
    resolutions (a run may train fewer of them; their rows then have fewer runs), the folds (transfer_real:
    a fold its table has not scored is not in it) and `ignore`."""

    def flat(record: dict, prefix: str = "") -> dict:
        out: dict = {}
        for key, value in record.items():
            if isinstance(value, dict):
                out |= flat(value, f"{prefix}{key}.")
            else:
                out[prefix + key] = value
        return out

    ignored = {"train.seed", "data_source.path", "resolutions", "folds", *ignore}
    flats = [flat(s) for s in settings]
    keys = set().union(*flats) - ignored
    return {key for key in keys if any(f.get(key) != flats[0].get(key) for f in flats)}


def _check_runs(runs: list[RunDir], settings: list[dict], ignore=()) -> list:
    """The runs' seeds; ConfigError for fewer than two runs, a run twice, a seed twice or other differences."""
    if len(runs) < 2:
        raise ConfigError(f"runs: need at least two runs to give a spread (--set runs=A,B), got {len(runs)}")
    paths = [r.path.resolve() for r in runs]
    if len(set(paths)) < len(paths):
        raise ConfigError("runs: a run is given twice")
    seeds = [s.get("train", {}).get("seed") for s in settings]
    if len(set(map(str, seeds))) < len(seeds):
        raise ConfigError(f"runs: two runs have the same seed ({seeds})")
    differ = sorted(_differences(settings, ignore))
    if differ:
        raise ConfigError(f"runs: differ in more than the seed: {', '.join(differ)}")
    return seeds


def _stats(values) -> dict:
    values = np.array(values, float)
    return {
        "mean": float(values.mean()),
        "std": float(values.std(ddof=1)) if values.size > 1 else 0.0,
        "min": float(values.min()),
        "max": float(values.max()),
        "values": values.tolist(),
    }


def _spread_text(stats: dict) -> str:
    if stats["std"] == 0:
        return f"{stats['mean']:.1f}"
    return f"{stats['mean']:.1f} ± {stats['std']:.1f} ({stats['min']:.1f} to {stats['max']:.1f})"


def summarize(runs: list[RunDir]) -> tuple[str, dict]:
    """(Markdown, JSON) of Table I over `runs`: per prior and environment the mean, standard deviation
    (ddof 1) and range of L and % over the runs that have the row, and the seeds. Rows in the order they
    first appear; a row from one run only shows its value and "(1 run)"."""
    tables = [_rows(r) for r in runs]
    seeds = _check_runs(runs, [r.settings() for r in runs])
    summary: dict = {"runs": [str(r.path) for r in runs], "seeds": seeds, "rows": {}}
    envs = list(next(iter(tables[0].values())))
    header = ["prior"] + [f"{e} {what}" for e in envs for what in ("L", "%")] + ["runs"]
    body = []
    names = list(dict.fromkeys(name for t in tables for name in t))
    for name in names:
        line = [name]
        had = [i for i, t in enumerate(tables) if name in t]
        for env in envs:
            cells = [tables[i][name][env] for i in had if env in tables[i][name]]
            if not cells:
                line += ["", ""]
                continue
            stats = {key: _stats([c[key] for c in cells]) for key in ("L", "percent")}
            summary["rows"].setdefault(name, {})[env] = stats | {"seeds": [seeds[i] for i in had]}
            L, p = stats["L"], stats["percent"]
            same = L["std"] == 0
            line += [f"{L['mean']:.3f}" if same else f"{L['mean']:.3f} ± {L['std']:.3f}"]
            line += [_spread_text(p)]
        body.append([*line, str(len(had)) if len(had) > 1 else f"1 (seed {seeds[had[0]]})"])
    return markdown_table(header, body), summary


FOLD_COLUMNS = (  # transfer_real's numbers at n = 0 summarised per scene: (heading, path in a row)
    ("L %", ("percent0",)),
    ("log %", ("raw", "log_percent0")),
    ("calibrated L %", ("calibrated", "percent0")),
    ("calibrated log %", ("calibrated", "log_percent0")),
)


def _fold_table(path: Path) -> dict:
    try:
        record = json.loads(path.read_text())
        if not isinstance(record["rows"], list) or not isinstance(record["settings"], dict):
            raise TypeError("rows must be a list and settings an object")
        return record
    except OSError:
        raise ConfigError(f"{path}: no leave-one-out table (has the run finished?)") from None
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path}: not a transfer_real table record ({err!r})") from None


def summarize_folds(runs: list[RunDir], ignore=()) -> tuple[str, dict]:
    """(Markdown, JSON) of transfer_real's table over `runs`: per left-out scene, and for the mean over the
    scenes every run scored, the mean, standard deviation (ddof 1) and range of L % and held-out log % at
    n = 0, raw and calibrated, and per run how many of those scenes the calibrated prior has above uniform."""
    tables = [_fold_table(r.path / "table.json") for r in runs]
    seeds = _check_runs(runs, [t["settings"] for t in tables], ignore)
    rows = [{r["scene"]: r for r in t["rows"]} for t in tables]
    scenes = [s for s in rows[0] if all(s in r for r in rows)]
    if not scenes:
        raise ConfigError("runs: no left-out scene is scored in every run")

    def value(row: dict, keys: tuple) -> float:
        found: Any = row
        for key in keys:
            found = found[key]
        return float(found)

    summary: dict = {"runs": [str(r.path) for r in runs], "seeds": seeds, "ignored": list(ignore), "scenes": {}}
    body = []
    for scene in scenes + ["mean"]:
        stats = {}
        for heading, keys in FOLD_COLUMNS:
            per_run = [
                np.mean([value(r[s], keys) for s in scenes]) if scene == "mean" else value(r[scene], keys) for r in rows
            ]
            stats[heading] = _stats(per_run)
        summary["scenes"][scene] = stats
        body.append(
            [scene if scene != "mean" else f"mean of {len(scenes)}"] + [_spread_text(v) for v in stats.values()]
        )
    above = [sum(value(r[s], ("calibrated", "log0")) > r[s]["uniform_log0"] for s in scenes) for r in rows]
    summary["calibrated_above_uniform"] = above
    header = ["left out", *(h for h, _ in FOLD_COLUMNS)]
    seed_text = ", ".join(map(str, seeds))
    note = f"\n{len(runs)} runs (seeds {seed_text}); calibrated above uniform: {above} of {len(scenes)}.\n"
    return markdown_table(header, body) + note, summary


def run(config: Config, workdir: Path) -> str:
    """Summarize the runs into `workdir`/table1_seeds.md and .json (transfer_real work folders: table_seeds.md
    and .json); returns the Markdown."""
    runs = [RunDir(Path(r)) for r in config.runs]
    folds = bool(runs) and all((r.path / "table.json").is_file() for r in runs)
    if folds:
        markdown, summary = summarize_folds(runs, config.ignore)
    elif config.ignore:
        raise ConfigError("ignore: only for transfer_real work folders")
    else:
        markdown, summary = summarize(runs)
    name = "table_seeds" if folds else "table1_seeds"
    target = RunDir(workdir)
    target.path.mkdir(parents=True, exist_ok=True)
    target.write_text(target.path / f"{name}.md", markdown)
    target.write_json(target.path / f"{name}.json", summary)
    print(markdown, end="")
    return markdown
