"""Comparable scenes and the leave-one-building-out experiment."""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax import pretrained
from bff_jax.calibration import blend, read_calibration
from bff_jax.errors import ConfigError
from bff_jax.io import corpus, registry
from bff_jax.io.tracks import Tracks
from bff_jax.pretrained import default_entry
from bff_jax.prior.nets import NetConfig
from bff_jax.prior.prior_maps import PriorMap, prior_map_from_checkpoint
from experiments.common.rundir import RunDir
from experiments.score_priors import config as score_config
from experiments.score_priors import run as score_priors
from experiments.ship_priors import config as ship_config
from experiments.ship_priors import run as ship_priors
from experiments.transfer_real import config as transfer_config
from experiments.transfer_real import main as transfer_cli
from experiments.transfer_real import run as transfer

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SMALL = ("hotel", "juelich_bicorridor", "juelich_bottleneck")


def _tracks(rows):
    t, pid, x, y = (np.array(c, float) for c in zip(*rows))
    return Tracks(t, pid.astype(np.int64), x, y, np.full(t.size, np.nan), np.zeros(t.size), n_dropped=2, n_slow=1)


def test_comparable_thins_to_the_rate_and_takes_directions_from_each_seconds_step():
    walker = [(0.2 * i, 1, 0.2 * i, 0.0) for i in range(26)]  # 5 Hz, 1 m/s along +x for 5 s
    turner = [(0.4 * i, 2, 0.0, 0.4 * i) for i in range(11)]  # 2.5 Hz, 1 m/s along +y
    stander = [(0.2 * i, 3, 5.0, 5.0 + 0.001 * i) for i in range(11)]  # 5 mm/s: standing
    once = [(0.0, 4, 3.0, 3.0)]
    tracks = _tracks(walker + turner + stander + once)
    pool = tracks.person_id != 2
    scene = registry.Scene(registry.entry("sim-kth"), registry.load_scene("sim-kth").occupancy, tracks, pool)
    got = registry.comparable(scene)
    walked = got.tracks.person_id == 1
    assert walked.sum() == 6 and np.allclose(np.diff(np.sort(got.tracks.time[walked]))[1:], 1.0)  # 0, 0.8, 1.8, ...
    assert np.allclose(got.tracks.motion_angle[walked], 0.0) and np.allclose(got.tracks.velocity[walked], 1.0)
    turned = got.tracks.person_id == 2
    assert turned.sum() == 5 and np.allclose(got.tracks.motion_angle[turned], np.pi / 2)
    assert not np.isin([3, 4], got.tracks.person_id).any()
    frozen = _tracks(walker + [(float(i), 5, 1.0, 1.0) for i in range(3)])  # stands exactly still: speed 0
    still = registry.comparable(registry.Scene(scene.entry, scene.occupancy, frozen, np.ones(len(frozen), bool)))
    assert still.tracks.n_slow == 1 + 3 and still.tracks.n_dropped == 2 and 5 not in still.tracks.person_id
    with pytest.raises(ValueError, match="min_speed: must be a number of m/s >= 0"):
        registry.comparable(scene, min_speed=-1.0)
    assert got.tracks.n_slow == 1 + 3 and got.tracks.n_dropped == 2 + 1  # the stander at 0, 0.8, 1.8 s; the lone row
    np.testing.assert_array_equal(got.pool, got.tracks.person_id != 2)
    with pytest.raises(ValueError, match="no observations of 9 m/s or more at 1 Hz"):
        registry.comparable(scene, min_speed=9.0)


def test_settings_compare_as_written_and_name_what_differs(tmp_path):
    record = {"preset": "test", "train": {"epochs": 3, "seed": 0}, "data_source": {"origin": (1.0, 2.0)}}
    out = RunDir(tmp_path)
    assert transfer.settings_differ(out, record) == []  # nothing written yet
    out.write_settings(record)
    assert transfer.settings_differ(out, record) == []  # the tuple reads back as a list
    assert transfer.settings_differ(out, record | {"train": {"epochs": 9, "seed": 0}}) == []  # more epochs: resumes
    assert transfer.settings_differ(out, record | {"train": {"epochs": 3, "seed": 1}}) == ["train"]
    assert transfer.settings_differ(out, record | {"data_source": {"origin": (1.0, 3.0)}}) == ["data_source"]
    net = NetConfig(window=8, first_filters=4, growth=2, down_layers=(1,), bottleneck_layers=1, up_layers=(1,))
    older = {k: v for k, v in net.to_dict().items() if k not in ("inputs", "concentration_head")}
    RunDir(tmp_path / "old").write_settings(record | {"net": older})  # written before those fields existed
    assert transfer.settings_differ(RunDir(tmp_path / "old"), record | {"net": net.to_dict()}) == []
    headed = dataclasses.replace(net, concentration_head=True).to_dict()
    assert transfer.settings_differ(RunDir(tmp_path / "old"), record | {"net": headed}) == ["net"]


def test_the_configuration_names_what_it_refuses():
    base = transfer_config.presets()["test"]
    with pytest.raises(ConfigError, match="scenes: two or more distinct real scenes"):
        dataclasses.replace(base, scenes=("hotel",))
    with pytest.raises(ConfigError, match="scenes: two or more"):
        dataclasses.replace(base, scenes=("hotel", "nowhere"))
    with pytest.raises(ConfigError, match="folds: distinct names among scenes and 'all'; got eth"):
        dataclasses.replace(base, scenes=("hotel", "thor3"), folds=("eth",))
    with pytest.raises(ConfigError, match="people: must be an integer"):
        dataclasses.replace(base, people=-1)
    with pytest.raises(ConfigError, match="balance"):
        dataclasses.replace(base, balance=2.0)
    with pytest.raises(ConfigError, match="shared: the folder with the real scenes is needed"):
        transfer.run(dataclasses.replace(base, scenes=SMALL, folds=SMALL), Path("unused"))
    with pytest.raises(ConfigError, match=r"shared: lacks hotel \("):
        transfer.run(dataclasses.replace(base, scenes=SMALL, folds=SMALL, shared="/nowhere"), Path("unused"))
    with pytest.raises(ConfigError, match="resolutions: one input resolution per run"):
        transfer.run(dataclasses.replace(base, resolutions=(0.4, 0.8)), Path("unused"))


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    if not ON_CI and not all((SHARED / registry.entry(s).folder).is_dir() for s in SMALL):
        pytest.skip(f"{SHARED} lacks the small real scenes ({', '.join(SMALL)})")
    workdir = tmp_path_factory.mktemp("transfer_real")
    argv = ["--preset", "test", "--set", f"shared={SHARED}", "--set", f"scenes={','.join(SMALL)}"]
    argv += ["--set", f"folds={','.join(SMALL)},all", "--set", "people=20", "--no-progress"]
    argv += ["--set", "companion=pretrained:sim-mall"]
    return argv, workdir, transfer_cli.main([*argv, "--workdir", str(workdir)])


def test_each_fold_trains_without_its_scene_and_is_scored_with_weights_from_the_others(small_run):
    _argv, workdir, record = small_run
    rows = {r["scene"]: r for r in record["rows"]}
    assert list(rows) == list(SMALL)
    for fold in SMALL:
        settings = json.loads((workdir / "folds" / fold / "settings.json").read_text())
        assert set(settings["data_source"]["scenes"]) == set(SMALL) - {fold}
        score = json.loads((workdir / "folds" / fold / "score.json").read_text())
        others = [
            json.loads((workdir / "folds" / o / "score.json").read_text())["blend_log"] for o in SMALL if o != fold
        ]
        grid = np.asarray(score["blend_grid"])
        r = rows[fold]
        best = grid[int(np.argmax(np.mean(others, axis=0)))]
        assert (r["weights"]["share"], r["weights"]["uniform"]) == tuple(best)
        assert r["raw"]["log0"] == pytest.approx(score["temper_log"][0], rel=1e-6)
        assert r["raw"]["log0"] == pytest.approx(score["blend_log"][0], rel=1e-6)  # (0, 0): the raw prior
        at = int(np.flatnonzero((grid == best).all(1))[0])
        assert r["calibrated"]["log0"] == pytest.approx(score["blend_log"][at], rel=1e-6)
        assert np.isfinite(r["calibrated"]["percent0"])
        assert (workdir / "folds" / fold / "companion.npz").is_file() and score["companion"] == "pretrained:sim-mall"
        assert r["uniform_log0"] == pytest.approx(np.log(1 / 8))
        curves = json.loads((workdir / "curves" / f"{fold}.json").read_text())
        assert curves["people"][0] == 0 and curves["people"][-1] <= 20
        assert (workdir / "figures" / f"{fold}_heldout.png").is_file()
        assert (workdir / "figures" / f"{fold}_maps.png").is_file()
    everyone = json.loads((workdir / "folds" / "all" / "settings.json").read_text())
    assert set(everyone["data_source"]["scenes"]) == set(SMALL)
    assert not (workdir / "folds" / "all" / "score.json").exists()
    all_rows = [json.loads((workdir / "folds" / f / "score.json").read_text())["blend_log"] for f in rows]
    best = grid[int(np.argmax(np.mean(all_rows, axis=0)))]
    assert (record["weights_all"]["share"], record["weights_all"]["uniform"]) == tuple(best)
    table = (workdir / "table.md").read_text()
    assert "| hotel | " in table and "| mean of 3 |" in table and " corpus log % |" in table
    assert record["summary"]["scenes"] == 3
    for r in record["rows"]:
        old = r["baselines"]["pretrained:corpus"]
        assert old["resolution"] == 0.8 and np.isfinite(old["log0"]) and np.isfinite(old["percent0"])


def test_the_network_of_every_scene_carries_the_weights_fitted_on_all_folds(small_run):
    _, workdir, record = small_run
    folder = workdir / "folds" / "all" / "priors" / "0.8"
    w = record["weights_all"]
    calibration = read_calibration(folder)
    assert calibration["temper"] == w["uniform"]
    assert calibration["blend"] == {"network": "pretrained:sim-mall", "resolution": 1.0, "share": w["share"]}
    scene = registry.load_comparable("hotel", SHARED)
    grid = scene.grid(1.0)
    calibrated = prior_map_from_checkpoint(folder, scene.occupancy, grid, 0.8, unknown=0.0)
    raw = prior_map_from_checkpoint(folder, scene.occupancy, grid, 0.8, unknown=0.0, temper=0.0)
    sim = prior_map_from_checkpoint(
        pretrained.load("sim-mall").checkpoint(1.0), scene.occupancy, grid, 1.0, unknown=0.0
    )
    assert calibrated.source["temper"] == w["uniform"] and calibrated.source["calibration"]["fitted"]["folds"]
    assert calibrated.source["companion"]["share"] == w["share"]
    want = np.asarray(blend(raw.prior, sim.prior, w["share"], w["uniform"]))
    np.testing.assert_allclose(calibrated.prior, want, atol=1e-6)


def test_fold_all_ships_as_the_fixed_default_with_its_weight_table_and_terms(small_run, tmp_path):
    _, workdir, record = small_run
    root = tmp_path / "sets"
    config = ship_config.Config(
        run=str(workdir / "folds" / "all"),
        name="general",
        root=str(root),
        description="trained on three real scenes",
        default=True,
        leave_one_out=str(workdir / "table.json"),
    )
    manifest = ship_priors.run(config, tmp_path / "report")
    entry = manifest["sets"]["general"]
    assert manifest["default"] == {
        "set": "general",
        "resolution": 0.8,
        "fixed": True,
        "why": "fixed by hand: trained on three real scenes",
    }
    assert entry["calibration"]["0.8"]["temper"] == record["weights_all"]["uniform"]
    assert entry["leave_one_out"]["weights_all"] == record["weights_all"]
    assert (root / "general" / "priors" / "0.8" / "calibration.json").is_file()
    assert entry["leave_one_out"]["summary"] == record["summary"] and "core_hours" in entry["leave_one_out"]["compute"]
    assert entry["training_data"]["kind"] == "real scenes" and set(entry["training_data"]["scenes"]) == set(SMALL)
    notice = (root / "general" / ship_priors.NOTICE).read_text()
    for name in SMALL:
        assert registry.entry(name).citation in notice and registry.entry(name).licence in notice
    # Another set shipped later, scored or not, leaves the fixed default alone.
    again = ship_priors.run(dataclasses.replace(config, name="other", default=False), tmp_path / "report")
    assert again["default"]["set"] == "general" and again["default"]["fixed"]


def test_a_fixed_default_is_kept_while_its_set_and_resolution_are_shipped():
    sets = {
        "a": {"resolutions": [0.8], "scores": {}},
        "b": {"resolutions": [0.4], "scores": {"mean_log_percent": {"0.4": 9.0}}},
    }
    fixed = {"set": "a", "resolution": 0.8, "fixed": True, "why": "by hand"}
    assert default_entry(sets, fixed) == fixed
    assert default_entry(sets, fixed | {"resolution": 0.4})["set"] == "b"
    assert default_entry(sets, fixed | {"set": "gone"})["set"] == "b"
    assert default_entry(sets, {"set": "a", "resolution": 0.8})["set"] == "b"  # not fixed: chosen by the score


def test_a_fold_resumes_and_refuses_other_settings(small_run):
    argv, workdir, _ = small_run
    history = workdir / "folds" / "hotel" / "priors" / "0.8" / "history.json"
    before = history.read_text()
    transfer_cli.main([*argv, "--set", "folds=hotel", "--workdir", str(workdir)])
    assert history.read_text() == before
    transfer_cli.main([*argv, "--set", "folds=hotel", "--set", "train.epochs=2", "--workdir", str(workdir)])
    assert [h["epoch"] for h in json.loads(history.read_text())] == [1, 2]  # a chunk more: it resumes
    compute = json.loads((workdir / "folds" / "hotel" / "compute.json").read_text())
    assert compute["epochs"] == 2 and compute["calls"] == 2 and compute["train_seconds"] > 0
    with pytest.raises(SystemExit):
        transfer_cli.main([*argv, "--set", "folds=hotel", "--set", "balance=1.0", "--workdir", str(workdir)])


def test_no_folds_rebuilds_the_table_with_weights_for_the_worst_other_fold(small_run, tmp_path):
    argv, workdir, _ = small_run
    copy = tmp_path / "run"
    shutil.copytree(workdir, copy)
    history = copy / "folds" / "hotel" / "priors" / "0.8" / "history.json"
    before = history.read_text()
    record = transfer_cli.main([*argv, "--set", "folds=", "--set", "calibrate_by=worst", "--workdir", str(copy)])
    assert history.read_text() == before  # nothing trained
    logs = {f: json.loads((copy / "folds" / f / "score.json").read_text())["blend_log"] for f in SMALL}
    grid = np.asarray(json.loads((copy / "folds" / "hotel" / "score.json").read_text())["blend_grid"])
    for r in record["rows"]:
        others = [logs[f] for f in SMALL if f != r["scene"]]
        assert (r["weights"]["share"], r["weights"]["uniform"]) == tuple(grid[int(np.argmax(np.min(others, 0)))])
    assert "other folds' lowest n = 0 held-out log score" in (copy / "table.md").read_text()
    calibration = read_calibration(copy / "folds" / "all" / "priors" / "0.8")
    assert calibration["fitted"]["score"] == "worst n = 0 held-out log score"
    assert calibration["temper"] == record["weights_all"]["uniform"]


def test_the_corpus_joins_a_folds_training_buildings_and_its_record():
    base = dataclasses.replace(transfer_config.presets()["test"], corpus="shipped")
    envs = transfer.corpus_environments(base)
    index = corpus.read_index(corpus.default_corpus_dir())
    assert [e.name for e in envs] == [f"corpus:{b['name']}" for b in index["buildings"] if b["role"] == "train"]
    assert all(e.unknown == 1.0 and e.counts.shape[-1] == 8 for e in envs)
    record = transfer.fold_record(base, {}, "hotel")
    assert record["data_source"]["corpus"]["folder"] == "shipped" and record["corpus"] == "shipped"
    assert transfer.corpus_environments(dataclasses.replace(base, corpus=None)) == []
    with pytest.raises(ValueError, match=r"nowhere: no corpus\.json; not a corpus folder"):
        transfer.corpus_environments(dataclasses.replace(base, corpus="/nowhere"))


def test_a_start_or_companion_network_that_saw_a_left_out_scene_is_refused(small_run):
    argv, workdir, _ = small_run
    start = workdir / "folds" / "all"
    with pytest.raises(SystemExit):
        transfer_cli.main([*argv, "--set", "folds=hotel", "--set", f"start={start}", "--workdir", str(workdir / "x")])
    assert not (workdir / "x" / "folds").exists()
    config = dataclasses.replace(transfer_config.presets()["test"], start=str(start), shared=str(SHARED))
    config = dataclasses.replace(config, scenes=SMALL, folds=("hotel", "all"))
    with pytest.raises(ConfigError, match=r"start: .* was trained on hotel, which a fold leaves out"):
        transfer.run(config, workdir / "x")
    config = dataclasses.replace(config, start=None, companion=str(start))
    with pytest.raises(
        ConfigError,
        match=r"companion: .* was trained on hotel, juelich_bicorridor, juelich_bottleneck, which a fold leaves out",
    ):
        transfer.run(config, workdir / "x")
    config = dataclasses.replace(config, companion=None, baselines=("pretrained:general",))
    with pytest.raises(ConfigError, match=r"baselines: pretrained:general was trained on hotel, which a fold leaves"):
        transfer.run(config, workdir / "x")  # general saw eth and hotel: no baseline on them


def test_score_priors_refuses_a_set_trained_on_the_scenes_it_scores(small_run, tmp_path):
    _, workdir, _ = small_run
    config = score_config.Config(priors=str(workdir / "folds" / "all"), data_root=str(SHARED))
    with pytest.raises(ConfigError, match="was trained on hotel: its scores there would not be on unseen"):
        score_priors.run(config, tmp_path)


def test_a_widened_network_with_a_concentration_head_is_scored_with_its_alpha_map(small_run):
    argv, workdir, _ = small_run
    start = workdir / "folds" / "hotel"  # trained on the other two: no leak into fold hotel
    out = workdir / "head"
    argv = [*argv, "--set", "folds=hotel", "--set", f"start={start}", "--set", "train.loss=dm"]
    argv += ["--set", "net.inputs=occupancy,unknown,walls", "--set", "net.concentration_head=true"]
    record = transfer_cli.main([*argv, "--workdir", str(out)])
    settings = json.loads((out / "folds" / "hotel" / "settings.json").read_text())
    assert settings["net"]["inputs"] == ["occupancy", "unknown", "walls"] and settings["net"]["concentration_head"]
    pm = PriorMap.load(out / "folds" / "hotel" / "prior.npz")
    assert pm.concentration.shape == pm.prior.shape[:2] and np.all(pm.concentration > 0)
    (row,) = record["rows"]
    assert set(row["alpha_map"]) == {"raw", "calibrated"} and np.isfinite(row["alpha_map"]["raw"]["log0"])
    curves = json.loads((out / "curves" / "hotel.json").read_text())
    assert "BFF(left out) (α map)" in curves["scores"]
    assert "concentration map as each cell's alpha" in (out / "table.md").read_text()
