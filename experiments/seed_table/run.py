"""Table I over several runs of one experiment that differ only in their seed: mean and spread of each row."""

from __future__ import annotations

import json
from pathlib import Path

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


def _differences(settings: list[dict]) -> set[str]:
    """Settings (dotted names) that differ between runs, leaving out the seed, the data's local path and the
    resolutions (a run may train fewer of them; their rows then have fewer runs)."""

    def flat(record: dict, prefix: str = "") -> dict:
        out: dict = {}
        for key, value in record.items():
            if isinstance(value, dict):
                out |= flat(value, f"{prefix}{key}.")
            else:
                out[prefix + key] = value
        return out

    ignored = {"train.seed", "data_source.path", "resolutions"}
    flats = [flat(s) for s in settings]
    keys = set().union(*flats) - ignored
    return {key for key in keys if any(f.get(key) != flats[0].get(key) for f in flats)}


def summarize(runs: list[RunDir]) -> tuple[str, dict]:
    """(Markdown, JSON) of Table I over `runs`: per prior and environment the mean, standard deviation
    (ddof 1) and range of L and % over the runs that have the row, and the seeds. Rows in the order they
    first appear; a row from one run only shows its value and "(1 run)"."""
    if len(runs) < 2:
        raise ConfigError(f"runs: need at least two runs to give a spread (--set runs=A,B), got {len(runs)}")
    paths = [r.path.resolve() for r in runs]
    if len(set(paths)) < len(paths):
        raise ConfigError("runs: a run is given twice")
    tables = [_rows(r) for r in runs]
    settings = [r.settings() for r in runs]
    seeds = [s.get("train", {}).get("seed") for s in settings]
    if len(set(map(str, seeds))) < len(seeds):
        raise ConfigError(f"runs: two runs have the same seed ({seeds})")
    differ = sorted(_differences(settings))
    if differ:
        raise ConfigError(f"runs: differ in more than the seed: {', '.join(differ)}")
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
            stats = {}
            for key in ("L", "percent"):
                values = np.array([c[key] for c in cells], float)
                stats[key] = {
                    "mean": float(values.mean()),
                    "std": float(values.std(ddof=1)) if values.size > 1 else 0.0,
                    "min": float(values.min()),
                    "max": float(values.max()),
                    "values": values.tolist(),
                }
            summary["rows"].setdefault(name, {})[env] = stats | {"seeds": [seeds[i] for i in had]}
            L, p = stats["L"], stats["percent"]
            same = L["std"] == 0
            line += [f"{L['mean']:.3f}" if same else f"{L['mean']:.3f} ± {L['std']:.3f}"]
            line += [
                f"{p['mean']:.1f}" if same else f"{p['mean']:.1f} ± {p['std']:.1f} ({p['min']:.1f} to {p['max']:.1f})"
            ]
        body.append([*line, str(len(had)) if len(had) > 1 else f"1 (seed {seeds[had[0]]})"])
    return markdown_table(header, body), summary


def run(config: Config, workdir: Path) -> str:
    """Summarize the runs into `workdir`/table1_seeds.md and .json; returns the Markdown."""
    markdown, summary = summarize([RunDir(Path(r)) for r in config.runs])
    target = RunDir(workdir)
    target.path.mkdir(parents=True, exist_ok=True)
    target.write_text(target.path / "table1_seeds.md", markdown)
    target.write_json(target.path / "table1_seeds.json", summary)
    print(markdown, end="")
    return markdown
