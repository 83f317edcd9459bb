"""Experiment settings, their command line derived from the dataclasses, and run folders."""

import argparse
import dataclasses

import numpy as np
import pytest

from bff_jax.app import config, rundir
from bff_jax.app import settings as app_settings


def test_presets_and_overrides():
    name, why = app_settings.default_preset()
    assert name == "cpu" and "CPU" in why
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    args = parser.parse_args(
        [
            "--preset",
            "paper",
            "--epochs",
            "3",
            "--resolutions",
            "0.4,1",
            "--growth",
            "8",
            "--alpha",
            "2",
            "--down-layers",
            "2,2,2,2,2",
            "--upsampling",
            "transposed",
        ]
    )
    s, why = app_settings.settings_from_args(args)
    assert (s.train.epochs, s.resolutions, s.net.growth, s.alpha, s.train.batch_size) == (3, (0.4, 1.0), 8, 2.0, 32)
    assert s.net.down_layers == (2,) * 5 and s.net.upsampling == "transposed"
    assert s.net.first_filters == 48 and "command line" in why
    assert not s.train.centre_only and not s.data_parallel and s.train.augment
    s, _ = app_settings.settings_from_args(
        parser.parse_args(
            ["--quick", "--centre-only", "--data-parallel", "--no-augment", "--alpha", "fit", "--missing", "skip"]
        )
    )
    assert s.train.centre_only and s.data_parallel and not s.train.augment and s.preset == "quick"
    assert s.alpha == "fit" and s.missing == "skip" and s.net == app_settings.preset("quick").net
    assert app_settings.preset("paper").train.epochs == 120
    with pytest.raises(ValueError, match="unknown preset"):
        app_settings.preset("fast")


@pytest.mark.parametrize(
    "argv",
    [
        ["--upsampling", "bilinear"],
        ["--missing", "drop"],
        ["--alpha", "many"],
        ["--down-layers", "4,x"],
        ["--epochs", "2.5"],
    ],
)
def test_bad_options_are_refused_by_argparse(argv, capsys):
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(argv)
    assert argv[0] in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--alpha", "-1"], "alpha"),
        (["--chunk", "0"], "chunk"),
        (["--resolutions", "0.4,-1"], "resolutions"),
        (["--grid-resolution", "0"], "grid_resolution"),
        (["--epochs", "0"], "epochs"),
        (["--window", "30"], "window"),
        (["--dropout", "1.5"], "dropout"),
        (["--learning-rate", "0"], "learning_rate"),
        (["--min-speed", "-0.1"], "min_speed"),
    ],
)
def test_bad_values_are_refused_by_the_dataclasses(argv, message):
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    with pytest.raises(ValueError, match=message):
        app_settings.settings_from_args(parser.parse_args(argv))


def test_settings_are_checked_however_they_are_built():
    s = app_settings.preset("quick")
    with pytest.raises(ValueError, match="fit_on"):
        dataclasses.replace(s, fit_on="tomorrow")
    with pytest.raises(ValueError, match="max_n"):
        dataclasses.replace(s, max_n=-5)
    with pytest.raises(ValueError, match="preset"):
        dataclasses.replace(s, preset="fast")
    assert dataclasses.replace(s, resolutions=[1, 2]).resolutions == (1.0, 2.0)


def test_help_lists_every_setting(capsys):
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    text = capsys.readouterr().out
    for flag in ("--growth", "--down-layers", "--keep-last", "--no-augment", "--fig4-n", "--grid-resolution"):
        assert flag in text, flag
    assert "--growth GROWTH filters each dense layer adds. (paper: 12)" in " ".join(text.split())


def test_run_dir_layout(tmp_path):
    run = rundir.RunDir(tmp_path)
    assert not run.has_trained_priors()
    with pytest.raises(ValueError, match=r"settings\.json"):
        run.settings()
    run.write_settings(app_settings.preset("quick").to_dict())
    assert run.resolutions() == (0.4, 0.8, 1.0) and run.prior_dir(1.0) == tmp_path / "priors" / "1"
    assert run.prior_map_file("ATC-S", 0.4, " mall") == tmp_path / "prior_atcs_0.4_mall.npz"
    assert run.prior_map_file("KTH", 1.0, suffix="_arrows.png") == tmp_path / "prior_kth_1_arrows.png"
    assert not run.has_trained_priors()
    (tmp_path / "settings.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        run.settings()


def test_field_help_reads_the_attributes_section():
    helps = config.field_help(app_settings.Settings)
    assert helps["chunk"] == "observations per curve step."
    assert helps["max_n"].startswith("the largest n of the curves (the whole dataset is added")
    assert "net" in helps and "preset" in helps


def test_overrides_only_what_was_given():
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    args = parser.parse_args(["--chunk", "500"])
    assert config.overrides(args, app_settings.Settings) == {"chunk": 500}
    assert config.overrides(args, app_settings.NetConfig, "net.") == {}


def test_min_speed_reaches_the_environments(tmp_path):
    """The experiments read tracks with the readers' default speed filter, or the one --min-speed sets."""
    from bff_jax import testing, write_curated_csv
    from bff_jax.app import pipeline
    from bff_jax.io import datasets

    data = testing.write_tiny_layout(tmp_path, people=20)
    day = datasets.atc_day_path(data, datasets.ATC_TRAIN_DAY)
    tracks = datasets.load_atc_day(data, datasets.ATC_TRAIN_DAY, min_speed=0)
    write_curated_csv(
        dataclasses.replace(tracks, velocity=np.where(np.arange(len(tracks)) < 5, 0.0, tracks.velocity)), day, "mm"
    )
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser)
    default, _ = app_settings.settings_from_args(parser.parse_args(["--preset", "quick"]))
    keep_all, _ = app_settings.settings_from_args(parser.parse_args(["--preset", "quick", "--min-speed", "0"]))
    assert default.min_speed == 0.1 and keep_all.min_speed == 0.0
    _, train_day = pipeline.load_atc(data, default)
    _, train_day0 = pipeline.load_atc(data, keep_all)
    assert train_day.n_slow == 5 and train_day0.n_slow == 0 and len(train_day0) == len(train_day) + 5
    assert len(pipeline.load_kth(data, keep_all).fit) >= len(pipeline.load_kth(data, default).fit)


def test_an_experiments_own_defaults_beat_the_preset_and_show_in_the_help():
    parser = argparse.ArgumentParser()
    app_settings.add_arguments(parser, training=True, defaults={"min_cell_count": 10, "chunk": 100})
    _, settings, _ = app_settings.parse(parser, ["--preset", "quick"])
    assert settings.min_cell_count == 10 and settings.chunk == 100 and settings.preset == "quick"
    _, settings, _ = app_settings.parse(parser, ["--preset", "quick", "--min-cell-count", "3"])
    assert settings.min_cell_count == 3
    assert "(default here: 10; paper: 1)" in " ".join(parser.format_help().split())
    with pytest.raises(SystemExit):
        app_settings.parse(parser, ["--min-cell-count", "0"])
