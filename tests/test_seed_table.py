"""Table I over seeds: mean, spread and range per row, against numbers computed by hand."""

import json

import numpy as np
import pytest

from experiments.common.rundir import RunDir
from experiments.seed_table import main as seed_table_cli
from experiments.seed_table import run as seed_table


def write_run(path, seed, one_m, extra=True):
    path.mkdir()
    (path / "settings.json").write_text(json.dumps({"train": {"seed": seed}}))
    rows = {
        "uniform": {"ATC": {"L": 0.125, "percent": 0.0}},
        "1 m": {"ATC": {"L": one_m, "percent": 100 * (one_m - 0.125) / 0.15}},
        "upper bound": {"ATC": {"L": 0.275, "percent": 100.0}},
    }
    if extra:
        rows["oracle"] = {"ATC": {"L": 0.25, "percent": 83.3}}
    (path / "table1.json").write_text(json.dumps({"n": 0, "rows": rows}))
    return RunDir(path)


def test_mean_spread_and_range_of_each_row(tmp_path):
    runs = [write_run(tmp_path / f"s{s}", s, L, extra=s != 2) for s, L in enumerate((0.19, 0.20, 0.21))]
    markdown, summary = seed_table.summarize(runs)
    assert summary["seeds"] == [0, 1, 2] and list(summary["rows"]) == ["uniform", "1 m", "upper bound", "oracle"]
    stats = summary["rows"]["1 m"]["ATC"]
    assert stats["L"]["mean"] == pytest.approx(0.20) and stats["L"]["std"] == pytest.approx(0.01)
    percents = [100 * (L - 0.125) / 0.15 for L in (0.19, 0.20, 0.21)]
    assert stats["percent"]["std"] == pytest.approx(np.std(percents, ddof=1))
    assert f"| 1 m | 0.200 ± 0.010 | 50.0 ± 6.7 ({percents[0]:.1f} to {percents[2]:.1f}) | 3 |" in markdown
    assert "| uniform | 0.125 | 0.0 | 3 |" in markdown
    assert "| oracle | 0.250 | 83.3 | 2 |" in markdown and summary["rows"]["oracle"]["ATC"]["seeds"] == [0, 1]
    alone = seed_table.summarize([runs[0], write_run(tmp_path / "s3", 3, 0.2, extra=False)])[0]
    assert "| oracle | 0.250 | 83.3 | 1 (seed 0) |" in alone


def test_writes_both_files_and_refuses_one_run_or_a_missing_table(tmp_path, capsys):
    runs = [str(write_run(tmp_path / f"s{s}", s, L).path) for s, L in enumerate((0.19, 0.21))]
    seed_table_cli.main(["--preset", "test", "--set", f"runs={','.join(runs)}", "--workdir", str(tmp_path / "out")])
    assert "| 1 m |" in (tmp_path / "out/table1_seeds.md").read_text()
    assert json.loads((tmp_path / "out/table1_seeds.json").read_text())["runs"] == runs
    with pytest.raises(ValueError, match="at least two runs"):
        seed_table.summarize([RunDir(tmp_path / "s0")])
    with pytest.raises(ValueError, match="given twice"):
        seed_table.summarize([RunDir(tmp_path / "s0"), RunDir(tmp_path / "s0")])
    other = write_run(tmp_path / "other", 5, 0.2)
    (other.path / "settings.json").write_text(json.dumps({"train": {"seed": 5, "epochs": 60}}))
    with pytest.raises(ValueError, match=r"differ in more than the seed: train\.epochs"):
        seed_table.summarize([RunDir(tmp_path / "s0"), other])
    (other.path / "settings.json").write_text(json.dumps({"train": {"seed": 0}}))
    with pytest.raises(ValueError, match="same seed"):
        seed_table.summarize([RunDir(tmp_path / "s0"), other])
    (other.path / "table1.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a Table I record"):
        seed_table.summarize([RunDir(tmp_path / "s1"), other])
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as exit_info:
        seed_table_cli.main(["--preset", "test", "--set", f"runs={runs[0]},{tmp_path / 'empty'}"])
    assert exit_info.value.code == 2 and "table1.json: no Table I" in capsys.readouterr().err


def write_folds(path, seed, logs, start="pretrained:corpus"):
    """A transfer_real work folder's table.json: two scenes with calibrated log % `logs`."""
    path.mkdir()
    rows = [
        {
            "scene": scene,
            "percent0": 10.0 + seed,
            "uniform_log0": -2.079,
            "raw": {"log_percent0": 5.0 * seed, "log0": -2.0},
            "calibrated": {"percent0": 20.0, "log_percent0": log, "log0": -2.1 if log < 0 else -1.9},
        }
        for scene, log in zip(("hotel", "thor3"), logs)
    ]
    settings = {"train": {"seed": seed}, "start": start, "folds": ["hotel", "thor3"] + (["all"] if seed == 0 else [])}
    (path / "table.json").write_text(json.dumps({"rows": rows, "settings": settings}))
    return RunDir(path)


def test_transfer_real_tables_give_each_scenes_spread_over_seeds(tmp_path):
    runs = [write_folds(tmp_path / f"s{s}", s, logs) for s, logs in enumerate(((10.0, -4.0), (12.0, 2.0), (14.0, 5.0)))]
    markdown, summary = seed_table.summarize_folds(runs)
    hotel = summary["scenes"]["hotel"]["calibrated log %"]
    assert (
        hotel["mean"] == pytest.approx(12.0) and hotel["std"] == pytest.approx(2.0) and hotel["values"] == [10, 12, 14]
    )
    mean = summary["scenes"]["mean"]["calibrated log %"]
    assert mean["values"] == pytest.approx([3.0, 7.0, 9.5]) and mean["std"] == pytest.approx(
        np.std([3, 7, 9.5], ddof=1)
    )
    assert summary["scenes"]["mean"]["log %"]["values"] == [0.0, 5.0, 10.0]
    assert summary["calibrated_above_uniform"] == [1, 2, 2]
    assert (
        "| hotel | 11.0 ± 1.0 (10.0 to 12.0) | 5.0 ± 5.0 (0.0 to 10.0) | 20.0 | 12.0 ± 2.0 (10.0 to 14.0) |" in markdown
    )
    assert "seeds 0, 1, 2" in markdown
    seed_table_cli.main(["--set", f"runs={','.join(str(r.path) for r in runs)}", "--workdir", str(tmp_path / "out")])
    assert json.loads((tmp_path / "out" / "table_seeds.json").read_text())["seeds"] == [0, 1, 2]


def test_transfer_real_runs_that_differ_beyond_the_seed_are_refused_unless_ignored(tmp_path):
    runs = [
        write_folds(tmp_path / "a", 0, (1.0, 2.0), "pretrained:general"),
        write_folds(tmp_path / "b", 1, (3.0, 4.0)),
    ]
    with pytest.raises(ValueError, match="differ in more than the seed: start"):
        seed_table.summarize_folds(runs)
    assert seed_table.summarize_folds(runs, ignore=("start",))[1]["ignored"] == ["start"]
    with pytest.raises(ValueError, match="two runs have the same seed"):
        seed_table.summarize_folds([runs[1], write_folds(tmp_path / "c", 1, (3.0, 4.0))])
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "table.json").write_text(json.dumps({"rows": {}}))
    with pytest.raises(ValueError, match="not a transfer_real table record"):
        seed_table.summarize_folds([runs[1], RunDir(tmp_path / "bad")])
