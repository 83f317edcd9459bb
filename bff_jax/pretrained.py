"""The prior networks shipped with the package: a manifest, lookup, and the choice of set and resolution.

    bff_jax/pretrained/manifest.json          the manifest (schema `bff_jax.pretrained/1`)
    bff_jax/pretrained/<set>/settings.json    the settings of the run that trained the set
    bff_jax/pretrained/<set>/priors/<m/px>/   one checkpoint folder per input resolution
                                              (`bff_jax.prior.checkpoints`), with its history.json

The manifest names each set's training data with its citation and terms,
its resolutions, the best validation loss of each network, the calibration
weight of each network where it has one (`calibration`, applied to every
prior map made from it), and its scores on real scenes no network of the set
saw; `default` names the set and resolution `bff prior` uses: fixed by
hand ("fixed": true, kept by `default_entry`) or chosen by a score
(`choose_default`). Nothing here imports JAX.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import numbers
from collections.abc import Mapping
from pathlib import Path

from bff_jax._files import read_json
from bff_jax.errors import ConfigError, FormatError

PREFIX = "pretrained:"
SCHEMA = "bff_jax.pretrained/1"
MANIFEST = "manifest.json"
# The score that picks the default: the mean over these scenes of the held-out log score at n = 0 (the prior
# scored on the scene's evaluation people) as % of the way from uniform to their own floor field.
SCORE = "mean_log_percent"
SCORE_TEXT = "mean held-out log-score % at n = 0"
SCORED_SCENES = ("thor3", "eth", "hotel")
# What a manifest keeps of `experiments.score_priors`' record.
SCORE_FIELDS = (
    "scenes",
    "log",
    "log_percent",
    "mean_log_percent",
    "own_ff_log",
    "percent",
    "mean_percent",
    "L",
    "upper_bound",
    "n",
)


@dataclasses.dataclass(frozen=True)
class PriorSet:
    """One shipped set of prior networks, as the manifest describes it.

    Attributes:
      name: the set's name (`pretrained:<name>`).
      folder: where its files lie.
      description: one line on what it is.
      training_data: what it was trained on: kind, dataset, hours, citation and terms where real.
      resolutions: network input resolutions in m/px, one network each.
      scales: the window scales each network reads, as multiples of its resolution ((1,) for one scale).
      preset: the experiment preset the networks were trained with.
      validation: m/px -> best validation loss of that network, its epoch and the epochs trained.
      calibration: m/px -> the network's calibration record ({"temper": uniform share, "fitted": how, and
        optionally "blend": {"network", "resolution", "share"}}).
      scores: at n = 0 on real scenes no network of the set saw, per scene and m/px: the held-out log
        score ("log", nats/obs) and its % of the way from uniform to the evaluation people's own floor field
        ("log_percent", averaged in "mean_log_percent"), and the paper's in-sample L and % ("L",
        "percent", "mean_percent"); empty when never scored.
    """

    name: str
    folder: Path
    description: str
    training_data: dict
    resolutions: tuple[float, ...]
    scales: tuple[int, ...]
    preset: str
    validation: dict[float, dict]
    scores: dict
    calibration: dict[float, dict] = dataclasses.field(default_factory=dict)

    def checkpoint(self, resolution: float) -> Path:
        """The checkpoint folder of the network at `resolution` m/px; ConfigError naming the set's resolutions."""
        if (
            getattr(resolution, "shape", None) == ()
            and getattr(getattr(resolution, "dtype", None), "kind", "") in "iuf"
        ):
            resolution = float(resolution)  # a 0-d NumPy or JAX number
        if isinstance(resolution, bool) or not isinstance(resolution, numbers.Real):
            raise ConfigError(f"resolution: a number of metres per pixel, got {resolution!r:.40}")
        for r in self.resolutions:
            if abs(r - resolution) < 1e-6 * r:  # float32 0.8 is 0.800000012
                return self.folder / "priors" / f"{r:g}"
        have = ", ".join(f"{r:g}" for r in self.resolutions)
        raise ConfigError(f"{PREFIX}{self.name}: no network at {resolution:.10g} m/px; it has {have} m/px")

    def mean_score(self) -> dict[float, float]:
        """m/px -> the default-choosing `SCORE` over `SCORED_SCENES`; empty when unscored (a NaN score, or one
        that is not a number, leaves its resolution out)."""
        out = {}
        for r, v in self.scores.get(SCORE, {}).items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                out[float(r)] = float(v)
        return out

    def best_resolution(self) -> tuple[float, float | None]:
        """(m/px, its score): the best-scoring resolution, or the largest and None for an unscored set."""
        means = self.mean_score()
        if not means:
            return max(self.resolutions), None
        best = max(means, key=lambda r: means[r])
        return best, means[best]


def root() -> Path:
    """The folder of the shipped sets inside the installed package."""
    return Path(str(importlib.resources.files("bff_jax") / "pretrained"))


def read_manifest(path: str | Path | None = None) -> dict:
    """The manifest (default: the installed one); FormatError naming the file when it is unreadable."""
    path = Path(path) if path is not None else root() / MANIFEST
    record = read_json(path, "a manifest of the shipped priors")
    if not isinstance(record, dict) or record.get("schema") != SCHEMA or not isinstance(record.get("sets"), dict):
        raise FormatError(f"{path}: not a manifest of schema {SCHEMA}")
    return record


def names() -> list[str]:
    """The shipped sets, in the manifest's order."""
    return list(read_manifest()["sets"])


def load(name: str) -> PriorSet:
    """A shipped set by name (with or without the `pretrained:` prefix); ConfigError naming the known sets."""
    if not isinstance(name, str):
        raise ConfigError(f"name: a prior set's name (text), got {type(name).__name__}")
    name = name.removeprefix(PREFIX)
    sets = read_manifest()["sets"]
    if name not in sets:
        raise ConfigError(f"{PREFIX}{name}: no such prior set; shipped: {', '.join(sets)}")
    return _prior_set(name, sets[name])


def _prior_set(name: str, entry: Mapping) -> PriorSet:
    try:
        return PriorSet(
            name=name,
            folder=root() / entry["folder"],
            description=entry["description"],
            training_data=dict(entry["training_data"]),
            resolutions=tuple(float(r) for r in entry["resolutions"]),
            scales=tuple(int(m) for m in entry["scales"]),
            preset=str(entry["preset"]),
            validation={float(r): dict(v) for r, v in entry["validation"].items()},
            scores=dict(entry.get("scores", {})),
            calibration={float(r): dict(v) for r, v in entry.get("calibration", {}).items()},
        )
    except (KeyError, TypeError, ValueError) as err:
        raise FormatError(f"{root() / MANIFEST}: set {name!r}: missing or bad field ({err})") from None


def default() -> tuple[PriorSet, float, str]:
    """(set, m/px, why) that `bff prior` and the experiments use when none is named."""
    chosen = read_manifest()["default"]
    return load(chosen["set"]), float(chosen["resolution"]), chosen["why"]


def default_entry(sets: Mapping[str, Mapping], current: Mapping | None) -> dict:
    """The manifest's `default` after its sets changed: `current` where it is fixed and its set and
    resolution are still shipped, else `choose_default`."""
    if current and current.get("fixed"):
        entry = sets.get(str(current.get("set")), {})
        if "resolution" not in current:
            raise ConfigError(f"default: a fixed default names its set and resolution, got {dict(current)!r:.80}")
        if any(abs(float(r) - float(current["resolution"])) < 1e-9 for r in entry.get("resolutions", [])):
            return dict(current)
    return choose_default(sets)


def choose_default(sets: Mapping[str, Mapping]) -> dict:
    """The manifest's `default` entry for these set entries: the set and resolution with the highest
    `SCORE`; the first set at its largest resolution when none is scored."""
    if not sets:
        raise ConfigError("sets: no prior set to choose a default from")
    best = None
    for name, entry in sets.items():
        for r, value in entry.get("scores", {}).get(SCORE, {}).items():
            if not isinstance(value, numbers.Real) or isinstance(value, bool):
                raise ConfigError(f"sets: {name}: score {SCORE} at {r}: a number, got {value!r:.40}")
            if not math.isfinite(value):  # an unscored resolution (NaN) is no best
                continue
            if best is None or float(value) > best[2]:
                best = (name, float(r), float(value))
    if best is None:
        name = next(iter(sets))
        if not sets[name].get("resolutions"):
            raise ConfigError(f"sets: {name} lists no resolutions (a manifest entry of ship_priors has them)")
        return {"set": name, "resolution": max(map(float, sets[name]["resolutions"])), "why": "no set is scored"}
    scenes = ", ".join(SCORED_SCENES)
    return {
        "set": best[0],
        "resolution": best[1],
        "score": SCORE,
        "value": best[2],
        "why": f"highest {SCORE_TEXT} over {scenes}: {best[2]:.1f} %",
    }
