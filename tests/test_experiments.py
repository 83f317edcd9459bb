"""Both paper experiment modules end to end with --preset test on a tiny scene, and their error paths."""

import dataclasses
import json
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from bff_jax import pretrained, testing
from bff_jax.prior import inference, nets
from experiments.alpha_study import main as alpha_study
from experiments.common import settings
from experiments.train_atc import main as train_atc
from experiments.transfer_kth import main as transfer_kth

pytestmark = pytest.mark.slow

COMMON = ["--preset", "test", "--no-progress"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return testing.write_tiny_layout(tmp_path_factory.mktemp("data"), people=100)


@pytest.fixture(scope="module")
def atc_run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("atc")
    record = train_atc.main(["--set", f"data_dir={tiny}", "--workdir", str(out), *COMMON])
    return out, record


@pytest.fixture(scope="module")
def kth_run(tiny, atc_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("kth")
    record = transfer_kth.main(
        ["--preset", "test", "--set", f"data_dir={tiny}", "--workdir", str(out), "--set", f"priors={atc_run[0]}"]
        + ["--no-progress"]
    )
    return out, record


def check_curves(record, k=8):
    assert record["schema"] == "bff_jax.curves/1"
    for key in ("n", "L", "upper_bound", "alpha", "data_source", "git_commit", "settings", "environment"):
        assert key in record, key
    assert set(record["L"]) == {"FF", "BFF(uniform)", "BFF(0.4 m)", "BFF(0.8 m)", "BFF(1 m)"}
    assert record["L"]["BFF(uniform)"][0] == 1 / k
    for values in record["L"].values():
        assert len(values) == len(record["n"]) and max(values) <= 1.0
    assert record["n"][-1] == record["n_fit"]
    assert record["L"]["FF"][-1] == pytest.approx(record["upper_bound"], rel=1e-6)


def test_train_atc_outputs(atc_run):
    out, record = atc_run
    check_curves(record)
    assert json.loads((out / "curves_atc.json").read_text()) == record
    assert record["data_source"]["kind"] == "real"  # a folder without scenes.json
    for name in (
        "fig3.png",
        "fig4_atc.png",
        "table1.md",
        "table1.json",
        "settings.json",
        "prior_atcs_0.4.npz",
        "prior_atcs_1_directions.png",
        "priors/0.8/loss.png",
    ):
        assert (out / name).stat().st_size > 0, name
    table = json.loads((out / "table1.json").read_text())
    assert table["rows"]["uniform"]["ATC-S"]["L"] == 0.125
    assert "| upper bound |" in (out / "table1.md").read_text()


def test_transfer_kth_outputs(kth_run):
    out, record = kth_run
    check_curves(record)
    assert record["environment"] == "KTH"
    table = json.loads((out / "table1.json").read_text())
    assert set(table["rows"]["0.4 m"]) == {"ATC-S", "KTH"}
    for name in ("fig3.png", "fig4_kth.png", "prior_kth_0.8_arrows.png"):
        assert (out / name).stat().st_size > 0, name


def test_fitted_alpha_end_to_end(tiny, atc_run, tmp_path):
    record = transfer_kth.main(
        ["--preset", "test", "--set", f"data_dir={tiny}", "--out", str(tmp_path), "--set", f"priors={atc_run[0]}"]
        + ["--set", "alpha=fit", "--no-progress"]
    )
    assert record["alpha"] == "fit" and record["settings"]["alpha"] == "fit"
    alphas = record["alphas"]["BFF(1 m)"]
    assert len(alphas) == len(record["n"]) and len(set(alphas[1:])) > 1  # refitted at each n
    assert (tmp_path / "fig4_kth.png").stat().st_size > 0


def test_fit_on_training_day(tiny, tmp_path):
    record = train_atc.main(
        ["--set", f"data_dir={tiny}", "--workdir", str(tmp_path), *COMMON, "--set", "fit_on=train"]
        + ["--set", "resolutions=1.0"]
    )
    assert record["settings"]["fit_on"] == "train" and "ATC-W" in record["label"]
    assert record["L"]["BFF(uniform)"][0] == 0.125


def test_missing_data_names_file_and_layout(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        train_atc.main(["--set", f"data_dir={tmp_path}", "--workdir", str(tmp_path / "o"), *COMMON])
    assert err.value.code == 2
    message = capsys.readouterr().err
    assert "localization_grid.yaml" in message and "expected layout" in message and message.count("\n") == 1


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("resolutions=0.33", "resolutions 0.33, net.window 16: input resolution 0.33 m/px must be a whole multiple"),
        ("net.k=1048576", "net.k: k must be a positive integer number of direction bins (at most 1024)"),
        ("train.learning_rate=0.01", "other settings or data (run folder, requested): train.learning_rate 0.001 vs"),
        ("train.seed=5", "train.seed 0 vs 5"),
        ("net.dropout=0.3", "network settings (net)"),
        ("grid_resolution=2", "grid_resolution 1.0 vs 2.0"),
        ("min_cell_count=3", "min_cell_count 1 vs 3"),
        ("min_speed=0.5", "min_speed"),
        ("train.epochs=2", None),  # more epochs: the run resumes (here the refusal below, of fewer, is checked)
    ],
)
def test_networks_the_map_cannot_take_are_refused_before_the_run_folder_changes(
    tiny, atc_run, tmp_path, capsys, assignment, message
):
    done = tmp_path / "done"
    shutil.copytree(atc_run[0], done)
    if message is None:  # networks that had three epochs are not to be labelled with two
        for history in (done / "priors").glob("*/history.json"):
            history.write_text(json.dumps(json.loads(history.read_text()) * 3))
        message = "train.epochs: 3 already trained vs 2"
    before = (done / "settings.json").read_bytes()
    with pytest.raises(SystemExit) as stop:
        train_atc.main(["--set", f"data_dir={tiny}", "--workdir", str(done), *COMMON, "--set", assignment])
    assert stop.value.code == 2 and message in capsys.readouterr().err
    assert (done / "settings.json").read_bytes() == before


def test_a_resume_compares_the_data_folder_not_its_spelling_and_the_epochs_of_the_resolutions_asked(
    atc_run, tmp_path, monkeypatch
):
    from experiments.common.pipeline import TRAINING_FIELDS
    from experiments.common.rundir import RunDir

    done = tmp_path / "done"
    shutil.copytree(atc_run[0], done)
    run = RunDir(done)
    saved = run.settings()
    monkeypatch.chdir(Path(saved["data_source"]["path"]).parent)
    relative = saved | {"data_source": saved["data_source"] | {"path": Path(saved["data_source"]["path"]).name}}
    run.write_settings(relative, (*TRAINING_FIELDS, "data_source"))  # the same folder, written relative to here
    history = done / "priors" / "0.4" / "history.json"
    history.write_text(json.dumps(json.loads(history.read_text()) * 3))
    fewer = saved | {"train": saved["train"] | {"epochs": 2}}
    run.write_settings(fewer | {"resolutions": [0.8, 1.0]})  # their networks had one epoch each
    with pytest.raises(ValueError, match=r"train\.epochs: 3 already trained vs 2"):
        run.write_settings(fewer)


def test_a_network_is_not_resumed_on_other_counts_in_the_same_cells(tmp_path):
    from experiments.common.pipeline import check_targets, digest

    counts = np.zeros((2, 3, 8), np.int32)
    counts[0, 1, 2] = 4
    check_targets(tmp_path, {"train_cells": 1, "train_counts": digest(counts)})
    check_targets(tmp_path, {"train_cells": 1, "train_counts": digest(counts.copy())})  # the same data resumes
    turned = np.roll(counts, 4, axis=-1)  # every motion turned by pi: the same cells, other targets
    with pytest.raises(ValueError, match=r"trained on other cells or counts .*train_counts"):
        check_targets(tmp_path, {"train_cells": 1, "train_counts": digest(turned)})
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "targets.json").write_text(json.dumps({"train_cells": 1}))  # kept before fingerprints
    check_targets(tmp_path / "old", {"train_cells": 1, "train_counts": digest(turned)})


def test_priors_of_another_network_are_refused(tiny, atc_run, tmp_path, capsys):
    forged = tmp_path / "forged"
    shutil.copytree(atc_run[0] / "priors", forged / "priors")
    settings = json.loads((atc_run[0] / "settings.json").read_text())
    settings["net"]["growth"] = 6
    (forged / "settings.json").write_text(json.dumps(settings))
    with pytest.raises(SystemExit) as err:
        transfer_kth.main(
            ["--set", f"data_dir={tiny}", "--workdir", str(tmp_path / "b"), "--set", f"priors={forged}"]
            + ["--no-progress"]
        )
    assert err.value.code == 2 and "different network configuration" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        transfer_kth.main(["--set", f"priors={tmp_path / 'nothing'}", "--no-progress"])
    assert "nothing: no such folder (expected a run folder or pretrained:NAME)" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        transfer_kth.main(["--set", f"priors={tmp_path / 'empty'}", "--no-progress"])
    assert "holds no trained priors" in capsys.readouterr().err
    copy = tmp_path / "copy"
    shutil.copytree(atc_run[0], copy)
    before = (copy / "settings.json").read_bytes()
    with pytest.raises(SystemExit):  # a refused run does not rewrite the finished run's settings first
        train_atc.main(["--set", f"data_dir={tiny}", "--set", f"priors={tmp_path / 'nothing'}", "--workdir", str(copy)])
    assert "nothing: no such folder" in capsys.readouterr().err and (copy / "settings.json").read_bytes() == before


def test_shipped_pretrained_priors_load():
    for name in pretrained.names():
        shipped = pretrained.load(name)
        assert shipped.preset == "cpu"
        for resolution in shipped.resolutions:
            net, variables, meta = inference.load_variables(shipped.checkpoint(resolution))
            assert net == settings.preset("cpu").net and meta["epoch"] == shipped.validation[resolution]["epoch"]
            leaves = jax.tree_util.tree_leaves(variables["params"])
            assert sum(v.size for v in leaves) == nets.parameter_count(net)


def test_alpha_study_on_tiny_scene(tiny, atc_run, tmp_path):
    records = alpha_study.main(
        ["--preset", "test", "--set", f"priors={atc_run[0]}", "--set", f"data_dir={tiny}", "--set", "ewap_dir=none"]
        + ["--set", "max_n=4000", "--workdir", str(tmp_path)]
    )
    assert [r["environment"] for r in records] == ["ATC-S", "KTH"]
    for r in records:
        assert set(r["L_fitted_alpha"]) == set(r["L_fixed_alpha_5"]) - {"FF"}
        assert r["L_fitted_alpha"]["BFF(uniform)"][0] == 0.125
        assert len(r["alpha_per_n"]["BFF(0.4 m)"]) == len(r["n"])
    assert (tmp_path / "alpha_curves.png").stat().st_size > 0 and "| KTH |" in (tmp_path / "alpha_table.md").read_text()
    table = (tmp_path / "alpha_table.md").read_text()
    ff = next(line for line in table.splitlines() if line.startswith("| KTH | FF |"))
    assert ff.count("n/a") == (10000 not in records[1]["n"]) + (2000 not in records[1]["n"])  # unreached sizes


def test_effective_alpha_on_the_simulated_scenes(tmp_path):
    from experiments.effective_alpha import main as effective_alpha

    records = effective_alpha.main(["--preset", "test", "--workdir", str(tmp_path), "--no-progress"])
    assert set(records) == {"sim mall, day 2", "sim library"}
    for record in records.values():
        assert record["prior"].startswith("pretrained:sim-mall") and record["by_n"]
        for row in record["by_n"].values():
            assert set(row["log_likelihood"]) == {"raw, alpha 5", "raw, fitted alpha", "effective, fitted alpha"}
            assert all(v < 0 for v in row["log_likelihood"].values()) and row["alpha"]["effective"] > 0
    assert all(r["settings"]["grid_resolution"] == 1.0 for r in records.values())
    assert json.loads((tmp_path / "effective_alpha.json").read_text()) == json.loads(json.dumps(records))
    assert "| sim library |" in (tmp_path / "effective_alpha.md").read_text()


def test_shipping_refuses_a_name_root_or_table_that_would_harm_the_sets_before_touching_them(tmp_path):
    from experiments.ship_priors import config as ship_config
    from experiments.ship_priors import run as ship_priors

    root = tmp_path / "root"
    (root / "other").mkdir(parents=True)
    (root / "other" / "keep.txt").write_text("k")
    (tmp_path / "afile").write_text("x")
    for change, message in (
        ({"name": ""}, "name: a set's name is letters"),  # root / "" is the root: every set was removed
        ({"name": ".."}, "name: a set's name is letters"),  # the root's parent
        ({"name": "a/b"}, "name: a set's name is letters"),
        ({"root": str(tmp_path / "afile")}, "root: .*afile is a file"),
        ({"leave_one_out": str(tmp_path / "none.json")}, "leave_one_out: .*none.json: no such file"),
    ):
        config = ship_config.Config(run=str(tmp_path), root=str(root), description="d")
        with pytest.raises(ValueError, match=message):
            ship_priors.run(dataclasses.replace(config, **change), tmp_path / "report")
    assert (root / "other" / "keep.txt").read_text() == "k" and sorted(p.name for p in root.iterdir()) == ["other"]


def test_shipping_a_run_with_broken_records_leaves_the_shipped_set_as_it_was(atc_run, tmp_path):
    """A run whose history, settings or scores cannot be read is refused before the set is replaced."""
    from experiments.ship_priors import config as ship_config
    from experiments.ship_priors import run as ship_priors

    root = tmp_path / "root"
    config = ship_config.Config(run=str(atc_run[0]), root=str(root), name="mine", description="d")
    ship_priors.run(config, tmp_path / "report")
    shipped = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    broken = tmp_path / "broken"

    def empty_history(run):
        for history in run.glob("priors/*/history.json"):
            history.write_text("[]")

    def no_preset(run):
        settings = json.loads((run / "settings.json").read_text())
        (run / "settings.json").write_text(json.dumps({k: v for k, v in settings.items() if k != "preset"}))

    def bad_scores(run):
        (run / "transfer_scores.json").write_text("{bad")

    for spoil, message in (
        (empty_history, r"history.json: not a training history"),
        (no_preset, r"settings.json: lacks preset"),
        (bad_scores, r"transfer_scores.json: not valid JSON"),
    ):
        shutil.rmtree(broken, ignore_errors=True)
        shutil.copytree(atc_run[0], broken)
        spoil(broken)
        with pytest.raises(ValueError, match=message):
            ship_priors.run(dataclasses.replace(config, run=str(broken)), tmp_path / "report")
        assert {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()} == shipped, message
