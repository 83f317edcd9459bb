"""A small corpus end to end: built, deterministic, resumed, loaded; the loader's errors; the crowd behaviours."""

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

if ON_CI:
    import jupedsim  # noqa: F401
    import shapely  # noqa: F401
else:
    pytest.importorskip("shapely", reason="scenes extra not installed (make scenes-deps)")
    pytest.importorskip("jupedsim", reason="jupedsim not installed: run `make scenes-deps` (CI does)")

from shapely.geometry import box

from bff_jax import average_likelihood, floor_field, transition_counts
from bff_jax.io import corpus as layout
from bff_jax.likelihood import UNIFORM, likelihood_curves
from bff_jax.realism import resample_index
from bff_jax.scenes import corpus, crowd, plans
from bff_jax.trajectories import trajectory_ends
from experiments.common import scenes as real
from experiments.common import settings as common_settings
from experiments.common.rundir import RunDir
from experiments.make_corpus import config as make_corpus_config
from experiments.make_corpus import main as make_corpus_cli
from experiments.make_corpus import run as make_corpus
from experiments.realism import main as realism_cli
from experiments.ship_priors import config as ship_config
from experiments.ship_priors import run as ship_priors
from experiments.train_corpus import config as train_corpus_config
from experiments.train_corpus import main as train_corpus_cli
from experiments.train_corpus import run as train_corpus
from experiments.transfer_table import config as transfer_table_config
from experiments.transfer_table import main as transfer_table_cli
from experiments.transfer_table import run as transfer_table

pytestmark = pytest.mark.slow

N, SEED, SCALE = 3, 5, 0.04


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus")
    argv = ["--preset", "test", "--set", f"n={N}", "--set", f"seed={SEED}", "--set", f"people_scale={SCALE}"]
    index = make_corpus_cli.main([*argv, "--workdir", str(out), "--no-progress"])
    return out, index


def test_index_roles_and_files(built):
    out, index = built
    assert [b["role"] for b in index["buildings"]] == ["train", "validation", "test"]
    assert [b["family"] for b in index["buildings"]] == list(corpus.ORDER[:N])
    for b in index["buildings"]:
        folder = out / b["name"]
        assert (folder / "map.yaml").is_file() and (folder / "map.png").is_file()
        assert (folder / layout.TRACKS).is_file() == (b["role"] == "test")
    assert (out / "corpus.png").stat().st_size > 0
    assert "FF reaches 90 %" in (out / "corpus.md").read_text()


def test_loader_gives_maps_counts_and_tracks_that_agree(built):
    out, _ = built
    buildings = layout.load_corpus(out)
    assert [b.role for b in buildings] == ["train", "validation", "test"]
    for b in buildings:
        assert b.counts.dtype == np.int32 and b.counts.shape == (*b.grid.shape, 8)
        assert b.counts_1hz.shape == b.counts.shape and b.counts_1hz.sum() <= b.counts.sum()
        assert b.counts.sum() == b.meta["observations"] > 0
        assert b.grid.origin == b.occupancy.origin and b.occupancy.resolution == 0.05
        assert b.meta["realism_1hz"]["total_observations"] == b.counts_1hz.sum()
    test = layout.load_corpus(out, roles=("test",))
    assert len(test) == 1
    t = test[0].tracks()
    assert np.all(np.diff(t.time) >= 0)
    np.testing.assert_array_equal(transition_counts(test[0].grid, t.x, t.y, t.motion_angle), test[0].counts_1hz)
    with pytest.raises(ValueError, match="keeps tracks of its test"):
        buildings[0].tracks()


def test_same_seed_same_corpus_and_a_rerun_resumes(built, tmp_path):
    out, _ = built
    first = {p.name: p.stat().st_mtime_ns for p in out.glob("*/meta.json")}
    make_corpus.run(make_corpus_config.Config(n=N, seed=SEED, people_scale=SCALE, progress=False), out)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*/meta.json")} == first
    again = tmp_path / "again"
    corpus.build_corpus(again, N, SEED, SCALE, progress=False)
    for b in layout.load_corpus(out):
        c = layout.load_building(again / b.name)
        np.testing.assert_array_equal(c.counts, b.counts)
        np.testing.assert_array_equal(c.occupancy.values, b.occupancy.values)
        strip = lambda m: {k: v for k, v in m.items() if k != "seconds"}
        assert strip(c.meta) == strip(b.meta)


def test_buildings_do_not_depend_on_the_corpus_size():
    # a draw depends on (seed, index) only: the demand scale changes the people, nothing else
    a, b = corpus.draw(SEED, 2, people_scale=SCALE), corpus.draw(SEED, 2)
    assert a.plan.walkable.equals(b.plan.walkable) and a.sample_period == b.sample_period
    assert a.demand.duration_s < b.demand.duration_s
    assert dataclasses.replace(a.demand, duration_s=b.demand.duration_s) == b.demand
    assert not corpus.draw(SEED + 1, 2).plan.walkable.equals(b.plan.walkable)
    assert corpus.roles(40).count("test") == 5 and corpus.roles(40).count("validation") == 5
    with pytest.raises(ValueError, match="at least 3"):
        corpus.roles(2)
    with pytest.raises(ValueError, match="people_scale"):
        corpus.build_corpus("unused", 3, people_scale=0.0)


def test_loader_rejects_broken_corpora(built, tmp_path):
    out, index = built
    with pytest.raises(ValueError, match="not a corpus folder"):
        layout.load_corpus(tmp_path)
    (tmp_path / layout.INDEX).write_text(json.dumps({**index, "format": "other"}))
    with pytest.raises(ValueError, match="format"):
        layout.load_corpus(tmp_path)
    bad_role = {**index, "buildings": [{**index["buildings"][0], "role": "holdout"}]}
    (tmp_path / layout.INDEX).write_text(json.dumps(bad_role))
    with pytest.raises(ValueError, match="holdout"):
        layout.load_corpus(tmp_path)
    for broken, message in (
        ([], "a JSON list, not a corpus index"),
        ({**index, "buildings": ["x"]}, "building 0 must be an object with a name, got 'x'"),
        ({**index, "buildings": [{"role": "train"}]}, "building 0 must be an object with a name"),
        ({**index, "buildings": {"role": "train"}}, "buildings must be a list"),
        (
            {**index, "buildings": [{"name": "b", "role": "train"}, {"name": "b", "role": "test"}]},
            "'b' is listed twice",
        ),
        ({**index, "buildings": [{"name": "../b", "role": "train"}]}, "is not a folder name inside the corpus"),
    ):
        (tmp_path / layout.INDEX).write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=message):
            layout.load_corpus(tmp_path)
    with pytest.raises(ValueError, match="roles"):
        layout.load_corpus(out, roles=("tests",))
    name = index["buildings"][0]["name"]
    folder = tmp_path / name
    folder.mkdir()
    for f in (layout.MAP_YAML, layout.MAP_IMAGE, layout.META):
        (folder / f).write_bytes((out / name / f).read_bytes())
    with pytest.raises(ValueError, match=r"missing counts\.npz"):
        layout.load_building(folder)
    np.savez(folder / layout.COUNTS, counts=np.zeros((2, 2, 8), np.int32), counts_1hz=np.zeros((2, 2, 8), np.int32))
    with pytest.raises(ValueError, match="shape"):
        layout.load_building(folder)
    np.savez(folder / layout.COUNTS, counts=np.zeros((2, 2, 8), np.int32))
    with pytest.raises(ValueError, match="counts_1hz"):
        layout.load_building(folder)
    (folder / layout.COUNTS).write_text("not a zip")
    with pytest.raises(ValueError, match=r"counts\.npz: not a building's counts file \(\.npz\)"):
        layout.load_building(folder)
    np.savez(folder / layout.COUNTS, counts=np.array([object()]), counts_1hz=np.zeros(1))
    with pytest.raises(ValueError, match=r"counts\.npy' holds Python objects"):
        layout.load_building(folder)


def hall_plan():
    walkable = box(0, 0, 20, 12).difference(box(9, 5, 11, 7))
    return plans.FloorPlan(
        name="hall",
        walkable=walkable,
        bounds=(0.0, 0.0, 20.0, 12.0),
        entrances={"w": box(0, 4, 1, 8), "e": box(19, 4, 20, 8)},
        shops={},
        browse={"n": (10.0, 10.0), "s": (10.0, 2.0)},
        queues={"counter": ((4.0, 10.5), (4.0, 9.9), (4.0, 9.3), (4.0, 8.7))},
    )


def test_crowd_behaviours_stand_queue_and_walk_in_groups():
    demand = crowd.Demand(
        duration_s=40,
        entrance_rates={"w": 0.4, "e": 0.4},
        shop_rate=0.0,
        exit_weights={"w": 1.0, "e": 1.0},
        shop_weight=0.0,
        browse_probability=1.0,
        max_browse=1,
        wander_probability=0.0,
        stand_probability=1.0,
        stand_s=(3.0, 4.0),
        queue_probability=0.5,
        service_s=2.0,
        group_probability=0.5,
        max_group=2,
    )
    tracks, report = crowd.simulate(hall_plan(), demand, seed=1, sample_period=0.5, progress=False)
    assert report.stood > 0 and report.queued > 0 and report.groups > 0
    assert report.finished + report.removed_stuck == report.people
    assert np.allclose(tracks.time / 0.5, np.round(tracks.time / 0.5), atol=1e-9)  # sampled every 0.5 s
    slow = np.sum(tracks.velocity < 0.1)
    plain = dataclasses.replace(demand, stand_probability=0.0, queue_probability=0.0, group_probability=0.0)
    tracks0, report0 = crowd.simulate(hall_plan(), plain, seed=1, sample_period=0.5, progress=False)
    assert report0.stood == report0.queued == report0.groups == 0
    assert slow > np.sum(tracks0.velocity < 0.1)
    kept = tracks[resample_index(tracks.person_id, tracks.time)]
    for p in np.unique(tracks.person_id)[:20]:  # every other 0.5 s sample, give or take a dropped one
        n, m = int((tracks.person_id == p).sum()), int((kept.person_id == p).sum())
        assert (n + 1) // 2 - 2 <= m <= (n + 1) // 2 + 1
    with pytest.raises(ValueError, match="no shops"):
        crowd.simulate(hall_plan(), dataclasses.replace(demand, shop_rate=0.1), seed=1, progress=False)


SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="module")
def corpus_run(built, tmp_path_factory):
    out, _ = built
    run = tmp_path_factory.mktemp("train_corpus")
    argv = ["--preset", "test", "--set", "resolutions=0.8", "--set", f"corpus={out}", "--no-progress"]
    dirs = train_corpus_cli.main([*argv, "--workdir", str(run)])
    settings = common_settings.preset("test", train_corpus_config.Config, resolutions=(0.8,), corpus=str(out))
    settings = dataclasses.replace(settings, progress=False)
    return settings, run, dirs


def test_train_corpus_trains_on_train_buildings_and_validates_on_validation_ones(built, corpus_run):
    _, index = built
    settings, run, dirs = corpus_run
    record = json.loads((run / "settings.json").read_text())
    names = {b["role"]: b["name"] for b in index["buildings"]}
    assert record["data_source"]["train_buildings"] == [names["train"]]
    assert record["data_source"]["validation_buildings"] == [names["validation"]]
    targets = json.loads((dirs[0.8] / "targets.json").read_text())
    assert set(targets["train_cells"]) == {names["train"]} and set(targets["val_cells"]) == {names["validation"]}
    history = json.loads((dirs[0.8] / "history.json").read_text())
    assert len(history) == settings.train.epochs and all(np.isfinite(h["val_loss"]) for h in history)
    assert (dirs[0.8] / "loss.png").is_file()
    assert RunDir(run).has_trained_priors()
    again = train_corpus.run(settings, run)  # resumes: nothing left to train
    assert json.loads((again[0.8] / "history.json").read_text()) == history
    before = (run / "settings.json").read_bytes()
    with pytest.raises(ValueError, match=r"balance 0\.5 vs 1\.0"):
        train_corpus.run(dataclasses.replace(settings, balance=1.0), run)
    kl = dataclasses.replace(settings, train=dataclasses.replace(settings.train, loss="kl"))
    with pytest.raises(ValueError, match="loss 'mse' vs 'kl'"):
        train_corpus.run(kl, run)
    assert (run / "settings.json").read_bytes() == before  # a refused resume writes nothing
    with pytest.raises(ValueError, match="1 m cells"):
        train_corpus.run(dataclasses.replace(settings, grid_resolution=0.5), run)


@pytest.mark.skipif(
    not ON_CI and not (SHARED / "atc-20121024").is_dir(), reason="../shared/data/atc-20121024 is not here"
)
def test_train_corpus_adds_the_real_atc_hours_as_one_more_building(built, tmp_path):
    out, _ = built
    settings = common_settings.preset(
        "test", train_corpus_config.Config, resolutions=(1.0,), corpus=str(out), atc=str(SHARED / "atc-20121024")
    )
    dirs = train_corpus.run(dataclasses.replace(settings, progress=False), tmp_path)
    targets = json.loads((dirs[1.0] / "targets.json").read_text())
    assert targets["train_cells"][train_corpus.ATC_NAME] > 1000
    source = json.loads((tmp_path / "settings.json").read_text())["data_source"]
    assert source["atc"]["hours"] == "9-14" and all(f.endswith("_train.csv") for f in source["atc"]["files"])
    ship(tmp_path, tmp_path / "sets", "with-atc")
    notice = (tmp_path / "sets" / "with-atc" / ship_priors.NOTICE).read_text()
    assert "hours 9-14, beside procedurally generated buildings" in notice and real.ATC_CITATION in notice


def ship(run, root, name):
    config = ship_config.Config(run=str(run), name=name, root=str(root), description="a test set")
    return ship_priors.run(config, root / "report")


def test_a_corpus_run_ships_as_a_prior_set_without_a_notice(corpus_run, tmp_path):
    _, run, _ = corpus_run
    manifest = ship(run, tmp_path / "sets", "general")
    shipped = RunDir(tmp_path / "sets" / "general")
    assert shipped.has_trained_priors() and shipped.resolutions() == (0.8,)
    assert not (shipped.path / ship_priors.NOTICE).exists() and not (shipped.path / "table1.md").exists()
    assert shipped.settings() == RunDir(run).settings()
    data = manifest["sets"]["general"]["training_data"]
    assert data["kind"] == "corpus" and data["buildings"] == 1 and "MIT" in data["terms"]
    assert manifest["default"]["why"] == "no set is scored" and manifest["sets"]["general"]["scores"] == {}
    (tmp_path / "unfinished").mkdir()
    (tmp_path / "unfinished" / "settings.json").write_text(json.dumps({"data_source": {"kind": "real"}}))
    with pytest.raises(ValueError, match="not a complete run"):
        ship(tmp_path / "unfinished", tmp_path / "sets", "x")


def test_transfer_table_scores_rows_on_unseen_buildings(built, corpus_run, tmp_path):
    out, index = built
    _, run, _ = corpus_run
    argv = ["--preset", "test", "--set", f"rows=corpus={run}+{run}", "--set", f"corpus={out}", "--no-progress"]
    record = transfer_table_cli.main([*argv, "--workdir", str(tmp_path)])
    test_name = "corpus:" + next(b["name"] for b in index["buildings"] if b["role"] == "test")
    assert record["scenes"] == ["sim-kth", test_name]
    assert list(record["rows"]) == ["uniform", "corpus"]
    uniform = record["rows"]["uniform"]["scores"]["sim-kth"][0]
    assert uniform["percent0"] == pytest.approx(0.0, abs=1e-9) and uniform["L0"] == pytest.approx(0.125)
    runs = record["rows"]["corpus"]["runs"]
    assert [r["resolution"] for r in runs] == [0.8, 0.8] and runs[0]["saw"] == []
    a, b = record["rows"]["corpus"]["scores"][test_name]
    assert a == b  # the same run twice: no spread
    # FF's mean over the first 50 trajectories, from scratch
    scene = next(s for s in transfer_table.scenes(None, out) if s.name == test_name)
    t = scene.env.fit
    ends = trajectory_ends(t.person_id)[: transfer_table.TRAJECTORIES]
    ff = [
        average_likelihood(
            floor_field(transition_counts(scene.env.grid, t.x[:n], t.y[:n], t.motion_angle[:n])),
            scene.env.grid,
            t.x,
            t.y,
            t.motion_angle,
        )
        for n in ends
    ]
    assert a["mean_L_50_ff"] == pytest.approx(np.mean(ff), rel=1e-5)
    # the raw-count fit beside the effective one, for the uniform prior
    fit = (t.x, t.y, t.motion_angle)
    raw = likelihood_curves(scene.env.grid, fit, fit, np.concatenate([[0], ends]), alpha="fit").values[UNIFORM]
    u = record["rows"]["uniform"]["scores"][test_name][0]
    assert u["mean_L_50_raw"] == pytest.approx(np.mean(raw[1:]), rel=1e-5) and u["mean_L_50_raw"] != u["mean_L_50"]
    # held out: the uniform row is log(1/8) at n = 0, and each run's row names its pool and catch-up
    held = record["rows"]["uniform"]["heldout"][test_name][0]
    assert held["log0"] == pytest.approx(np.log(1 / 8)) and held["pool_people"] + held["eval_people"] > 0
    a_held = record["rows"]["corpus"]["heldout"][test_name][0]
    assert {"log0", "log_percent0", "ff_smoothed_catches_up", "rules_mean_log"} <= set(a_held)
    assert (tmp_path / "curves" / f"{test_name.replace(':', '_')}.json").is_file()
    assert (tmp_path / "alpha_rules.json").is_file() and (tmp_path / "alpha_rules.md").is_file()
    text = (tmp_path / "table_transfer.md").read_text()
    row = [line for line in text.splitlines() if line.startswith(f"| {test_name} | corpus |")][-1]
    assert row.count("|") == 10 and re.search(r"\| \d\.\d{4} \(\d\.\d{4}\.\.\d\.\d{4}\) \|", row)
    with pytest.raises(ValueError, match="table's own row"):
        transfer_table.run(transfer_table_config.Config(rows=(f"uniform={run}",)), tmp_path)
    with pytest.raises(ValueError, match="holds no trained priors"):
        transfer_table.run(transfer_table_config.Config(rows=(f"empty={tmp_path}",)), tmp_path)
    with pytest.raises(ValueError, match="expected NAME=RUN"):
        transfer_table.run(transfer_table_config.Config(rows=("corpus",)), tmp_path)


def test_realism_report_tabulates_the_corpus_beside_real_scenes(built, tmp_path):
    out, index = built
    shared = SHARED if (ON_CI or (SHARED / "thor").is_dir()) else None
    argv = ["--preset", "test", "--set", f"corpus={out}", "--set", f"data_dir={shared}" if shared else "data_dir=none"]
    record = realism_cli.main([*argv, "--workdir", str(tmp_path)])
    assert set(record["buildings"]) == {b["name"] for b in index["buildings"]}
    for name, r in record["buildings"].items():
        assert r == {**layout.load_building(out / name).meta["realism_1hz"], "family": r["family"], "role": r["role"]}
    text = (tmp_path / "realism.md").read_text()
    assert "corpus (all)" in text and (tmp_path / "realism.png").stat().st_size > 0
    if shared is not None:
        assert {"thor3", "eth", "hotel", "ATC 15-20 h"} == set(record["real"])
        assert all(
            0.125 < r["upper_bound"] < 1 and 0 < r["people"] <= r["total_people"] for r in record["real"].values()
        )


def test_make_corpus_cli_rejects_a_corpus_too_small(capsys):
    with pytest.raises(SystemExit) as exit_:
        make_corpus_cli.main(["--set", "n=2", "--out", "unused"])
    assert exit_.value.code == 2 and "at least 3" in capsys.readouterr().err


def test_the_shipped_corpus_loads_and_agrees_with_its_metadata():
    index = layout.read_index(layout.default_corpus_dir())
    assert (index["n"], index["seed"], index["people_scale"]) == (40, 0, 1.0)
    buildings = layout.load_corpus(layout.default_corpus_dir())
    roles = [b.role for b in buildings]
    assert (roles.count("train"), roles.count("validation"), roles.count("test")) == (30, 5, 5)
    assert {b.family for b in buildings} == set(corpus.ORDER)
    for b in buildings:
        assert b.counts.sum() == b.meta["observations"] and b.counts_1hz.sum() == b.meta["observations_1hz"]
        assert 15 <= max(b.meta["size_m"]) <= 120 and b.meta["map"]["cut_off_free_pixels"] == 0
        assert b.meta["role"] == b.role and b.occupancy.values.shape == tuple(b.meta["map"]["pixels"])
    for b in buildings[-5:]:
        assert len(b.tracks()) == b.meta["observations_1hz"]


def test_demand_phases_and_checks():
    plan = hall_plan()
    base = dict(
        duration_s=4000.0,
        entrance_rates={"w": 0.5, "e": 0.5},
        shop_rate=0.0,
        exit_weights={"w": 1, "e": 1},
        shop_weight=0.0,
    )
    demand = crowd.Demand(**base, phases=({"w": 3.0, "e": 0.0}, {"w": 0.0, "e": 1.0}))
    assert [demand.phase_at(t) for t in (0, 1999, 2000, 4000, 5000)] == [0, 0, 1, 1, 1]
    events = crowd._arrivals(np.random.default_rng(0), plan, demand)
    first = [o for t, _, o in events if t < 2000]
    second = [o for t, _, o in events if t >= 2000]
    assert set(first) == {"w"} and set(second) == {"e"}
    assert abs(len(first) - 3000) < 200 and abs(len(second) - 1000) < 120  # Poisson(1.5 * 2000), Poisson(0.5 * 2000)
    with pytest.raises(ValueError, match=r"phases name \['north'\]"):
        crowd._arrivals(np.random.default_rng(0), plan, crowd.Demand(**base, phases=({"north": 2.0},)))
    for bad, match in (
        ({"max_group": 1}, "max_group"),
        ({"stand_s": (5.0, 2.0)}, "stand_s"),
        ({"queue_probability": 1.5}, "queue_probability"),
        ({"duration_s": 0.0}, "duration_s"),
    ):
        with pytest.raises(ValueError, match=match):
            crowd.Demand(**(base | bad))


@pytest.mark.skipif(
    not ON_CI and not (SHARED / "juelich_bottleneck").is_dir(), reason="../shared/data/juelich_bottleneck is not here"
)
def test_train_corpus_adds_comparable_registry_scenes_with_their_terms(built, tmp_path):
    out, _ = built
    settings = common_settings.preset(
        "test",
        train_corpus_config.Config,
        resolutions=(0.8,),
        corpus=str(out),
        scenes=("juelich_bottleneck",),
        shared=str(SHARED),
        progress=False,
    )
    settings = dataclasses.replace(settings, train=dataclasses.replace(settings.train, loss="dm"))
    dirs = train_corpus.run(settings, tmp_path)
    targets = json.loads((dirs[0.8] / "targets.json").read_text())
    assert targets["train_cells"]["juelich_bottleneck"] > 10
    scene = json.loads((tmp_path / "settings.json").read_text())["data_source"]["scenes"]["juelich_bottleneck"]
    assert scene["people"] == 75 and scene["observations"] > 0 and "licence" in scene
    ship(tmp_path, tmp_path / "sets", "with-real")
    notice = (tmp_path / "sets" / "with-real" / ship_priors.NOTICE).read_text()
    assert "1 real scenes (experiments.train_corpus" in notice and scene["citation"] in notice
    with pytest.raises(ValueError, match=r"real scenes \['juelich_bottleneck'\] vs \[\]"):
        train_corpus.run(dataclasses.replace(settings, scenes=()), tmp_path)
    for bad, match in (
        (dict(scenes=("nowhere",)), "scenes: distinct real scenes"),
        (dict(scenes=("hotel",), shared=None), "shared: the folder with the real scenes is needed"),
        (dict(atc="x"), "atc and scenes: give one"),
    ):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(settings, **bad)
