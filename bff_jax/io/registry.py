"""Named scenes: where each dataset lies, how to read it, who a person is, and how its people split.

Real scenes lie under a data root laid out like `../shared/data` (one folder
a dataset; their files are never shipped); the embedded simulated scenes and
the corpus's test buildings come with the package. `load_scene(name, root)`
gives a `Scene` with its tracks (person ids already per person), map, and
pool mask (True: pool people, whose first n build the models; False:
evaluation people), by the entry's own split where it has one (the ATC day's
`_train`/`_test` files) or by `bff_jax.heldout.split_people`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bff_jax.defaults import DEFAULT_MIN_SPEED
from bff_jax.errors import FormatError, InputError
from bff_jax.heldout import split_people
from bff_jax.io import atc_hourly, corpus, datasets, ewap, thor
from bff_jax.io.maps import OccupancyMap, read_ros_map
from bff_jax.io.tracks import Tracks, check_min_speed, read_headerless_csv
from bff_jax.trajectories import motion_angles_from_positions, resample_mask, speeds_from_positions

ATC_AFTERNOON = "15-20"  # the hours the ATC scene holds: the shipped atc-real set was trained on 9-14
# Comparable scenes (`load_comparable`): one observation is one second of a walking person.
COMPARABLE_RATE_HZ = 1.0
COMPARABLE_MIN_SPEED = DEFAULT_MIN_SPEED
CAMERA = "outside the camera's view: ground nobody could be seen on, mapped as free (unknown = 0)"
UNEXPLORED = "unexplored or outside the building: mapped as occupied (unknown = 1)"
NONE_UNKNOWN = "the map has no unknown cells"


@dataclasses.dataclass(frozen=True)
class Entry:
    """One named scene.

    Attributes:
      name: the registry key.
      description: what and where it is.
      kind: "real" or "simulated".
      folder: under the data root; None for scenes shipped in the package.
      rate_hz: observations per second and person.
      unknown: the value unknown map cells take in the prior's windows.
      unknown_means: what the map's unknown space is.
      person: who a person is (what the files' ids are).
      split: "files" (the scene's own pool and evaluation files; for the ATC
        day a person in both, walking across an hour's end, is pool) or a
        `split_people` method.
      licence: the source's terms, in short.
      citation: what to cite.
      grid_origin: the floor-field grid's origin; None: the map's.
      min_speed: slower observations are dropped (their angle is no direction).
    """

    name: str
    description: str
    kind: str
    folder: str | None
    rate_hz: float
    unknown: float
    unknown_means: str
    person: str
    split: str
    licence: str
    citation: str
    reader: Callable[[Path | None, float], tuple[OccupancyMap, Tracks, np.ndarray | None]]
    grid_origin: tuple[float, float] | None = None
    min_speed: float = DEFAULT_MIN_SPEED

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "reader"}


@dataclasses.dataclass(frozen=True)
class Scene:
    """A loaded scene.

    Attributes:
      entry: its registry entry.
      occupancy: the map.
      tracks: every observation (person ids per person).
      pool: (n,) bool, True for pool people, False for evaluation people.
    """

    entry: Entry
    occupancy: OccupancyMap
    tracks: Tracks
    pool: np.ndarray

    def grid(self, resolution: float = 1.0):
        """The floor-field grid: from the entry's origin (else the map's), covering the map."""
        origin = self.entry.grid_origin or self.occupancy.origin
        return datasets.floor_field_grid(self.occupancy, origin, resolution)

    def pool_tracks(self) -> Tracks:
        return self.tracks[self.pool]

    def evaluation_tracks(self) -> Tracks:
        return self.tracks[~self.pool]


def _folder(root: Path | None, name: str) -> Path:
    if root is None:
        raise InputError(f"data_root: scene folder {name}/ needs a data root (e.g. ../shared/data)")
    folder = Path(root) / name
    if not folder.is_dir():
        raise FormatError(f"{folder}: no such folder (the scene's data; see its README)")
    return folder


def _atc(root: Path | None, min_speed: float):
    folder = _folder(root, "atc-20121024")
    parts = [atc_hourly.load_hours(folder, ATC_AFTERNOON, (part,), min_speed).tracks for part in atc_hourly.PARTS]
    tracks = Tracks.concatenate(parts)
    # A walk across an hour's end can land in one hour's _train file and the next hour's _test file: such a
    # person goes to the pool whole, so that no person is on both sides.
    pool = np.isin(tracks.person_id, parts[0].person_id)
    return atc_hourly.load_map(folder), tracks, pool


def _thor(root: Path | None, min_speed: float):
    room = thor.load_room(_folder(root, "thor"), min_speed)
    return room.occupancy, room.tracks, None


def _ewap(scene: str):
    def read(root: Path | None, min_speed: float):
        loaded = ewap.load_scene(_folder(root, "ewap"), f"seq_{scene}")
        tracks = ewap.moving(loaded.tracks)
        slow = tracks.velocity < min_speed
        kept = dataclasses.replace(tracks[~slow], n_slow=tracks.n_slow + int(slow.sum()))
        return loaded.occupancy, kept, None

    return read


def _csv_scene(name: str, pieces_per_person: int = 1):
    """A folder <name>/ with <name>.yaml (ROS map) and <name>.csv (headerless time, id, x, y, v, angle)."""

    def read(root: Path | None, min_speed: float):
        folder = _folder(root, name)
        tracks = read_headerless_csv(folder / f"{name}.csv", min_speed=min_speed)
        if pieces_per_person > 1:
            tracks = dataclasses.replace(tracks, person_id=tracks.person_id // pieces_per_person)
        return read_ros_map(folder / f"{name}.yaml"), tracks, None

    return read


def _embedded_atc(root: Path | None, min_speed: float):
    data = datasets.default_data_dir()
    train = datasets.load_atc_day(data, datasets.ATC_TRAIN_DAY, min_speed)
    test = datasets.load_atc_day(data, datasets.ATC_TEST_DAY, min_speed)
    test = dataclasses.replace(test, person_id=test.person_id + int(train.person_id.max()) + 1)
    pool = np.concatenate([np.ones(len(train), bool), np.zeros(len(test), bool)])
    return datasets.load_atc_map(data), Tracks.concatenate([train, test]), pool


def _embedded_kth(root: Path | None, min_speed: float):
    data = datasets.default_data_dir()
    return datasets.load_kth_map(data), datasets.load_kth_tracks(data, min_speed), None


def _building(folder: Path):
    def read(root: Path | None, min_speed: float):
        building = corpus.load_building(folder)
        return building.occupancy, building.tracks(min_speed), None

    return read


_SIM = "simulated by this project (JuPedSim); shipped under the project's MIT license"
_JUELICH = (
    "Jülich Pedestrian Dynamics Data Archive (ped.fz-juelich.de/da), via PedPy; cite the archive entry and PedPy "
    "(doi:10.5281/zenodo.7386931)"
)
_OPENTRAJ = "files via github:crowdbotp/OpenTraj"


def _real(name, description, folder, rate, unknown, means, reader, licence, citation, **extra) -> Entry:
    person = extra.pop("person", "one id per person")
    split = extra.pop("split", "alternate")
    return Entry(
        name, description, "real", folder, rate, unknown, means, person, split, licence, citation, reader, **extra
    )


REAL = (
    _real(
        "atc",
        f"ATC shopping centre, Osaka, 24 Oct 2012, hours {ATC_AFTERNOON} (the afternoon)",
        "atc-20121024",
        1.0,
        1.0,
        "none: unknown space was painted free in this map",
        _atc,
        "research use only; not redistributed",
        "D. Brščić, T. Kanda, T. Ikeda, T. Miyashita, IEEE THMS 43(6), 2013",
        split="files",
        person="one id per person within the day (a walk across an hour's end can be in two files)",
        grid_origin=datasets.ATC_GRID_ORIGIN,
    ),
    _real(
        "thor3",
        "THÖR lab room with three obstacles (one run)",
        "thor",
        2.5,
        1.0,
        UNEXPLORED,
        _thor,
        "THÖR dataset terms (research use); the CLiFF-LHMP demo copy",
        "A. Rudenko et al., THÖR, IEEE RA-L 5(2), 2020",
    ),
    _real(
        "eth",
        "ETH main building entrance (EWAP)",
        "ewap",
        2.5,
        0.0,
        CAMERA,
        _ewap("eth"),
        "free for academic and non-commercial use",
        "S. Pellegrini, A. Ess, K. Schindler, L. van Gool, ICCV 2009",
        # Every annotated step moves (angles from successive positions; undefined ones dropped): no speed cut,
        # as the transfer experiments read these scenes.
        min_speed=0.0,
    ),
    _real(
        "hotel",
        "sidewalk and tram stop in front of a hotel, Zurich (EWAP)",
        "ewap",
        2.5,
        0.0,
        CAMERA,
        _ewap("hotel"),
        "free for academic and non-commercial use",
        "S. Pellegrini, A. Ess, K. Schindler, L. van Gool, ICCV 2009",
        # Every annotated step moves (angles from successive positions; undefined ones dropped): no speed cut,
        # as the transfer experiments read these scenes.
        min_speed=0.0,
    ),
    _real(
        "grand_central",
        "New York Grand Central Terminal, main concourse (approximate metric frame)",
        "grand_central",
        1.25,
        0.0,
        CAMERA,
        _csv_scene("grand_central", pieces_per_person=100),
        f"no licence issued; research use ({_OPENTRAJ})",
        "B. Zhou, X. Wang, X. Tang, CVPR 2011; S. Yi, H. Li, X. Wang, CVPR 2015",
        person="id // 100: the files' ids are track pieces (file * 100 + piece)",
    ),
    _real(
        "ucy_zara",
        "UCY Zara shop front, Nicosia (three videos of one view)",
        "ucy_zara",
        2.5,
        0.0,
        CAMERA,
        _csv_scene("ucy_zara"),
        f"free for use with credit to the authors ({_OPENTRAJ})",
        "A. Lerner, Y. Chrysanthou, D. Lischinski, Computer Graphics Forum 26(3), 2007",
    ),
    _real(
        "juelich_bicorridor",
        "bidirectional flow in a 4 m corridor (laboratory experiment bi_corr_400_b_03)",
        "juelich_bicorridor",
        5.0,
        1.0,
        NONE_UNKNOWN,
        _csv_scene("juelich_bicorridor"),
        "archive data, believed CC BY 4.0 (not verified)",
        _JUELICH,
    ),
    _real(
        "juelich_bottleneck",
        "crowd in front of a 0.5 m entrance bottleneck (laboratory experiment 040_c_56_h-)",
        "juelich_bottleneck",
        5.0,
        1.0,
        NONE_UNKNOWN,
        _csv_scene("juelich_bottleneck"),
        "archive data, believed CC BY 4.0 (not verified)",
        _JUELICH + "; M. Adrian et al., J. R. Soc. Interface 2020",
        # Median speed 0.14 m/s: below 0.3 m/s the angle of successive 0.2 s points is mostly jitter.
        min_speed=0.3,
    ),
)


def _simulated_entry(name: str, description: str, person: str, split: str, reader, **extra) -> Entry:
    """A scene this project simulated: 1 Hz, unknown space occupied, under the project's licence."""
    return Entry(
        name, description, "simulated", None, 1.0, 1.0, UNEXPLORED, person, split, _SIM, "this project", reader, **extra
    )


def _simulated() -> tuple[Entry, ...]:
    entries = (
        _simulated_entry(
            "sim-atc",
            "the embedded simulated mall (ATC layout): pool the training day, evaluation the test day",
            "one id per simulated walker and day",
            "files",
            _embedded_atc,
            grid_origin=datasets.ATC_GRID_ORIGIN,
        ),
        _simulated_entry(
            "sim-kth",
            "the embedded simulated library (KTH layout)",
            "one id per simulated walker",
            "alternate",
            _embedded_kth,
            grid_origin=datasets.KTH_GRID_ORIGIN,
        ),
    )
    return (*entries, *corpus_entries(corpus.default_corpus_dir()))


def corpus_entries(corpus_dir: str | Path) -> tuple[Entry, ...]:
    """An entry "corpus:<name>" for each test building of a corpus (the buildings whose tracks it keeps)."""
    index = corpus.read_index(corpus_dir)
    return tuple(
        _simulated_entry(
            f"corpus:{b['name']}",
            f"corpus test building {b['name']}",
            "one id per simulated walker",
            "alternate",
            _building(Path(corpus_dir) / b["name"]),
        )
        for b in index["buildings"]
        if b["role"] in corpus.TRACK_ROLES
    )


def entries() -> dict[str, Entry]:
    """Every named scene: the real ones (under a data root), then the shipped simulated ones."""
    return {e.name: e for e in (*REAL, *_simulated())}


REAL_NAMES = tuple(e.name for e in REAL)


def entry(name: str) -> Entry:
    if not isinstance(name, str):
        raise InputError(f"scene: a name must be a str, got {type(name).__name__}")
    known = entries()
    if name not in known:
        raise InputError(f"scene: unknown name {name!r}; known: {', '.join(known)}")
    return known[name]


def load_scene(
    name: str | Entry, data_root: str | Path | None = None, min_speed: float | None = None, seed: int = 0
) -> Scene:
    """The named scene, read from `data_root` (real scenes) or the package (simulated ones).

    Args:
      name: a registry name (`entries()`), or an entry (e.g. of `corpus_entries`).
      data_root: the folder holding the real scenes' folders, e.g. ../shared/data.
      min_speed: drop slower observations; default the entry's.
      seed: for a "random" split.
    """
    e = name if isinstance(name, Entry) else entry(name)
    if data_root is not None and not isinstance(data_root, (str, Path)):
        raise InputError(f"data_root: a folder path, got {type(data_root).__name__}")
    speed = e.min_speed if min_speed is None else min_speed
    check_min_speed(speed)
    occupancy, tracks, pool = e.reader(None if data_root is None else Path(data_root), speed)
    if len(tracks) == 0:
        raise FormatError(f"scene {e.name}: no observations at or above {speed:g} m/s")
    if pool is None:
        pool = split_people(tracks.person_id, tracks.time, e.split, seed)
    return Scene(e, occupancy, tracks, pool)


def comparable(scene: Scene, rate_hz: float = COMPARABLE_RATE_HZ, min_speed: float = COMPARABLE_MIN_SPEED) -> Scene:
    """The scene as every scene is measured for training and transfer: one observation a second of walking.

    Each person's track is thinned to `rate_hz` (`resample_mask`); the
    direction and speed of a kept row are those of the step to the person's
    next kept row (the last row takes the step before), so the direction is
    where the person is a second later, whatever the source's rate or its
    tracker's angle; rows slower than `min_speed` (standing people) and a
    person's only row (no step) are dropped and counted in `n_slow` and
    `n_dropped`. Read the scene with min_speed 0 (`load_comparable` does).
    """
    if isinstance(min_speed, bool) or not isinstance(min_speed, (int, float)) or not 0 <= min_speed < float("inf"):
        raise InputError(f"min_speed: must be a number of m/s >= 0, got {min_speed!r}")
    t = scene.tracks
    keep = resample_mask(t.person_id, t.time, rate_hz)
    thin, pool = t[keep], scene.pool[keep]
    angle = motion_angles_from_positions(thin.person_id, thin.time, thin.x, thin.y)
    speed = speeds_from_positions(thin.person_id, thin.time, thin.x, thin.y)
    defined = np.isfinite(speed)  # a person's only row has no step; one that stood exactly still has speed 0
    moving = defined & (speed >= min_speed) & np.isfinite(angle)
    tracks = dataclasses.replace(thin, motion_angle=angle, velocity=speed)[moving]
    tracks = dataclasses.replace(
        tracks,
        n_dropped=t.n_dropped + int((~defined).sum()),
        n_slow=t.n_slow + int((defined & ~moving).sum()),
    )
    if len(tracks) == 0:
        raise FormatError(f"scene {scene.entry.name}: no observations of {min_speed:g} m/s or more at {rate_hz:g} Hz")
    return Scene(scene.entry, scene.occupancy, tracks, pool[moving])


def load_comparable(
    name: str | Entry,
    data_root: str | Path | None = None,
    rate_hz: float = COMPARABLE_RATE_HZ,
    min_speed: float = COMPARABLE_MIN_SPEED,
    seed: int = 0,
) -> Scene:
    """`load_scene` with every row, made `comparable`: the same rate and standing rule for every scene."""
    return comparable(load_scene(name, data_root, min_speed=0.0, seed=seed), rate_hz, min_speed)
