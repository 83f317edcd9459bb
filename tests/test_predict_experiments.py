"""The prediction experiments end to end on their test presets (real scenes of ../shared/data)."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import ON_CI

from bff_jax import pretrained
from bff_jax.errors import ConfigError
from experiments.predict_atc import config as atc_config
from experiments.predict_atc import main as atc_cli
from experiments.predict_thor3 import config as thor_config
from experiments.predict_thor3 import main as thor_cli

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
pytestmark = pytest.mark.slow


def _needs(*folders):
    if not ON_CI and not all((SHARED / f).is_dir() for f in folders):
        pytest.skip(f"{SHARED} lacks {', '.join(folders)}")


@pytest.fixture(scope="module")
def thor_run(tmp_path_factory):
    _needs("thor", "ewap")
    workdir = tmp_path_factory.mktemp("predict_thor3")
    record = thor_cli.main(
        ["--preset", "test", "--set", f"shared={SHARED}", "--no-progress", "--workdir", str(workdir)]
    )
    return workdir, record


def test_thor3_scores_every_method_on_the_same_people(thor_run):
    workdir, record = thor_run
    assert record["people"] == 90 and record["horizons"] == ["1.2", "2.4", "4.8", "8", "10", "12"]
    rows = record["rows"]
    assert {"constant velocity", "BFF cross-fitted (prior + the other people), published step"} <= set(rows)
    pairs = [rows["constant velocity"][h]["pairs"] for h in record["horizons"]]
    assert all(p <= most for p, most in zip(pairs, [86, 64, 42, 31, 20, 4])) and pairs[-1] >= 1
    ending = [name for name in rows if "futures end off" in name]
    assert len(ending) == 4  # observed cells and the client's map: people whose futures all ended are left out
    for name, row in rows.items():
        assert [row[h]["pairs"] for h in record["horizons"]] == pairs, name
        assert all(0 < row[h]["ade_best"] <= row[h]["ade_mean"] for h in record["horizons"]), name
    cv = rows["constant velocity"]
    assert cv["8"]["ade_sd"] == 0.0 and 1.0 < cv["8"]["ade_mean"] < 2.0  # one deterministic future
    step = record["tuned"]["pretrained:corpus"]["step"]
    costs = record["tuned"]["pretrained:corpus"]["costs"]
    best = min(costs, key=lambda sb: np.mean(list(costs[sb].values())))
    assert f"{step['sharpen']:g},{step['beta']:g}" == best and set(costs[best]) == {"hotel"}
    interval = record["intervals"]["BFF prior corpus, nobody observed, published step - constant velocity @ 8"]
    # every future of both methods runs to 8 s: the pair has everyone whose truth reaches it, more than the table
    assert interval["low"] <= interval["mean"] <= interval["high"] and interval["pairs"] == 31 >= pairs[3]
    table = (workdir / "table.md").read_text()
    assert "| constant velocity |" in table and "paired difference of mean ADE" in table
    assert (workdir / "futures.png").stat().st_size > 0
    assert json.loads((workdir / "table.json").read_text())["rows"] == rows


def test_atc_predicts_afternoon_people_with_maps_of_the_morning(tmp_path):
    _needs("atc-20121024")
    record = atc_cli.main(
        ["--preset", "test", "--set", f"shared={SHARED}", "--no-progress", "--workdir", str(tmp_path)]
    )
    assert record["people"] == 20 and record["horizons"] == ["1", "5", "10", "20"]
    rows = record["rows"]
    morning = rows["BFF morning (prior + the morning's people), published step"]
    assert any("whole-day CLiFF-map" in name for name in rows)
    assert all(morning[h]["pairs"] == rows["constant velocity"][h]["pairs"] for h in record["horizons"])
    assert rows["constant velocity"]["1"]["ade_mean"] == pytest.approx(rows["constant velocity"]["1"]["fde_mean"])
    assert (tmp_path / "futures.png").is_file() and not (tmp_path / "peer").exists()


def test_the_configurations_name_what_they_refuse(tmp_path):
    with pytest.raises(ConfigError, match="an hour may be in one of them only"):
        atc_config.Config(map_hours=(9, 13))
    with pytest.raises(ConfigError, match="an hour may be in one of them only"):
        atc_config.Config(tune_hours=(11,))
    with pytest.raises(ConfigError, match="walls_grid: one or more of none, stop, resample"):
        atc_config.Config(walls_grid=("bounce",))
    with pytest.raises(ConfigError, match="peer, peer_python: give both"):
        atc_config.Config(peer="x")
    with pytest.raises(ConfigError, match=r"peer: nowhere holds no run_cliff_lhmp\.py"):
        atc_config.Config(peer="nowhere", peer_python="python")
    (tmp_path / "run_cliff_lhmp.py").write_text("")
    with pytest.raises(ConfigError, match=r"peer_python: /no/python is not a program"):
        thor_config.Config(peer=str(tmp_path), peer_python="/no/python")
    with pytest.raises(ConfigError, match="tune_on: not thor3"):
        thor_config.Config(tune_on=("thor3",))
    with pytest.raises(ConfigError, match="folds: at least 2"):
        thor_config.Config(folds=1)
    for config, fields, message in (
        (thor_config.Config, {"seeds": (0, 0)}, "seeds: 0 given more than once"),
        (atc_config.Config, {"priors": ("pretrained:corpus",) * 2}, "priors: pretrained:corpus given more than once"),
        (
            atc_config.Config,
            {"priors": ("pretrained:corpus", str(pretrained.load("corpus").folder))},
            "priors: pretrained:corpus and .* are one run folder",
        ),
        (atc_config.Config, {"seeds": (2**64,)}, r"seeds: sampling seeds are whole numbers from 0 to 2\^63 - 1"),
        (thor_config.Config, {"radius": 1e300}, "radius: the client's squared distance .* got 1e\\+300"),
        (thor_config.Config, {"confidence_half": float("inf")}, "confidence_half: must be a positive number"),
    ):
        with pytest.raises(ConfigError, match=message):
            config(**fields)


def test_rooms_too_large_for_memory_and_more_folds_than_people_are_refused_before_any_future(tmp_path, capsys):
    _needs("thor")
    argv = ["--preset", "test", "--set", f"shared={SHARED}", "--no-progress", "--workdir", str(tmp_path)]
    for setting, message in (("samples=1000000000", "samples, horizon: thor3: "), ("folds=100000", "folds: 100000")):
        with pytest.raises(SystemExit) as stop:
            thor_cli.main([*argv, "--set", setting])
        assert stop.value.code == 2 and message in capsys.readouterr().err


def test_a_peer_that_is_not_the_published_client_is_refused_before_any_work(tmp_path):
    import sys

    from experiments.common.prediction import probe_peer

    runner = tmp_path / "run_cliff_lhmp.py"
    runner.write_text("print('hello')\n")  # runs, but takes none of the client's options
    with pytest.raises(ConfigError, match=r"--help: not the published client's runner \(its --help does not name"):
        probe_peer(str(tmp_path), sys.executable)
    runner.write_text("raise SystemExit('needs pandas')\n")
    with pytest.raises(ConfigError, match=r"not the published client's runner \(needs pandas\)"):
        probe_peer(str(tmp_path), sys.executable)
    runner.write_text("print('--data --persons --errors --method --mod')\n")
    probe_peer(str(tmp_path), sys.executable)
