"""Run folders: where an experiment's settings, trained priors, curves, tables and figures lie.

    <run>/settings.json                      the Settings (and data source) of the run
    <run>/priors/<resolution>/               one trained network per input resolution (m/px):
        checkpoints/, history.json, history.csv, loss.png
    <run>/curves_<name>.json                 schema bff_jax.curves/1
    <run>/prior_<environment>_<res>[_<tag>].npz (+ _directions.png, _arrows.png)
    <run>/table1.md, table1.json, fig3.png, fig4_<environment>.png

The priors shipped with the package are a run folder too (`pretrained()`).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
from pathlib import Path
from typing import cast

from bff_jax._files import atomic_path
from bff_jax.app.settings import PRESETS, Preset
from bff_jax.prior.checkpoints import has_checkpoint
from bff_jax.prior.nets import NetConfig
from bff_jax.prior.train import TrainConfig

SETTINGS = "settings.json"
DEFAULT_TRAIN_RUN = Path("runs/train_atc")


def slug(name: str) -> str:
    """A file-name form of an environment name: "ATC-S" -> "atcs"."""
    return name.lower().replace("-", "").replace(" ", "_")


@dataclasses.dataclass(frozen=True)
class RunDir:
    """One experiment's results folder."""

    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def write_json(self, name: str, record) -> Path:
        """Write `record` as <run>/<name> (JSON), atomically."""
        with atomic_path(self.path / name) as tmp:
            tmp.write_text(json.dumps(record, indent=1))
        return self.path / name

    def write_text(self, name: str, text: str) -> Path:
        with atomic_path(self.path / name) as tmp:
            tmp.write_text(text)
        return self.path / name

    def write_settings(self, record: dict) -> Path:
        return self.write_json(SETTINGS, record)

    def settings(self) -> dict:
        """The settings.json record; ValueError naming the file when it is missing or unreadable."""
        path = self.path / SETTINGS
        try:
            return json.loads(path.read_text())
        except OSError:
            raise ValueError(f"{path}: no settings file (not a run folder)") from None
        except ValueError as err:
            raise ValueError(f"{path}: not valid JSON: {err}") from None

    def resolutions(self) -> tuple[float, ...]:
        return tuple(float(r) for r in self.settings()["resolutions"])

    def trained(self) -> tuple[Preset, NetConfig, TrainConfig]:
        """(preset, network, training settings) the run's priors were trained with."""
        record = self.settings()
        preset = record.get("preset")
        if preset not in PRESETS:
            raise ValueError(f"{self.path / SETTINGS}: unknown preset {preset!r}")
        return cast(Preset, preset), NetConfig.from_dict(record["net"]), TrainConfig(**record["train"])

    def prior_dir(self, resolution: float) -> Path:
        return self.path / "priors" / f"{resolution:g}"

    def prior_dirs(self, resolutions=None) -> dict[float, Path]:
        """resolution -> trained network folder, for the given or the run's own resolutions."""
        return {r: self.prior_dir(r) for r in (self.resolutions() if resolutions is None else resolutions)}

    def has_trained_priors(self) -> bool:
        """settings.json and a complete checkpoint for each of its resolutions."""
        try:
            dirs = self.prior_dirs()
        except (ValueError, KeyError, TypeError):
            return False
        return all(has_checkpoint(d) for d in dirs.values())

    def curves_file(self, name: str) -> Path:
        """<run>/curves_<name>.json (name e.g. "atc", "kth", "eth")."""
        return self.path / f"curves_{name}.json"

    def prior_map_file(self, environment: str, resolution: float, tag: str = "", suffix: str = ".npz") -> Path:
        """<run>/prior_<environment>_<res>[_<tag>]<suffix>, suffix ".npz", "_directions.png" or "_arrows.png"."""
        extra = "_" + tag.strip().replace(" ", "_") if tag.strip() else ""
        return self.path / f"prior_{slug(environment)}_{resolution:g}{extra}{suffix}"


def pretrained() -> RunDir:
    """The priors trained on the embedded mall and shipped with the package (a train_atc run folder)."""
    return RunDir(Path(str(importlib.resources.files("bff_jax") / "pretrained")))


def choose_priors(path: str | Path | None) -> tuple[RunDir, str]:
    """The run whose priors to use, and why: the given folder, else a complete runs/train_atc, else the shipped ones."""
    if path:
        return RunDir(Path(path)), "from --priors"
    if RunDir(DEFAULT_TRAIN_RUN).has_trained_priors():
        return RunDir(DEFAULT_TRAIN_RUN), "the latest train_atc run"
    return pretrained(), "the pretrained priors shipped with the package"
