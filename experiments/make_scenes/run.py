"""Regenerate the embedded default data: a simulated mall (two days) and library, with figures of both.

Needs the scenes extra: `make scenes-deps` (JuPedSim without its viewer). The same seed gives the same files.
"""

from __future__ import annotations

import json
from pathlib import Path

from bff_jax import plots
from bff_jax.errors import ConfigError
from bff_jax.io import datasets
from experiments.make_scenes.config import Config


def run(config: Config, workdir: Path) -> dict:
    """Simulate and write the scenes in the BFF layout under `config.data_dir` (default: the package's embedded
    data), then draw mall.png and library.png from the files into `workdir`."""
    try:
        from bff_jax.scenes.build import write_scenes
    except ImportError as err:
        raise ConfigError(f"needs JuPedSim and shapely ({err}); run `make scenes-deps` first") from None

    out = Path(config.data_dir) if config.data_dir else datasets.default_data_dir()
    info = write_scenes(out, seed=config.seed, scale=config.scale, progress=config.progress)
    workdir = Path(workdir)
    mall = datasets.load_atc_map(out)
    day1 = datasets.load_atc_day(out, datasets.ATC_TRAIN_DAY)
    plots.save_figure(plots.scene_figure(mall, day1, "mall (ATC stand-in), day 1"), workdir / "mall.png")
    library = datasets.load_kth_map(out)
    plots.save_figure(
        plots.scene_figure(library, datasets.load_kth_tracks(out), "library (KTH stand-in)"), workdir / "library.png"
    )
    print(json.dumps(info["environments"], indent=1))
    print(f"wrote {out} and {workdir}/mall.png, {workdir}/library.png")
    return info
