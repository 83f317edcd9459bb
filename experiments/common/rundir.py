"""Run folders: where an experiment's settings, trained priors, curves, tables and figures lie.

    <run>/settings.json                           the Settings (and data source) of the run
    <run>/priors/<resolution>/                    one trained network per input resolution (m/px):
        checkpoints/, history.json, history.csv, loss.png
    <run>/prior_<environment>_<res>[_<tag>].npz   prior maps (+ _directions.png, _arrows.png)
    <run>/curves_<name>.json                      curves, schema bff_jax.curves/1
    <run>/table1.md, table1.json, fig3.png, fig4_<name>.png
    <run>/maps/<scene>.yaml (+ .pgm), scene_<scene>.png       world-frame maps of real scenes

The priors shipped with the package are run folders too (`run_dir("pretrained:NAME")`).
The file names every experiment shares are made here; an experiment names its own other files.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import cast

from bff_jax import pretrained
from bff_jax._files import atomic_path, json_safe
from bff_jax.errors import ConfigError
from bff_jax.io import atc_hourly, registry
from bff_jax.prior.checkpoints import has_checkpoint
from bff_jax.prior.nets import NetConfig
from bff_jax.prior.train import RESUME_FIELDS, TrainConfig
from experiments.common.settings import PRESETS, Preset, S

SETTINGS = "settings.json"
DEFAULT_TRAIN_RUN = Path("runs/train_atc")


def slug(name: str) -> str:
    """A file-name form of an environment name: "ATC-S" -> "atcs"."""
    return name.lower().replace("-", "").replace(" ", "_")


@dataclasses.dataclass(frozen=True)
class RunDir:
    """One experiment's results folder: its file names, and reading and writing its records."""

    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"{self.path}: is a file, not a run folder")

    # Where things lie.

    @property
    def settings_file(self) -> Path:
        return self.path / SETTINGS

    def prior_dir(self, resolution: float) -> Path:
        """priors/<resolution>/: the network trained at this input resolution (m/px)."""
        return self.path / "priors" / f"{resolution:g}"

    def prior_dirs(self, resolutions=None) -> dict[float, Path]:
        """resolution -> trained network folder, for the given or the run's own resolutions."""
        return {r: self.prior_dir(r) for r in (self.resolutions() if resolutions is None else resolutions)}

    def prior_map_file(self, environment: str, resolution: float, tag: str = "", suffix: str = ".npz") -> Path:
        """prior_<environment>_<res>[_<tag>]<suffix>, suffix ".npz", "_directions.png" or "_arrows.png"."""
        extra = "_" + tag.strip().replace(" ", "_") if tag.strip() else ""
        return self.path / f"prior_{slug(environment)}_{resolution:g}{extra}{suffix}"

    def curves_file(self, name: str) -> Path:
        """curves_<name>.json (name e.g. "atc", "kth", "eth", "hotel_mall_priors")."""
        return self.path / f"curves_{name}.json"

    @property
    def table_files(self) -> tuple[Path, Path]:
        """Table I as Markdown and JSON."""
        return self.path / "table1.md", self.path / "table1.json"

    @property
    def heldout_figure_file(self) -> Path:
        """The held-out log-score curves, one panel per environment."""
        return self.path / "heldout.png"

    @property
    def fig3_file(self) -> Path:
        """Fig. 3: the curves, one panel per environment."""
        return self.path / "fig3.png"

    def fig4_file(self, name: str) -> Path:
        """Fig. 4 of one environment: prior, BFF, FF and the gold standard as arrows."""
        return self.path / f"fig4_{name}.png"

    def map_file(self, scene: str) -> Path:
        """maps/<scene>.yaml: a scene's occupancy map as a ROS map (its image beside it)."""
        return self.path / "maps" / f"{scene}.yaml"

    def scene_figure_file(self, scene: str) -> Path:
        """A real scene's map with some of its people's tracks drawn over it."""
        return self.path / f"scene_{scene}.png"

    # Records.

    def write_json(self, path: Path, record) -> Path:
        """Write `record` as strict JSON to `path` (one of this run's files), atomically: a non-finite float
        becomes the string "-inf", "inf" or "nan"."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(json_safe(record), indent=1, allow_nan=False))
        return path

    def write_text(self, path: Path, text: str) -> Path:
        with atomic_path(path) as tmp:
            tmp.write_text(text)
        return path

    def write_settings(self, record: dict, training: tuple[str, ...] = ()) -> Path:
        """settings.json; refused (ConfigError, the folder left as it was) where networks trained in this folder
        were made with another network, other training settings (`RESUME_FIELDS`), more epochs than `record`
        asks for, or other values of the top-level `training` fields (what the networks learn from)."""
        differ = self._training_differs(record, training)
        if differ:
            raise ConfigError(
                f"{self.path}: its networks were trained with other settings or data (run folder, requested): "
                f"{'; '.join(differ)} (to start afresh, choose another --workdir or remove {self.path})"
            )
        return self.write_json(self.settings_file, record)

    def _training_differs(self, record: dict, training: tuple[str, ...]) -> list[str]:
        trained = (self.path / "priors").is_dir() and any(has_checkpoint(d) for d in (self.path / "priors").iterdir())
        if not (trained and self.settings_file.is_file()):
            return []
        saved, wanted = self.settings(), json.loads(json.dumps(json_safe(record)))  # tuples as lists, as read back
        differ = [
            f"{k} {saved.get(k)!r:.80} vs {wanted.get(k)!r:.80}"
            for k in training
            if _resolved(saved.get(k)) != _resolved(wanted.get(k))
        ]
        if self._architecture(saved) != self._architecture(wanted):
            differ.append("network settings (net)")
        old, new = saved.get("train", {}), wanted.get("train", {})
        differ += [f"train.{k} {old.get(k)!r} vs {new.get(k)!r}" for k in RESUME_FIELDS if old.get(k) != new.get(k)]
        asked = wanted.get("resolutions") or []
        done = max((self._epochs_trained(self.prior_dir(float(r))) for r in asked), default=0)
        if isinstance(new.get("epochs"), int) and new["epochs"] < done:
            differ.append(f"train.epochs: {done} already trained vs {new['epochs']}")
        return differ

    @staticmethod
    def _architecture(record: dict):
        try:
            return NetConfig.from_dict(record["net"]).architecture()
        except (KeyError, TypeError, ValueError):
            return record.get("net")

    @staticmethod
    def _epochs_trained(folder: Path) -> int:
        try:
            history = json.loads((folder / "history.json").read_text())
        except (OSError, ValueError):
            return 0
        return len(history) if isinstance(history, list) else 0

    def seen_scenes(self) -> set[str]:
        """The real scenes the run's networks were trained on, by registry name ("atc" for ATC hours); none for
        a folder without settings.json (no run)."""
        if not self.settings_file.is_file():
            return set()
        source = self.settings().get("data_source", {})
        if not isinstance(source, dict):
            return set()
        seen = set(source.get("scenes", {}))
        if "atc" in source or "ATC" in str(source.get("dataset", "")):
            seen.add("atc")
        return seen

    def seen_atc_hours(self, data_dir: str | Path) -> set[int]:
        """The hours of the ATC day in `data_dir` (a folder of that day's name) whose tracks the run's networks
        were trained or validated on; none for a folder without settings.json."""
        if not self.settings_file.is_file():
            return set()
        source = self.settings().get("data_source", {})
        if not isinstance(source, dict):
            return set()
        day, texts = _day(data_dir), []  # a link to the day's folder, or ../ in it, is that day
        if "ATC" in str(source.get("dataset", "")) and _day(source.get("path")) == day:  # real_atc
            texts.append(source.get("train_hours", ""))  # their _train files trained, their _test files validated
        atc = source.get("atc")
        if isinstance(atc, dict) and _day(atc.get("path")) == day:  # train_corpus with the ATC hours
            texts.append(atc.get("hours", ""))
        scene = (source.get("scenes") or {}).get("atc")
        if isinstance(scene, dict) and scene.get("folder") == day:  # the registry's ATC scene
            texts.append(registry.ATC_AFTERNOON)
        try:
            return {h for text in texts for h in atc_hourly.parse_hours(text)}
        except ValueError as err:
            raise ConfigError(f"{self.settings_file}: data_source: ATC hours: {err}") from None

    def settings(self) -> dict:
        """The settings.json record; ValueError naming the file when it is missing or unreadable."""
        try:
            return json.loads(self.settings_file.read_text())
        except OSError:
            raise ConfigError(f"{self.settings_file}: no settings file (not a run folder)") from None
        except ValueError as err:
            raise ConfigError(f"{self.settings_file}: not valid JSON: {err}") from None

    def resolutions(self) -> tuple[float, ...]:
        try:
            return tuple(float(r) for r in self.settings()["resolutions"])
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"{self.settings_file}: no valid resolutions ({err})") from None

    def trained(self) -> tuple[Preset, NetConfig, TrainConfig]:
        """(preset, network, training settings) the run's priors were trained with."""
        record = self.settings()
        preset = record.get("preset")
        if preset not in PRESETS:
            raise ConfigError(f"{self.settings_file}: unknown preset {preset!r}")
        try:
            return cast(Preset, preset), NetConfig.from_dict(record["net"]), TrainConfig(**record["train"])
        except (KeyError, TypeError) as err:
            raise ConfigError(f"{self.settings_file}: no valid network or training settings ({err})") from None

    def best_resolution(self) -> float:
        """The resolution whose network reached the lowest validation loss in this run (no test scene chooses)."""
        best = {}
        for resolution, folder in self.prior_dirs().items():
            history = json.loads((folder / "history.json").read_text())
            best[resolution] = min(h["val_loss"] for h in history)
        return min(best, key=lambda r: best[r])

    def has_trained_priors(self) -> bool:
        """Whether the run is complete as a source of priors: settings.json and a checkpoint per resolution."""
        try:
            dirs = self.prior_dirs()
        except ValueError:
            return False
        return all(has_checkpoint(d) for d in dirs.values())

    def settings_for_priors(self, settings: S) -> S:
        """`settings` with the network, training settings, resolutions and preset the run's priors were trained
        with (the evaluation settings stay the caller's)."""
        if not self.has_trained_priors():
            raise ConfigError(
                f"{self.path} holds no trained priors (settings.json and priors/<resolution>/checkpoints); "
                "run experiments.train_atc first"
            )
        preset, net, train = self.trained()
        net = dataclasses.replace(net, conv=settings.net.conv)  # a speed setting: the caller's, not the run's
        return dataclasses.replace(settings, net=net, train=train, resolutions=self.resolutions(), preset=preset)


def _day(folder) -> str:
    """The name of the folder a path leads to (through links and ..), or its own name where it leads nowhere."""
    path = Path(str(folder))
    return path.resolve().name if path.exists() else path.name


def _resolved(value):
    """A setting with the folders it names made absolute: `bff_jax/data` and its absolute path are one data source."""
    if isinstance(value, dict):
        return {k: _resolved(v) if k in ("path", "data_dir") else v for k, v in value.items()}
    if isinstance(value, str) and value and Path(value).exists():
        return str(Path(value).resolve())
    return value


def run_dir(text: str | Path, field: str | None = None) -> RunDir:
    """A run folder, or a shipped set named `pretrained:<name>`; errors name the setting `field` it came from."""
    text = str(text)
    named = f"{field}: " if field else ""
    if text.startswith(pretrained.PREFIX):  # a shipped set is a run folder: settings.json and priors/<res>/
        try:
            return RunDir(pretrained.load(text).folder)
        except ConfigError as err:
            raise ConfigError(f"{named}{err}") from None
    if not Path(text).is_dir():
        what = "a file, not a folder" if Path(text).exists() else "no such folder"
        raise ConfigError(f"{named}{text}: {what} (expected a run folder or {pretrained.PREFIX}NAME)")
    return RunDir(Path(text))


def choose_priors(
    path: str | Path | None, latest_run: bool = True, unseen: frozenset = frozenset()
) -> tuple[RunDir, str]:
    """The run whose priors to use, and why: the given folder or `pretrained:<name>`, else (with
    `latest_run`) a complete runs/train_atc, else the shipped set of `default_pretrained`.

    With `unseen` (registry scene names the run scores), given priors trained on one of them are refused and
    the default is chosen among the shipped sets that never saw them.
    """
    if path:
        chosen = run_dir(path, "priors")
        if seen := sorted(chosen.seen_scenes() & unseen):
            raise ConfigError(
                f"priors: {path} was trained on {', '.join(seen)}, which this run scores as unseen; use a network "
                "that never saw it (pretrained:corpus)"
            )
        return chosen, "from the priors setting"
    if latest_run and RunDir(DEFAULT_TRAIN_RUN).has_trained_priors():
        return RunDir(DEFAULT_TRAIN_RUN), "the latest train_atc run"
    prior_set, _, why = pretrained.default()
    if RunDir(prior_set.folder).seen_scenes() & unseen:
        sets = pretrained.read_manifest()["sets"]
        blind = {n: e for n, e in sets.items() if not RunDir(pretrained.load(n).folder).seen_scenes() & unseen}
        if not blind:
            raise ConfigError(f"priors: every shipped set was trained on {', '.join(sorted(unseen))}; give a run")
        entry = pretrained.choose_default(blind)
        prior_set = pretrained.load(entry["set"])
        why = f"the default set saw {', '.join(sorted(unseen))}; {entry['why']}, among the sets that never did"
    return RunDir(prior_set.folder), f"the shipped set {pretrained.PREFIX}{prior_set.name} ({why})"
