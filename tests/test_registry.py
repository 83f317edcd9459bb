"""The scene registry: every entry complete, every real scene loads with whole people on each side of its split."""

from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax.errors import InputError
from bff_jax.io import registry

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"

REAL = {e.name: e for e in registry.REAL}


def test_every_entry_says_what_it_is():
    entries = registry.entries()
    assert set(REAL) == {
        "atc",
        "thor3",
        "eth",
        "hotel",
        "grand_central",
        "ucy_zara",
        "juelich_bicorridor",
        "juelich_bottleneck",
    }
    assert {"sim-atc", "sim-kth"} <= set(entries) and any(n.startswith("corpus:") for n in entries)
    for e in entries.values():
        assert e.description and e.person and e.licence and e.citation and e.unknown_means, e.name
        assert e.rate_hz > 0 and e.unknown in (0.0, 1.0) and e.split in ("files", "alternate", "random", "time")
        assert (e.folder is None) == (e.kind == "simulated")
        assert "reader" not in e.to_dict() and e.to_dict()["name"] == e.name
    assert REAL["atc"].split == "files" and REAL["eth"].unknown == 0.0 and REAL["thor3"].unknown == 1.0
    assert "id // 100" in REAL["grand_central"].person


def test_unknown_names_and_missing_roots_are_named():
    with pytest.raises(InputError, match="unknown name 'nowhere'; known: atc"):
        registry.load_scene("nowhere")
    with pytest.raises(InputError, match="data_root"):
        registry.load_scene("thor3")
    for speed in (float("nan"), "x", -1.0):  # every scene's reader, the ETH ones too, is given a checked one
        with pytest.raises(ValueError, match="min_speed must be a finite number of m/s >= 0"):
            registry.load_scene("eth", "/nowhere", min_speed=speed)


@pytest.mark.parametrize("name", ["sim-kth", "sim-atc"])
def test_shipped_scenes_load_with_disjoint_people(name):
    scene = registry.load_scene(name)
    pool, ev = scene.pool_tracks(), scene.evaluation_tracks()
    assert len(pool) and len(ev) and not set(pool.person_id) & set(ev.person_id)
    assert scene.grid().shape[0] > 0 and scene.pool.dtype == bool


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_scenes_load_with_disjoint_people(name):
    folder = SHARED / REAL[name].folder
    if not ON_CI and not folder.is_dir():
        pytest.skip(f"{folder} is not here (the shared real data)")
    scene = registry.load_scene(name, SHARED)
    pool, ev = scene.pool_tracks(), scene.evaluation_tracks()
    assert len(pool) > 0 and len(ev) > 0
    assert not set(np.unique(pool.person_id)) & set(np.unique(ev.person_id))
    assert np.all(pool.velocity[np.isfinite(pool.velocity)] >= REAL[name].min_speed)
    if name == "grand_central":
        assert pool.person_id.max() < 20_000  # ids of people, not of track pieces (file * 100 + piece)
    if name == "atc":
        assert len(np.unique(pool.person_id)) == 7218
