"""Build a corpus of procedural buildings with simulated crowds, and draw and tabulate it."""

from __future__ import annotations

import json
from pathlib import Path

from bff_jax import plots
from bff_jax._files import atomic_path
from bff_jax.errors import ConfigError
from bff_jax.io import corpus
from experiments.make_corpus.config import Config

FIGURE = "corpus.png"
TABLE = "corpus.md"


def run(config: Config, workdir: Path) -> dict:
    """Build (or resume) the corpus under `workdir`, then write corpus.md and corpus.png there; returns the index.

    Needs the scenes extra (`make scenes-deps`): ConfigError saying so otherwise.
    """
    try:
        from bff_jax.scenes.corpus import build_corpus
    except ImportError as err:
        raise ConfigError(f"needs JuPedSim and shapely ({err}); run `make scenes-deps` first") from None

    out = Path(workdir)
    index = build_corpus(out, config.n, config.seed, config.people_scale, config.progress)
    buildings = corpus.load_corpus(out)
    plots.save_figure(plots.corpus_figure(buildings), out / FIGURE, dpi=80)
    with atomic_path(out / TABLE) as tmp:
        tmp.write_text(table(buildings))
    print(summary(index))
    print(f"wrote {out}/ ({len(index['buildings'])} buildings), {TABLE} and {FIGURE}")
    return index


def table(buildings) -> str:
    """One row per building: family, role, size, people, observations, sampling, upper bound, people FF needs."""
    lines = [
        "| building | role | size (m) | walkable m2 | people | observations (1 Hz) | sampled every | "
        "upper bound (1 Hz) | FF reaches 90 % after (obs / people) | seconds |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in buildings:
        m = b.meta
        r = m["realism_1hz"] or {}
        w, h = m["size_m"]
        lines.append(
            f"| {b.name} | {b.role} | {w:.0f} x {h:.0f} | {m['area_m2']:,.0f} | {m['people']:,} | "
            f"{m['observations_1hz']:,} | {m['sample_period_s']:.2f} s | {r.get('upper_bound', float('nan')):.3f} | "
            f"{r.get('observations', 0):,} / {r.get('people', 0):,} | {m['seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def summary(index: dict) -> str:
    return json.dumps({k: v for k, v in index.items() if k != "buildings"}, indent=1)
