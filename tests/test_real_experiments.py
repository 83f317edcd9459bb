"""real_atc, transfer_thor, score_priors, ship_priors, hourly_atc and cliff_checks end to end on the shared real
data, test preset, a slice of hours."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax import pretrained
from experiments.cliff_checks import main as cliff_checks
from experiments.common.rundir import RunDir
from experiments.hourly_atc import main as hourly_atc
from experiments.real_atc import main as real_atc
from experiments.real_atc import run as real_atc_run
from experiments.score_priors import main as score_priors
from experiments.ship_priors import main as ship_priors
from experiments.ship_priors import run as ship_priors_run
from experiments.transfer_thor import main as transfer_thor

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not ON_CI and not SHARED.is_dir(), reason="../shared/data (real ATC and THOR files) is not here"
    ),
]
XML = "shopping_center_20121024_1s.xml"
QUICK = ["--preset", "test", "--set", "resolutions=1", "--no-progress"]
ATC = ["--set", f"data_dir={SHARED / 'atc-20121024'}", "--set", "train_hours=9", "--set", "test_hours=20"]


@pytest.fixture(scope="module")
def atc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real_atc")
    cliff = ["--set", f"cliff={SHARED / 'cliff' / 'atc-20121024-cliff.csv'},{SHARED / 'cliff' / XML}"]
    records = real_atc.main([*ATC, "--out", str(out), "--set", "max_n=6000", "--set", "chunk=2000", *cliff, *QUICK])
    return out, records


def test_real_atc_writes_curves_with_people_orders_and_both_alphas(atc_run):
    out, records = atc_run
    assert set(records) == {"trajectory alpha 5.0", "trajectory alpha fit", "time alpha 5.0", "time alpha fit"}
    main = json.loads((out / "curves_atc_real.json").read_text())
    assert main == records["trajectory alpha 5.0"]
    assert main["n"] == [0, 2000, 4000, 6000] and main["train_hours"] == "9" and main["test_hours"] == "20"
    models = {"FF", "BFF(uniform)", "BFF(1 m)", "BFF(oracle)"} | {f"BFF({r:g} m sim-mall)" for r in (0.4, 0.8, 1)}
    assert set(main["L"]) == models
    people = main["people"]
    assert people[0] == 0 and all(np.diff(people) > 0) and people[-1] < 6000
    source = main["data_source"]
    assert source["files"]["train"] == ["atc-1024-9_train.csv"] and source["files"]["validation"] == [
        "atc-1024-9_test.csv"
    ]
    assert source["files"]["evaluation"] == ["atc-1024-20_train.csv", "atc-1024-20_test.csv"]
    assert source["observations"]["evaluation"] + source["dropped_slow"]["evaluation"] == 12_165
    fit = records["trajectory alpha fit"]
    assert fit["alpha"] == "fit" and fit["n"] == main["n"] and fit["upper_bound"] == main["upper_bound"]
    assert np.all(np.asarray(fit["alphas"]["BFF(1 m)"][1:]) > 0)
    timed = records["time alpha 5.0"]
    assert timed["order"] == "time" and timed["people"][1] > people[1]  # time order mixes people
    assert timed["L"]["BFF(oracle)"][0] == main["L"]["BFF(oracle)"][0]  # n = 0 is the prior in either order
    for name in ("fig3.png", "fig3_time_order.png", "fig4_atc_real.png", "table1.md", "curves_atc_real.md"):
        assert (out / name).stat().st_size > 0, name
    table = (out / "table1.md").read_text()
    assert "| oracle |" in table and "| 1 m sim-mall |" in table and "paper's ATC-S" in table
    assert f"| {real_atc_run.cliff_label(XML)} |" in table and table.strip().splitlines()[-1].startswith(
        "| upper bound"
    )


def test_real_atc_scores_the_cliff_map_beside_ff_and_bff(atc_run):
    main = atc_run[1]["trajectory alpha 5.0"]
    assert set(main["fixed_models"]) == {"atc-20121024-cliff.csv", XML}
    west = main["fixed_models"][XML]
    assert west["source"]["locations"] == 1599 and west["n_no_model"] > 0  # the XML covers only the west part
    cliff = main["fixed_models"]["atc-20121024-cliff.csv"]
    assert cliff["source"]["kind"] == "cliff-map" and cliff["source"]["locations"] == 1368
    assert main["L"]["BFF(uniform)"][0] < cliff["L"] < main["upper_bound"]
    assert set(cliff["reached_at_n"]) == set(main["L"])
    for name, n in cliff["reached_at_n"].items():
        values = np.asarray(main["L"][name])
        assert (n is None and values.max() < cliff["L"]) or values[main["n"].index(n)] >= cliff["L"]


def test_the_oracle_prior_beats_uniform_on_other_hours(atc_run):
    main = atc_run[1]["trajectory alpha 5.0"]
    assert main["L"]["BFF(oracle)"][0] > main["L"]["BFF(uniform)"][0] + 0.02
    overtakes = main["ff_overtakes"]["BFF(oracle)"]
    assert overtakes is None or overtakes["people"] == main["people"][main["n"].index(overtakes["n"])]


def test_resuming_with_other_training_cells_is_refused(atc_run, capsys):
    out = atc_run[0]
    with pytest.raises(SystemExit) as exit_info:
        real_atc.main([*ATC, "--out", str(out), "--set", "min_cell_count=3", *QUICK])
    err = capsys.readouterr().err
    assert (
        exit_info.value.code == 2
        and "trained with other settings or data (run folder, requested): min_cell_count 10 vs 3" in err
    )


def test_the_atc_hours_a_set_saw_are_known_through_links_and_dots(tmp_path):
    (tmp_path / "mall").symlink_to(SHARED / "atc-20121024")
    atc_real = RunDir(pretrained.load("atc-real").folder)
    for folder in (tmp_path / "mall", SHARED / "atc-20121024" / ".." / "atc-20121024"):
        assert atc_real.seen_atc_hours(folder) == set(range(9, 15))
    assert atc_real.seen_atc_hours(tmp_path) == set()
    run = tmp_path / "run"  # a run trained through the link: its hours are the day's too
    run.mkdir()
    source = {"dataset": "ATC pedestrian tracking", "path": str(tmp_path / "mall"), "train_hours": "9-10"}
    (run / "settings.json").write_text(json.dumps({"data_source": source}))
    assert RunDir(run).seen_atc_hours(SHARED / "atc-20121024") == {9, 10}


def test_alpha_study_scores_the_eth_scenes_with_priors_that_never_saw_them(tmp_path, capsys):
    from experiments.alpha_study import main as alpha_study

    argv = ["--preset", "test", "--set", f"ewap_dir={SHARED / 'ewap'}", "--workdir", str(tmp_path)]
    with pytest.raises(SystemExit) as stop:
        alpha_study.main([*argv, "--set", "priors=pretrained:general"])
    assert stop.value.code == 2 and "pretrained:general was trained on eth, hotel" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_effective_alpha_puts_the_real_atc_hours_on_the_settings_grid(tmp_path):
    from experiments.common import scenes
    from experiments.effective_alpha import config as effective_config
    from experiments.effective_alpha import run as effective_run

    (tmp_path / scenes.ATC_DIR).symlink_to(SHARED / scenes.ATC_DIR)
    config = dataclasses.replace(effective_config.presets()["test"], grid_resolution=2.0, min_speed=0.5)
    env, _ = effective_run.environments(config, tmp_path)["ATC real, 15-20 h"]
    assert env.grid.resolution == 2.0 and env.evaluation.velocity.min() >= 0.5


def test_real_atc_refuses_overlapping_hours_and_bad_hours(tmp_path, capsys):
    argv = ["--set", f"data_dir={SHARED / 'atc-20121024'}", "--out", str(tmp_path), *QUICK]
    with pytest.raises(SystemExit) as exit_info:
        real_atc.main([*argv, "--set", "train_hours=9-15", "--set", "test_hours=15-20"])
    assert exit_info.value.code == 2 and "overlap in hours 15" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        real_atc.main([*argv, "--set", "train_hours=25"])
    assert "train_hours: " in capsys.readouterr().err
    with pytest.raises(SystemExit):
        real_atc.main(QUICK)
    assert "data_dir is required" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # atc-real learnt from hours 9-14: they are no test of it
        real_atc.main(
            [*argv, "--set", "priors=pretrained:atc-real", "--set", "train_hours=15", "--set", "test_hours=9-14"]
        )
    assert exit_info.value.code == 2
    assert "pretrained:atc-real was trained on ATC hours 9-14 of this day, which test_hours" in capsys.readouterr().err


def test_transfer_thor_and_score_priors_on_the_real_room(atc_run, tmp_path):
    out = tmp_path / "thor"
    cliff = ["--set", f"cliff={SHARED / 'cliff' / 'thor3_cliff.csv'}"]
    record = transfer_thor.main(
        ["--preset", "test", "--set", f"data_dir={SHARED / 'thor'}", "--set", f"priors={atc_run[0]}", "--out", str(out)]
        + ["--no-progress", "--set", "max_n=140000", *cliff]
    )
    assert record["fixed_models"]["thor3_cliff.csv"]["source"]["components"] == 474
    assert "| CLiFF-map thor3_cliff.csv (given; built from THÖR3 runs" in (out / "table1.md").read_text()
    assert record["environment"] == "thor3" and record["paper_counterpart"] == "KTH"
    assert record["n"][:3] == [0, 100, 200] and record["n"][-1] == record["n_fit"] == record["n_eval"]
    assert record["data_source"]["observations"] + record["data_source"]["dropped_slow"] == 2721
    blind = [n for n in pretrained.names() if "thor3" not in RunDir(pretrained.load(n).folder).seen_scenes()]
    shipped = {f"BFF({r:g} m {name})" for name in blind for r in pretrained.load(name).resolutions}
    assert set(record["L"]) == {"FF", "BFF(uniform)", "BFF(1 m)"} | shipped  # sets that saw the room: left out
    assert len(blind) < len(pretrained.names())  # pretrained:general was trained on THÖR3
    for name in ("priors_thor3.png", "scene_thor3.png", "fig3.png", "fig4_thor3.png", "prior_thor3_1.npz"):
        assert (out / name).stat().st_size > 0, name

    scored = tmp_path / "scores"
    score_priors.main(
        ["--preset", "test", "--set", f"priors={atc_run[0]}", "--set", f"data_root={SHARED}", "--out", str(scored)]
    )
    scores = json.loads((scored / "transfer_scores.json").read_text())
    assert scores["percent"]["thor3"]["1"] == pytest.approx(_percent(record, "BFF(1 m)"), abs=1e-9)
    assert set(scores["percent"]) == set(scores["log_percent"]) == set(pretrained.SCORED_SCENES)
    for key in ("percent", "log_percent"):
        mean = np.mean([scores[key][s]["1"] for s in pretrained.SCORED_SCENES])
        assert scores[f"mean_{key}"] == {"1": pytest.approx(mean)}
    assert scores["log"]["thor3"]["uniform"] == pytest.approx(np.log(1 / 8))
    assert scores["log_percent"]["thor3"]["1"] == pytest.approx(
        100 * (scores["log"]["thor3"]["1"] - np.log(1 / 8)) / (scores["own_ff_log"]["thor3"] - np.log(1 / 8))
    )


def _percent(record, name):
    L, uniform, upper = record["L"][name][0], record["L"]["BFF(uniform)"][0], record["upper_bound"]
    return 100 * (L - uniform) / (upper - uniform)


def test_ship_a_real_run_with_its_notice_manifest_and_best_checkpoints_only(atc_run, tmp_path, capsys):
    out, _ = atc_run
    root = tmp_path / "sets"
    scores = {"mean_log_percent": {"1": 12.5}, "log_percent": {"thor3": {"1": 12.5}}, "priors": str(out)}
    (tmp_path / "scores.json").write_text(json.dumps(scores))
    argv = [
        "--preset",
        "test",
        "--set",
        f"run={out}",
        "--set",
        "name=mine",
        "--set",
        f"root={root}",
        "--workdir",
        str(tmp_path / "w"),
    ]
    with pytest.raises(SystemExit):
        ship_priors.main(argv)  # a new set needs a description
    for other, message in (
        (scores | {"priors": "pretrained:corpus"}, "scores priors 'pretrained:corpus', not the run shipped"),
        (scores | {"mean_log_percent": {"0.4": 1.0, "1": 12.5}}, "mean_log_percent scores resolutions 0.4, 1, the"),
    ):
        (tmp_path / "other.json").write_text(json.dumps(other))
        with pytest.raises(SystemExit):
            ship_priors.main([*argv, "--set", "description=x", "--set", f"scores={tmp_path}/other.json"])
        assert message in capsys.readouterr().err and not root.exists()
    manifest = ship_priors.main([*argv, "--set", "description=a test set", "--set", f"scores={tmp_path}/scores.json"])
    target = root / "mine"
    shipped = RunDir(target)
    assert shipped.has_trained_priors() and shipped.resolutions() == (1.0,)
    assert len(list((target / "priors/1/checkpoints").iterdir())) == 1  # the best epoch only
    assert sorted(p.name for p in target.iterdir()) == ["NOTICE.md", "priors", "settings.json"]  # no results
    notice = (target / ship_priors_run.NOTICE).read_text()
    assert "Brščić" in notice and "research purposes only" in notice and "hours 9 " in notice
    entry = manifest["sets"]["mine"]
    assert entry["training_data"]["kind"] == "real" and "research purposes only" in entry["training_data"]["terms"]
    assert entry["scores"]["mean_log_percent"] == {"1": 12.5} and entry["validation"]["1"]["epochs"] == 1
    assert manifest["default"] == {
        "set": "mine",
        "resolution": 1.0,
        "score": "mean_log_percent",
        "value": 12.5,
        "why": "highest mean held-out log-score % at n = 0 over thor3, eth, hotel: 12.5 %",
    }
    assert json.loads((root / "manifest.json").read_text()) == manifest


def test_cliff_checks_on_the_shared_cliff_maps(atc_run, tmp_path, capsys):
    from bff_jax import DirichletMap
    from bff_jax.io import thor
    from bff_jax.io.model_file import save_model
    from experiments.common import scenes, settings

    out, _ = atc_run
    room = thor.load_room(SHARED / "thor")
    grid = scenes.thor_environment(room, settings.preset("test")).grid
    rng = np.random.default_rng(0)
    smooth = rng.dirichlet(np.full(8, 20.0), grid.shape).astype(np.float32)  # near uniform, as priors of rooms are
    thor_prior = save_model(tmp_path / "thor_prior.npz", DirichletMap.create(smooth), grid, {})
    argv = ["--preset", "test", "--set", f"data={SHARED}", "--set", f"atc_prior={out / 'prior_atc_1.npz'}"]
    with pytest.raises(SystemExit) as stop:
        cliff_checks.main([*argv, "--workdir", str(tmp_path), "--set", f"thor_prior={out / 'prior_atc_1.npz'}"])
    assert stop.value.code == 2 and "not THÖR3's floor-field grid" in capsys.readouterr().err
    record = cliff_checks.main([*argv, "--workdir", str(tmp_path), "--set", f"thor_prior={thor_prior}"])
    assert record["reference_point_all_rows"]["per_observation_radius_0.75"] == pytest.approx(0.2275, abs=1e-4)
    assert record["west_part"]["cells"] > 0 and set(record["west_part"]) == {
        "cells",
        "xml",
        "csv",
        "atc-real 1 m prior",
    }
    assert record["round_trip_thor3"]["max_probability_change"] < 0.05
    assert json.loads((tmp_path / "checks.json").read_text()) == record


def test_hourly_atc_all_day_hourly_ff_and_hourly_bff(tmp_path, capsys):
    out = tmp_path / "hourly"
    argv = ["--set", f"data_dir={SHARED / 'atc-20121024'}", "--set", "all_day_hours=9", "--set", "hours=19-20"]
    records = hourly_atc.main(["--preset", "test", *argv, "--out", str(out), "--no-progress"])
    assert set(records) == {19, 20}
    for r in records.values():
        L = {name: np.asarray(v) for name, v in r["L"].items()}
        assert set(L) == {"(a) all-day BFF", "(b) hourly FF", "(c) hourly BFF"}
        assert r["n"][0] == 0 and r["n"][-1] == r["n_fit"] and all(np.diff(r["n"]) > 0)
        assert L["(a) all-day BFF"][0] == pytest.approx(L["(c) hourly BFF"][0], abs=1e-6)  # n = 0: the all-day map
        assert L["(b) hourly FF"][0] == pytest.approx(r["uniform"])  # no observations: no model, uniform
        assert L["(c) hourly BFF"][-1] > L["(c) hourly BFF"][0] and L["(c) hourly BFF"][0] > r["uniform"]
        assert all(a > 0 for a in r["alpha_t"][1:])
        check = r["hour_check"]
        assert (
            check["in_the_file_hour"] + check["other_hours"] == r["n_fit"]
            and check["in_the_file_hour"] > 0.9 * r["n_fit"]
        )
    saved = json.loads((out / "hourly_atc.json").read_text())
    assert saved["source"]["all_day_hours"] == "9" and set(saved["source"]["all_day_counts_per_local_hour"]) <= {
        "9",
        "10",
    }
    for name in ("hourly_atc.md", "hourly_atc.png"):
        assert (out / name).stat().st_size > 0
    with pytest.raises(SystemExit):
        hourly_atc.main([*argv[:2], "--set", "all_day_hours=9-15", "--set", "hours=15", "--out", str(out)])
    with pytest.raises(SystemExit) as stop:  # atc-real learnt from hours 9-14 of this day
        hourly_atc.main([*argv[:2], "--set", "all_day_hours=15-20", "--set", "hours=8-9", "--out", str(out)])
    assert stop.value.code == 2
    assert "pretrained:atc-real was trained on ATC hours 9 of this day" in capsys.readouterr().err
