"""Regenerate the embedded default data: a simulated mall (two days) and library, with figures of both."""

from __future__ import annotations

from pathlib import Path

from bff_jax import plots
from bff_jax.io import datasets


def run(
    out: str | Path | None = None,
    seed: int = 0,
    scale: float = 1.0,
    figures_dir: str | Path | None = "docs",
    progress: bool = True,
) -> dict:
    """Simulate and write the scenes in the BFF layout under `out`, then draw mall.png and library.png from the files.

    Needs the scenes extra (`make scenes-deps`); ImportError otherwise.
    """
    from bff_jax.scenes.build import write_scenes

    out = Path(out) if out else datasets.default_data_dir()
    info = write_scenes(out, seed=seed, scale=scale, progress=progress)
    if figures_dir is not None:
        figures = Path(figures_dir)
        mall = datasets.load_atc_map(out)
        day1 = datasets.load_atc_day(out, datasets.ATC_TRAIN_DAY)
        plots.save_figure(plots.scene_figure(mall, day1, "mall (ATC stand-in), day 1"), figures / "mall.png")
        library = datasets.load_kth_map(out)
        plots.save_figure(
            plots.scene_figure(library, datasets.load_kth_tracks(out), "library (KTH stand-in)"),
            figures / "library.png",
        )
    return info
