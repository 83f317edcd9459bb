"""The experiments' one argument layer: presets, `--set` overrides of any field, help, and run folders."""

import argparse
import dataclasses
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bff_jax.errors import BffError, ConfigError
from experiments.common import cli, fields, rundir, settings
from experiments.real_atc import config as real_atc_config
from experiments.train_atc import config as train_atc_config
from experiments.transfer_kth import config as transfer_kth_config

ROOT = Path(__file__).resolve().parents[1]


def configured(module, argv):
    parser = cli.build_parser("experiments.x", module, "doc")
    return cli.configure(module, parser.parse_args(argv))


def test_presets_and_overrides():
    name, why = cli.default_preset(train_atc_config)
    assert name == "cpu" and "CPU" in why
    s, why = configured(
        train_atc_config,
        [
            "--preset",
            "paper",
            *("--set", "train.epochs=3", "--set", "resolutions=0.4,1", "--set", "net.growth=8"),
            *("--set", "alpha=2", "--set", "net.down_layers=2,2,2,2,2", "--set", "net.upsampling=transposed"),
        ],
    )
    assert (s.train.epochs, s.resolutions, s.net.growth, s.alpha, s.train.batch_size) == (3, (0.4, 1.0), 8, 2.0, 32)
    assert s.net.down_layers == (2,) * 5 and s.net.upsampling == "transposed"
    assert s.net.first_filters == 48 and why == "preset paper"
    assert not s.train.centre_only and not s.data_parallel and s.train.augment
    s, _ = configured(
        train_atc_config,
        ["--preset", "quick", "--set", "train.centre_only=true", "--set", "data_parallel=yes", "--no-progress"]
        + ["--set", "train.augment=false", "--set", "alpha=fit", "--set", "missing=skip", "--set", "data_dir=none"],
    )
    assert s.train.centre_only and s.data_parallel and not s.train.augment and s.preset == "quick"
    assert s.alpha == "fit" and s.missing == "skip" and s.net == settings.preset("quick").net
    assert not s.progress and s.data_dir is None
    assert settings.preset("paper").train.epochs == 120 and settings.preset("test").train.epochs == 1
    with pytest.raises(ConfigError, match="unknown preset"):
        settings.preset("fast")


@pytest.mark.parametrize(
    "assignment, message",
    [
        ("net.upsampling=bilinear", "net.upsampling: must be one of"),
        ("missing=drop", "missing: must be one of uniform, skip, zero"),
        ("alpha=many", "alpha: cannot read 'many'"),
        ("net.down_layers=4,x", "net.down_layers: expected int"),
        ("train.epochs=2.5", "train.epochs: expected int"),
        ("alpha=-1", "alpha: must be a number from 0 to 1e"),
        ("alpha=1e31", r"alpha: must be a number from 0 to 1e\+30, 'fit' or 'fit-people', got 1e\+31"),
        ("chunk=0", "chunk"),
        ("resolutions=0.4,-1", "resolutions"),
        ("grid_resolution=0", "grid_resolution"),
        ("grid_resolution=1e-9", "grid_resolution: a cell size from 0.01 to 100 m"),
        ("train.epochs=0", "epochs"),
        ("net.window=30", "window"),
        ("net.dropout=1.5", "dropout"),
        ("train.learning_rate=0", "learning_rate"),
        ("train.learning_rate=1e300", "learning_rate must be at most 1 "),
        ("min_speed=-0.1", "min_speed"),
        ("chunks=5", "no such field; did you mean chunk"),
        ("preset=paper", "not a setting of this experiment"),
        ("epochs", "expected FIELD=VALUE"),
        ("data_parallel=maybe", "expected true or false"),
        ("train.seed=99999999999999999999999", "seed must be from 0 to 2"),
        ("net.k=6", "net.k: augmentation's quarter turns need k divisible by 4"),
        ("net.k=1", "net.k: a map of dynamics needs 2 or more"),
        ("train.eval_batch=100000000", "eval_batch must be at most 65,536"),
        ("alpha=0_5", r"alpha: .*no digit separators|alpha: cannot read '0_5'"),  # Python's float reads 5.0
        ("resolutions=0_4", "resolutions: expected float, got '0_4' .no digit separators"),
    ],
)
def test_bad_settings_are_config_errors_naming_the_field(assignment, message):
    with pytest.raises(ConfigError, match=message):
        configured(train_atc_config, ["--set", assignment])


def test_a_bad_setting_ends_the_run_with_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main("train_atc", ["--preset", "test", "--set", "alpha=-1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        "train_atc: alpha: must be a number from 0 to 1e+30, 'fit' or 'fit-people', got -1.0"
    ]


def test_a_refused_run_from_the_shell_ends_with_its_own_status_and_line():
    """As `python -m experiments.<name>`: exit 2 and the one line, never an abort while XLA winds down."""
    command = [sys.executable, "-m", "experiments.transfer_table", "--set", "nosuch=1"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False, cwd=ROOT)
    assert done.returncode == 2
    assert done.stderr == "transfer_table: --set nosuch: no such field; --help lists the fields\n"


def test_fields_an_experiment_does_not_use_are_hidden_and_refused(capsys):
    with pytest.raises(ConfigError, match=r"net\.growth: not a setting of this experiment"):
        configured(transfer_kth_config, ["--set", "net.growth=8"])
    parser = cli.build_parser("experiments.transfer_kth", transfer_kth_config, "doc")
    text = parser.format_help()
    assert "  priors = none  (str or none)" in text and "net.growth" not in text and "train.epochs" not in text
    assert "  net.conv = auto" in text  # a speed setting, the caller's


def test_help_lists_every_field_with_its_default_and_text():
    text = cli.build_parser("experiments.real_atc", real_atc_config, "doc").format_help()
    for field in ("net.growth = 8", "train.keep_last = 3", "train.augment = true", "fig4_n = 10000", "cliff = "):
        assert f"  {field}" in text, field
    assert "min_cell_count = 10  (int)" in text  # the experiment's own default, over the preset's
    assert "train_hours = 9-14  (str)" in text and "fit_on" not in text
    assert "filters each dense layer adds." in " ".join(text.split())


def test_an_experiments_own_defaults_hold_in_every_preset():
    for name, preset in real_atc_config.presets().items():
        assert preset.min_cell_count == real_atc_config.MIN_CELL_COUNT and preset.preset == name
    s, _ = configured(real_atc_config, ["--preset", "quick", "--set", "min_cell_count=3"])
    assert s.min_cell_count == 3


def test_settings_are_checked_however_they_are_built():
    s = settings.preset("quick")
    with pytest.raises(ConfigError, match="fit_on"):
        dataclasses.replace(s, fit_on="tomorrow")
    with pytest.raises(ConfigError, match="max_n"):
        dataclasses.replace(s, max_n=-5)
    with pytest.raises(ConfigError, match="preset"):
        dataclasses.replace(s, preset="fast")
    assert dataclasses.replace(s, resolutions=[1, 2]).resolutions == (1.0, 2.0)
    assert isinstance(ConfigError("x"), BffError) and isinstance(ConfigError("x"), ValueError)


def test_parse_value_reads_each_annotation():
    assert fields.parse_value("0.4, 0.8", tuple[float, ...], "r") == (0.4, 0.8)
    assert fields.parse_value("", tuple[float, ...], "r") == ()
    for text in ("0.4,,0.8", "0.4,", ",0.4"):
        with pytest.raises(ConfigError, match=f"r: an empty entry in {text!r}"):
            fields.parse_value(text, tuple[float, ...], "r")
    assert fields.parse_value("none", str | None, "d") is None and fields.parse_value("x", str | None, "d") == "x"
    assert fields.parse_value("fit", float | settings.Alpha, "a") == "fit"
    assert fields.parse_value("3", float | settings.Alpha, "a") == 3.0
    assert fields.parse_value("Off", bool, "p") is False
    with pytest.raises(ConfigError, match="cannot be set from the command line"):
        fields.parse_value("x", dict, "d")
    assert fields.show_type(tuple[int, ...]) == "int,..." and fields.show_value((1, 2)) == "1,2"


def test_run_dir_layout(tmp_path):
    run = rundir.RunDir(tmp_path)
    assert not run.has_trained_priors()
    with pytest.raises(ConfigError, match=r"settings\.json"):
        run.settings()
    run.write_settings(settings.preset("quick").to_dict())
    assert run.resolutions() == (0.4, 0.8, 1.0) and run.prior_dir(1.0) == tmp_path / "priors" / "1"
    assert run.prior_map_file("ATC-S", 0.4, " mall") == tmp_path / "prior_atcs_0.4_mall.npz"
    assert run.prior_map_file("KTH", 1.0, suffix="_arrows.png") == tmp_path / "prior_kth_1_arrows.png"
    assert "progress" not in run.settings()
    (tmp_path / "settings.json").write_text("{")
    with pytest.raises(ConfigError, match="not valid JSON"):
        run.settings()


def test_field_help_reads_the_attributes_section_of_the_class_and_its_bases():
    helps = fields.field_help(real_atc_config.Config)
    assert helps["chunk"] == "observations per curve step."
    assert helps["max_n"].startswith("the largest n of the curves (the whole dataset is added")
    assert helps["train_hours"].startswith("hours whose _train files train the priors")


def test_min_speed_reaches_the_environments(tmp_path):
    """The experiments read tracks with the readers' default speed filter, or the one min_speed sets."""
    from bff_jax import testing, write_curated_csv
    from bff_jax.io import datasets
    from experiments.common import pipeline

    data = testing.write_tiny_layout(tmp_path, people=20)
    day = datasets.atc_day_path(data, datasets.ATC_TRAIN_DAY)
    tracks = datasets.load_atc_day(data, datasets.ATC_TRAIN_DAY, min_speed=0)
    write_curated_csv(
        dataclasses.replace(tracks, velocity=np.where(np.arange(len(tracks)) < 5, 0.0, tracks.velocity)), day, "mm"
    )
    default, _ = configured(train_atc_config, ["--preset", "quick"])
    keep_all, _ = configured(train_atc_config, ["--preset", "quick", "--set", "min_speed=0"])
    assert default.min_speed == 0.1 and keep_all.min_speed == 0.0
    _, train_day = pipeline.load_atc(data, default)
    _, train_day0 = pipeline.load_atc(data, keep_all)
    assert train_day.n_slow == 5 and train_day0.n_slow == 0 and len(train_day0) == len(train_day) + 5
    assert len(pipeline.load_kth(data, keep_all).fit) >= len(pipeline.load_kth(data, default).fit)


def test_out_is_the_workdir_and_the_default_is_runs_name():
    parser = cli.build_parser("experiments.train_atc", train_atc_config, "doc")
    assert parser.parse_args(["--out", "x"]).workdir == "x" and parser.parse_args([]).workdir is None
    assert isinstance(parser, argparse.ArgumentParser)


def test_transfer_eth_refuses_to_score_the_scene_it_trains_on():
    from experiments.transfer_eth.config import presets

    with pytest.raises(ConfigError, match="both 'eth': scoring on the scene trained on is no transfer"):
        dataclasses.replace(presets()["test"], train_scene="eth", test_scene="eth")


def test_an_option_or_field_given_twice_and_odd_work_folders_are_refused(tmp_path, capsys):
    with pytest.raises(ConfigError, match="--no-progress and --set progress: give one"):
        configured(train_atc_config, ["--no-progress", "--set", "progress=true"])
    (tmp_path / "afile").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "gone")
    for argv, message in (
        (["--preset", "cpu", "--preset", "test"], "--preset: given twice"),
        (["--workdir", "A", "--out", "B"], "--workdir/--out: given twice"),
        (["--workdir", ""], "--workdir: an empty folder name"),
        (["--workdir", str(tmp_path / "afile")], "afile: is a file, not a folder"),
        (
            ["--workdir", str(tmp_path / "afile" / "sub")],
            f"sub: {tmp_path / 'afile'} on its way is a file, not a folder",
        ),
        (["--workdir", str(tmp_path / "dangling")], "dangling: a link to nothing"),
        (["--workdir", str(tmp_path / "dangling" / "sub")], "dangling on its way is a link to nothing"),
        (["--workdir", str(tmp_path / ("x" * 300))], "--workdir: a name of 300 bytes, more than the 255 allowed"),
    ):
        with pytest.raises(SystemExit) as stop:
            cli.main("train_atc", ["--set", f"data_dir={tmp_path}", *argv])
        assert stop.value.code == 2 and message in capsys.readouterr().err
    seed_table = cli.build_parser(
        "experiments.seed_table", importlib.import_module("experiments.seed_table.config"), "d"
    )
    assert "--no-progress" not in seed_table.format_help()  # it has no progress bars to turn off


@pytest.mark.parametrize("name", ["predict_atc", "predict_thor3"])
def test_prediction_experiments_refuse_a_negative_sampling_seed(name):
    module = importlib.import_module(f"experiments.{name}.config")
    with pytest.raises(ConfigError, match="seeds: sampling seeds are whole numbers >= 0"):
        configured(module, ["--preset", "test", "--set", "seeds=0,-1"])


def test_a_transfer_table_row_named_twice_or_with_an_empty_run_is_refused():
    from experiments.transfer_table.run import parse_rows

    assert parse_rows(("a=x+y", "b=z")) == {"a": ["x", "y"], "b": ["z"]}
    for rows, message in (
        (("a=pretrained:nope", "a=pretrained:sim-mall"), "the row 'a' is named twice"),
        (("x=+",), "rows: an empty run in 'x=\\+'"),
        (("x=a++b",), "rows: an empty run"),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_rows(rows)


def test_transfer_table_refuses_a_shared_folder_without_any_real_scene(tmp_path):
    from experiments.transfer_table.run import scenes

    for shared, message in ((tmp_path / "nowhere", "no such folder"), (tmp_path, "holds none of the real scenes")):
        with pytest.raises(ConfigError, match=f"shared: {shared}: {message}"):
            scenes(shared, None)


@pytest.mark.parametrize("name", ["predict_atc", "predict_thor3"])
@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("samples=0", "samples: at least 1"),
        ("alpha=-1", "alpha: must be a positive number"),
        ("beta=-1", "beta: a number >= 0"),
        ("beta_grid=-1", "beta_grid: one or more numbers >= 0"),
        ("radius=-1", "radius: must be a positive number"),
        ("sharpen_grid=", "sharpen_grid: one or more numbers in"),
        ("priors=pretrained:corpus,pretrained:nope", "priors: pretrained:nope: no such prior set"),
    ],
)
def test_prediction_settings_are_checked_before_any_work(name, assignment, message):
    module = importlib.import_module(f"experiments.{name}.config")
    with pytest.raises(ConfigError, match=message):
        configured(module, ["--preset", "test", "--set", assignment])


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("tune_on=hotel,nope", "tune_on: scene: unknown name 'nope'"),
        ("dt=0.1", "tune_on, dt: hotel is recorded at 2.5 Hz, not one row per dt = 0.1 s"),
    ],
)
def test_predict_thor3_checks_the_tuning_scenes_before_any_work(assignment, message):
    module = importlib.import_module("experiments.predict_thor3.config")
    with pytest.raises(ConfigError, match=message):
        configured(module, ["--preset", "test", "--set", assignment])


def test_predict_atc_without_the_shared_folder_says_which_setting(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main("predict_atc", ["--preset", "test", "--workdir", str(tmp_path / "run")])
    assert stop.value.code == 2 and not (tmp_path / "run").exists()
    assert capsys.readouterr().err == (
        "predict_atc: shared: the folder with atc-20121024/ is needed (e.g. --set shared=../shared/data)\n"
    )


def test_priors_trained_on_a_scene_scored_as_unseen_are_refused_and_the_default_chosen_among_the_others():
    from bff_jax import pretrained

    trained_on = rundir.run_dir("pretrained:general").seen_scenes()
    assert {"atc", "thor3", "eth", "hotel"} <= trained_on  # its data_source names them under "scenes"
    with pytest.raises(ConfigError, match="priors: pretrained:general was trained on thor3, which this run scores"):
        rundir.choose_priors("pretrained:general", latest_run=False, unseen=frozenset({"thor3"}))
    chosen, why = rundir.choose_priors(None, latest_run=False, unseen=frozenset({"eth", "hotel"}))
    assert not chosen.seen_scenes() & {"eth", "hotel"} and pretrained.PREFIX in why
    assert rundir.run_dir("pretrained:corpus").seen_scenes() == set()


def test_transfer_thor_refuses_a_cliff_map_of_another_place():
    from types import SimpleNamespace

    from bff_jax.cliff_maps import CliffMap
    from bff_jax.io.maps import OccupancyMap
    from experiments.transfer_thor.run import check_cliffs_of_room

    room = SimpleNamespace(occupancy=OccupancyMap.from_occupied(np.zeros((20, 20), bool), (0.0, 0.0), 0.5))
    component = [(0.0, 1.0, np.eye(2) * 0.1, 1.0)]
    here = CliffMap.from_components([component] * 2, [[1.0, 1.0], [9.0, 9.0]])
    elsewhere = CliffMap.from_components([component] * 3, [[1.0, 1.0], [90.0, 9.0], [9.0, -50.0]])
    check_cliffs_of_room({"here.csv": ("here.csv", here)}, room)
    with pytest.raises(ConfigError, match=r"cliff: far.csv: 33% of its locations lie on the room's map .* another"):
        check_cliffs_of_room({"far.csv": ("far.csv", elsewhere)}, room)


def test_a_run_terminated_from_the_shell_removes_the_file_it_was_writing(tmp_path):
    script = (
        "import os, signal\n"
        "from bff_jax._files import atomic_path\n"
        "from experiments.common.cli import as_program\n"
        "def main():\n"
        f"    with atomic_path({str(tmp_path / 'out.json')!r}) as tmp:\n"
        "        tmp.write_text('half')\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "as_program(main)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 128 + 15 and "terminated (signal 15); nothing half-written" in done.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("n=2", "n: at least 3 buildings"),
        ("people_scale=nan", r"people_scale: must lie in \(0, 1\]"),
        ("seed=-1", "seed"),
    ],
)
def test_make_corpus_settings_are_checked_without_its_extra(assignment, message):
    module = importlib.import_module("experiments.make_corpus.config")
    with pytest.raises(ConfigError, match=message):
        configured(module, ["--preset", "test", "--set", assignment])
