"""Realism of a corpus, measured: upper bound and how many people the floor field needs, beside real scenes.

Every scene is brought to 1 Hz (`realism.resample_index`) and taken in time order;
`realism.learning_speed` gives its upper bound and the observations and
people after which the floor field reaches 90 % of it. The corpus buildings'
numbers come from their metadata (computed when they were simulated); the
real scenes are read from a shared data folder when it is there.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from bff_jax import plots
from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, corpus, datasets
from bff_jax.realism import learning_speed, resample_index
from experiments.common import scenes
from experiments.common.rundir import RunDir
from experiments.common.settings import Settings, preset
from experiments.realism.config import Config

ATC_HOURS = "15-20"  # the hours the transfer table evaluates on


def real_scenes(data_dir: str | Path) -> dict[str, dict]:
    """Learning speed at 1 Hz of each real scene found under `data_dir`, by name.

    The scenes are built as the transfer experiments build them: the ATC
    hours 15-20 (whole files), THÖR3 and the ETH scenes eth and hotel.
    """
    data = Path(data_dir)
    settings: Settings = preset("cpu")
    found: dict[str, tuple] = {}
    missing = scenes.missing_real_dirs(data)
    if missing:
        print(f"realism: {data} has no {', '.join(missing)}/: those scenes are left out", flush=True)
    if (data / scenes.ATC_DIR).is_dir():
        m = atc_hourly.load_map(data / scenes.ATC_DIR)
        hours = atc_hourly.load_hours(
            data / scenes.ATC_DIR, atc_hourly.parse_hours(ATC_HOURS), min_speed=settings.min_speed
        )
        found[f"ATC {ATC_HOURS} h"] = (datasets.floor_field_grid(m, datasets.ATC_GRID_ORIGIN), hours.tracks)
    if (data / scenes.THOR_DIR).is_dir() and (data / scenes.EWAP_DIR).is_dir():
        for name, (env, _) in scenes.unseen_real_scenes(data, settings).items():
            found[name] = (env.grid, env.evaluation)
    out = {}
    for name, (grid, tracks) in found.items():
        t = tracks[resample_index(tracks.person_id, tracks.time)]
        out[name] = learning_speed(grid, t.person_id, t.x, t.y, t.motion_angle).to_dict()
    return out


def run(config: Config, workdir: Path) -> dict:
    """Write realism.json, realism.md and realism.png under `workdir`; returns the record."""
    corpus_dir = Path(config.corpus) if config.corpus else corpus.default_corpus_dir()
    data_dir = Path(config.data_dir) if config.data_dir else None
    if data_dir is not None and not data_dir.is_dir():
        raise ConfigError(f"data_dir: {data_dir}: no such folder")
    index = corpus.read_index(corpus_dir)
    buildings = {}
    without = []
    for entry in index["buildings"]:
        meta = json.loads((Path(corpus_dir) / entry["name"] / corpus.META).read_text())
        if meta.get("realism_1hz"):
            buildings[entry["name"]] = {"family": meta["family"], "role": meta["role"], **meta["realism_1hz"]}
        else:
            without.append(entry["name"])
    if without:
        print(f"realism: {len(without)} buildings have no moving observations and no realism: {', '.join(without)}")
    real = real_scenes(data_dir) if data_dir is not None else {}
    record = {"corpus": str(corpus_dir), "level": 0.9, "period_s": 1.0, "real": real, "buildings": buildings}
    out = RunDir(workdir)
    out.write_json(out.path / "realism.json", record)
    out.write_text(out.path / "realism.md", table(record))
    plots.save_figure(figure(record), out.path / "realism.png")
    print(table(record))
    print(f"wrote {out.path}/realism.json, realism.md, realism.png")
    return record


def _row(name: str, r: dict) -> str:
    return (
        f"| {name} | {r['upper_bound']:.3f} | {r['observations']:,} | {r['people']:,} | "
        f"{r['total_observations']:,} | {r['total_people']:,} |"
    )


def _range(values) -> str:
    v = np.asarray(values)
    return f"{v.min():,.0f} .. {np.median(v):,.0f} .. {v.max():,.0f}"


def table(record: dict) -> str:
    head = (
        "| scene | upper bound | FF reaches 90 % after, observations | people | observations in all | people in all |\n"
        "|---|---|---|---|---|---|"
    )
    lines = ["Real scenes at 1 Hz:", "", head, *(_row(n, r) for n, r in record["real"].items()), ""]
    lines += ["Corpus buildings at 1 Hz:", "", head, *(_row(n, r) for n, r in record["buildings"].items()), ""]
    groups: dict[str, list] = {"real": list(record["real"].values())}
    for r in record["buildings"].values():
        groups.setdefault(r["family"], []).append(r)
    groups["corpus (all)"] = list(record["buildings"].values())
    lines += [
        "Ranges (min .. median .. max):",
        "",
        "| group | scenes | upper bound | people FF needs | observations FF needs |",
        "|---|---|---|---|---|",
    ]
    for name, rs in groups.items():
        if rs:
            ub = np.array([r["upper_bound"] for r in rs])
            lines.append(
                f"| {name} | {len(rs)} | {ub.min():.3f} .. {np.median(ub):.3f} .. {ub.max():.3f} | "
                f"{_range([r['people'] for r in rs])} | {_range([r['observations'] for r in rs])} |"
            )
    return "\n".join(lines) + "\n"


def figure(record: dict) -> Figure:
    """People the floor field needs against the upper bound: corpus buildings by family, real scenes named."""
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax = fig.subplots()
    families = sorted({r["family"] for r in record["buildings"].values()})
    for family in families:
        rs = [r for r in record["buildings"].values() if r["family"] == family]
        ax.scatter([r["people"] for r in rs], [r["upper_bound"] for r in rs], label=family, alpha=0.8)
    for name, r in record["real"].items():
        ax.scatter([r["people"]], [r["upper_bound"]], marker="*", s=220, color="black")
        ax.annotate(name, (r["people"], r["upper_bound"]), textcoords="offset points", xytext=(6, 4))
    ax.set_xscale("log")
    ax.set_xlabel("people until FF reaches 90 % of its upper bound (1 Hz, time order)")
    ax.set_ylabel("upper bound (1 Hz)")
    ax.legend(title="corpus family (stars: real)", fontsize=8)
    ax.grid(alpha=0.3)
    return fig
