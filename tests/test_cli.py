"""Every `bff` command end to end on a small map and tracks, and its error paths."""

import csv
import dataclasses
import os
import shlex
import signal
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from bff_jax import DirichletMap, Grid, pretrained, testing
from bff_jax.cli import main as cli
from bff_jax.io import model_file
from bff_jax.io.model_file import load_model

pytestmark = pytest.mark.slow

PRIORS = pretrained.load("sim-mall").checkpoint(1.0)


def _printed(text: str, key: str) -> float:
    """The number bff printed after "key = "."""
    return float(text.split(f"{key} = ")[1].split()[0].rstrip(","))


def bff(command: str) -> int:
    """Run `bff <command>` (split like a shell line) and return its exit code."""
    return cli.main(shlex.split(command))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return testing.write_tiny_layout(tmp_path_factory.mktemp("cli"), people=60)


@pytest.fixture(scope="module")
def prior_file(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("prior") / "prior.npz"
    kth_map = data / "KTH_track/map.yaml"
    table = out.with_suffix(".csv")
    assert bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 1.0 --out {out} --png --csv {table}") == 0
    return out


def test_prior(prior_file):
    model = load_model(prior_file)
    assert model.kind == "prior" and model.probabilities.shape == (16, 20, 8) and model.k == 8
    np.testing.assert_allclose(model.probabilities.sum(-1), 1, atol=1e-5)
    assert model.provenance["checkpoint"].endswith(tuple("0123456789"))
    for name in ("prior.png", "prior_directions.png", "prior.csv"):
        assert (prior_file.parent / name).stat().st_size > 0
    with open(prior_file.with_suffix(".csv")) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["x", "y", "n", *(f"p{i}" for i in range(8))] and len(rows) == 16 * 20 + 1
    assert model.n_observations == 0 and float(model.dirichlet.alpha) == 5.0


@pytest.mark.parametrize("alpha_args", ["--alpha 5", "--fit-alpha"])
def test_update_evaluate_plot_export(data, prior_file, tmp_path, capsys, alpha_args):
    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    post = tmp_path / "post.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks} {alpha_args} --out {post} --png --map {kth_map}") == 0
    model = load_model(post)
    assert model.kind == "posterior" and model.cells.keys() == {"computed", "people"}
    np.testing.assert_array_equal(model.dirichlet.prior, load_model(prior_file).dirichlet.prior)
    assert model.provenance["updates"][-1]["alpha_fitted"] == ("counts" if alpha_args == "--fit-alpha" else False)
    assert (tmp_path / "post_uncertainty.png").stat().st_size > 0
    capsys.readouterr()
    assert bff(f"evaluate --model {post} --tracks {tracks}") == 0
    out = capsys.readouterr().out
    assert "average likelihood L =" in out and "| post.npz |" in out
    assert bff(f"plot {post} --map {kth_map} --out {tmp_path / 'f.png'}") == 0
    assert bff(f"export {post} --out {tmp_path / 'post.csv'}") == 0
    assert (tmp_path / "f.png").stat().st_size > 0 and (tmp_path / "post.csv").read_text().startswith("x,y,n,p0")


def test_help_for_each_command(capsys):
    for command in ("prior", "update", "evaluate", "plot", "export", "pretrained"):
        with pytest.raises(SystemExit) as err:
            bff(f"{command} --help")
        assert err.value.code == 0
        assert "usage: bff " + command in capsys.readouterr().out


def test_error_paths(data, prior_file, tmp_path, capsys):
    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    out, prior_out = tmp_path / "o.npz", tmp_path / "p.npz"
    assert bff(f"update --prior {tmp_path / 'none.npz'} --tracks {tracks} --out {out}") == 2
    assert "none.npz: no such file (a model file)" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("time,person_id,x\n1,2,3\n")
    assert bff(f"evaluate --model {prior_file} --tracks {tmp_path / 'bad.csv'}") == 2
    assert "lacks column" in capsys.readouterr().err
    far = tmp_path / "far.csv"
    far.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,500,500,1,0\n")
    assert bff(f"update --prior {prior_file} --tracks {far} --out {out}") == 2
    assert "none of its 1 observations" in capsys.readouterr().err
    assert bff(f"prior --map {tmp_path / 'no.yaml'} --checkpoint {PRIORS} --resolution 1 --out {prior_out}") == 2
    assert "no.yaml" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # 0.33 is not the 1 m/px the folder was trained at: a warning, then the error
        assert bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 0.33 --out {prior_out}") == 2
    assert "whole multiple" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bff(f"update --prior {prior_file} --tracks {tracks} --alpha -1 --out {out}")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert bff(f"export {tmp_path / 'junk.npz'} --out {tmp_path / 'j.csv'}") == 2
    assert "not a model file" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: a value of unknown pixels outside 0..1
        bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 1 --unknown nan --out {prior_out}")
    assert "--unknown: expected a number from 0 to 1" in capsys.readouterr().err
    for option, value, message in (
        ("--cell", "nan", "--cell: must be a positive number"),
        ("--resolution", "0", "--resolution: must be a positive number"),
        ("--origin", "nan,0", "--origin: expected two finite numbers"),
    ):
        resolution = "" if option == "--resolution" else "--resolution 1"  # an option given twice is refused
        with pytest.raises(SystemExit):
            bff(f"prior --map {kth_map} --checkpoint {PRIORS} {resolution} {option} {value} --out {prior_out}")
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bff(f"plot {prior_file} --box nan,0,1,1 --out {tmp_path / 'x.png'}")
    assert "--box: expected four finite numbers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bff(f"plot {prior_file} --box=-40,-20,-50,-25 --out {tmp_path / 'x.png'}")
    assert "--box: x_min,y_min,x_max,y_max: each minimum below its maximum" in capsys.readouterr().err
    for bad_model, content in (("empty.npz", b""), ("trunc.npz", prior_file.read_bytes()[:300])):
        (tmp_path / bad_model).write_bytes(content)
        assert bff(f"evaluate --model {tmp_path / bad_model} --tracks {tracks}") == 2
        assert f"{bad_model}: not a model file" in capsys.readouterr().err
    (tmp_path / "folder").mkdir()
    assert bff(f"export {prior_file} --out {tmp_path / 'folder'}") == 2
    assert "--out" in (err := capsys.readouterr().err) and "is a folder" in err
    assert bff(f"update --prior {prior_file} --tracks {tracks} --out {out} --png --map {tmp_path / 'no.yaml'}") == 2
    assert "no.yaml" in capsys.readouterr().err and not out.exists()  # the map is read before anything is written
    assert bff(f"evaluate --model {prior_file} --tracks {far}") == 2
    assert "none of its 1 observations lies on the model's grid" in capsys.readouterr().err
    assert not out.exists() and not prior_out.exists()


def _slow_export(prior_file, out) -> str:
    """A script running bff export that prints "writing" once its CSV is written, then waits 30 s."""
    return textwrap.dedent(f"""
        import time, numpy as np
        from bff_jax.cli import main as cli
        write = np.savetxt
        def slow(*args, **kwargs):
            write(*args, **kwargs)
            print("writing", flush=True)
            time.sleep(30)
        np.savetxt = slow
        raise SystemExit(cli.main(["export", {str(prior_file)!r}, "--out", {str(out)!r}]))
        """)


def test_sigterm_during_a_write_leaves_nothing_behind(prior_file, tmp_path):
    """bff export killed (SIGTERM) while it writes: no output and no temporary; a SIGKILL leftover goes next time."""
    out = tmp_path / "slow.csv"
    script = _slow_export(prior_file, out)
    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as proc:
        assert proc.stdout.readline().strip() == "writing"
        assert list(tmp_path.glob(".slow.csv.*.tmp"))  # the temporary exists while the write is under way
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    assert not out.exists() and not list(tmp_path.glob(".slow.csv.*.tmp"))
    (tmp_path / ".slow.csv.abc123.tmp").write_text("left by a killed process")
    assert bff(f"export {prior_file} --out {out}") == 0
    assert out.exists() and not list(tmp_path.glob(".slow.csv.*.tmp"))


def test_a_hangup_leaves_nothing_behind_and_a_link_is_no_lock(prior_file, tmp_path, monkeypatch, capsys):
    out = tmp_path / "slow.csv"
    script = _slow_export(prior_file, out)
    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as proc:
        assert proc.stdout.readline().strip() == "writing"
        proc.send_signal(signal.SIGHUP)  # a closed terminal: as a SIGTERM, not a half-finished set of outputs
        assert proc.wait(timeout=30) == 128 + signal.SIGHUP
    assert not out.exists() and not list(tmp_path.glob(".slow.csv.*"))
    victim = tmp_path / "victim.txt"
    victim.write_text("mine")
    (tmp_path / ".slow.csv.lock").symlink_to(victim)
    assert bff(f"export {prior_file} --out {out}") == 2
    assert "--out" in capsys.readouterr().err and victim.read_text() == "mine" and not out.exists()
    (tmp_path / ".slow.csv.lock").unlink()
    monkeypatch.setenv("MPLBACKEND", "bogus")  # figures are files: no backend of the user's is needed
    assert bff(f"plot {prior_file} --out {tmp_path / 'p.png'}") == 0


def test_a_signal_after_the_files_are_written_changes_nothing(prior_file, tmp_path):
    """Ctrl-C or SIGTERM just after "wrote": exit 0, the files whole, no traceback and no silent 130 or 143."""
    out = tmp_path / "done.csv"
    script = textwrap.dedent(f"""
        import os, signal, sys
        from bff_jax.cli import main as cli
        work = cli.main
        def main(*args, **kwargs):
            code = work(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)
            return code
        cli.main = main
        sys.argv = ["bff", "export", {str(prior_file)!r}, "--out", {str(out)!r}]
        cli.run()
        """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "" and f"wrote {out}" in done.stdout, done.stderr
    assert out.stat().st_size > 0 and not list(tmp_path.glob(".done.csv.*"))


def test_eval_tracks_that_are_the_tracks_are_refused_and_shared_rows_warned(data, prior_file, tmp_path, capsys):
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    os.link(tracks, tmp_path / "same.csv")
    command = f"curve --prior {prior_file} --tracks {tracks} --eval-tracks {tmp_path / 'same.csv'}"
    assert bff(f"{command} --out {tmp_path / 'c.png'}") == 2
    assert "is also --tracks; held-out scores need other people" in capsys.readouterr().err
    copy = tmp_path / "copy.csv"
    copy.write_bytes(tracks.read_bytes())
    assert bff(f"curve --prior {prior_file} --tracks {tracks} --eval-tracks {copy} --out {tmp_path / 'c.png'}") == 2
    assert "every row is a row of --tracks (a copy?)" in capsys.readouterr().err
    lines = tracks.read_text().splitlines(True)
    half = tmp_path / "half.csv"
    half.write_text("".join(lines[:1] + lines[1 : len(lines) // 2]))
    rest = tmp_path / "rest.csv"
    rest.write_text("".join(lines[:1] + lines[len(lines) // 3 :]))  # a sixth of its rows are also half.csv's
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"curve --prior {prior_file} --tracks {half} --eval-tracks {rest} --out {tmp_path / 'c.png'}") == 0
    assert (
        "rows are rows of --tracks (person, time and place): their scores are not held out" in capsys.readouterr().err
    )


def test_a_warning_to_a_stderr_whose_reader_has_gone_stops_nothing(data, prior_file, tmp_path):
    rows = (data / "KTH_track/kth_trajectory_data.csv").read_text().splitlines()
    tracks = tmp_path / "t.csv"
    tracks.write_text("\n".join([*rows, rows[-1]]) + "\n")  # a repeated row: one warning
    command = [sys.executable, "-m", "bff_jax", "update", "--prior", str(prior_file), "--tracks", str(tracks)]
    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first line
    done = subprocess.run([*command, "--out", str(tmp_path / "o.npz")], stderr=write, stdout=subprocess.DEVNULL)
    os.close(write)
    assert done.returncode == 0 and (tmp_path / "o.npz").is_file()


def test_cli_numbers_are_the_library_numbers(data, prior_file, tmp_path, capsys):
    """bff update's posterior and bff evaluate's L, checked against the library on the same inputs."""
    from bff_jax import average_likelihood, posterior, read_kth_csv, transition_counts

    tracks_file = data / "KTH_track/kth_trajectory_data.csv"
    prior = load_model(prior_file)
    tracks = read_kth_csv(tracks_file)
    counts = np.asarray(transition_counts(prior.grid, tracks.x, tracks.y, tracks.motion_angle))
    post = tmp_path / "post.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks_file} --alpha 3 --out {post}") == 0
    model = load_model(post)
    np.testing.assert_allclose(model.probabilities, posterior(prior.probabilities, counts, 3.0), atol=1e-6)
    np.testing.assert_array_equal(model.dirichlet.counts, counts)
    capsys.readouterr()
    assert bff(f"evaluate --model {post} --tracks {tracks_file}") == 0
    printed = _printed(capsys.readouterr().out, "average likelihood L")
    want = average_likelihood(model.probabilities, model.grid, tracks.x, tracks.y, tracks.motion_angle)
    assert printed == pytest.approx(want, abs=5e-5) and abs(want - 0.125) > 0.01
    assert bff(f"export {post} --out {tmp_path / 'post.csv'}") == 0
    table = np.loadtxt(tmp_path / "post.csv", delimiter=",", skiprows=1)
    cx, cy = model.grid.cell_centres()
    np.testing.assert_allclose(table[:, :2], np.column_stack([cx.ravel(), cy.ravel()]), atol=1e-3)
    np.testing.assert_array_equal(table[:, 2], counts.sum(-1).ravel())
    np.testing.assert_allclose(table[:, 3:], model.probabilities.reshape(-1, 8), atol=1e-6)


@pytest.fixture(scope="module")
def days(data, tmp_path_factory):
    """The KTH tracks as two "days" (first and second half) and as one file with both, curated CSV in m."""
    from bff_jax import read_kth_csv, write_curated_csv

    folder = tmp_path_factory.mktemp("days")
    tracks = read_kth_csv(data / "KTH_track/kth_trajectory_data.csv")
    half = len(tracks) // 2
    files = {name: folder / f"{name}.csv" for name in ("day1", "day2", "both")}
    for name, part in (("day1", tracks[:half]), ("day2", tracks[half:]), ("both", tracks)):
        write_curated_csv(part, files[name])
    return tracks, files


def test_sequential_updates_are_one_update(prior_file, days, tmp_path, capsys):
    """Day 1 then day 2 gives the map one update with both days gives: counts add up, alpha stays."""
    _, files = days
    p1, p2, p12 = tmp_path / "p1.npz", tmp_path / "p2.npz", tmp_path / "p12.npz"
    capsys.readouterr()
    assert bff(f"update --prior {prior_file} --tracks {files['day1']} --alpha 3 --out {p1}") == 0
    assert f"{prior_file}: a prior, alpha 5" in capsys.readouterr().out
    assert bff(f"update --prior {p1} --tracks {files['day2']} --out {p2}") == 0
    first = load_model(p1).n_observations
    out = capsys.readouterr().out
    assert f"a posterior with {first:,} observations already in, alpha 3" in out and f"kept from {p1}" in out
    assert bff(f"update --prior {prior_file} --tracks {files['both']} --alpha 3 --out {p12}") == 0
    two, one = load_model(p2), load_model(p12)
    assert 0 < first < two.n_observations == one.n_observations
    np.testing.assert_array_equal(two.dirichlet.counts, one.dirichlet.counts)
    np.testing.assert_allclose(two.probabilities, one.probabilities, atol=1e-6)
    assert len(two.provenance["updates"]) == 2 and len(one.provenance["updates"]) == 1
    capsys.readouterr()
    scores = []
    for model in (p2, p12):
        assert bff(f"evaluate --model {model} --tracks {files['both']}") == 0
        scores.append(capsys.readouterr().out.split("L = ")[1].split()[0])
    assert scores[0] == scores[1]


def test_fit_alpha_refits_on_all_counts(prior_file, days, tmp_path, capsys):
    from bff_jax.alpha import fit_alpha

    _, files = days
    p1, p2 = tmp_path / "p1.npz", tmp_path / "p2.npz"
    assert bff(f"update --prior {prior_file} --tracks {files['day1']} --fit-alpha --out {p1}") == 0
    capsys.readouterr()
    assert bff(f"update --prior {p1} --tracks {files['day2']} --fit-alpha --out {p2}") == 0
    model = load_model(p2)
    want = fit_alpha(model.dirichlet.prior, model.dirichlet.counts)
    assert float(model.dirichlet.alpha) == pytest.approx(want, rel=1e-5)
    assert float(load_model(p1).dirichlet.alpha) != pytest.approx(want, rel=1e-3)  # day 1 alone fits another
    assert f"refitted by empirical Bayes on all {model.n_observations:,} observations" in capsys.readouterr().out


def test_track_formats_and_units_give_the_same_counts(prior_file, days, tmp_path):
    """The same tracks as curated CSV in m, in mm (--length-unit), with degrees (--angle-unit) and in the ATC
    raw format (--format atc-raw, mm): the posterior's counts are the library's counts of the tracks in m."""
    from bff_jax import transition_counts, write_curated_csv

    tracks, files = days
    prior = load_model(prior_file)
    want = np.asarray(transition_counts(prior.grid, tracks.x, tracks.y, tracks.motion_angle))
    mm = tmp_path / "mm.csv"
    write_curated_csv(tracks, mm, length_unit="mm")
    raw = tmp_path / "raw.csv"
    rows = np.column_stack(
        [
            tracks.time,
            tracks.person_id,
            tracks.x * 1000,
            tracks.y * 1000,
            np.zeros(len(tracks)),
            tracks.velocity * 1000,
            tracks.motion_angle,
            np.zeros(len(tracks)),
        ]
    )
    np.savetxt(raw, rows, delimiter=",", fmt=["%.3f", "%d", "%.6f", "%.6f", "%.1f", "%.6f", "%.9f", "%.1f"])
    deg = tmp_path / "deg.csv"
    lines = files["both"].read_text().splitlines()
    column = lines[0].split(",").index("motion_angle")
    cells = [line.split(",") for line in lines[1:]]
    for c in cells:
        c[column] = repr(float(np.degrees(float(c[column]))))
    deg.write_text("\n".join([lines[0], *(",".join(c) for c in cells)]) + "\n")
    for i, options in enumerate(
        (
            f"--tracks {files['both']}",
            f"--tracks {mm} --length-unit mm",
            f"--tracks {raw} --format atc-raw",
            f"--tracks {deg} --angle-unit deg",
        )
    ):
        out = tmp_path / f"post{i}.npz"
        assert bff(f"update --prior {prior_file} {options} --out {out}") == 0, options
        np.testing.assert_array_equal(load_model(out).dirichlet.counts, want, err_msg=options)
    assert bff(f"update --prior {prior_file} --tracks {mm} --out {tmp_path / 'wrong.npz'}") == 2  # mm read as m


def test_a_negative_origin_needs_no_equals_sign(data, tmp_path):
    from bff_jax import read_ros_map

    kth = data / "KTH_track"
    ox, oy = read_ros_map(kth / "map.yaml").origin
    assert ox + 1 < 0 and oy + 1.5 < 0  # a pair of negative numbers, which argparse takes for an option
    out = tmp_path / "p.npz"
    command = f"prior --map {kth}/map.yaml --checkpoint {PRIORS} --resolution 1.0 --cell 4 --cells free --out {out}"
    assert bff(f"{command} --origin {ox + 1:g},{oy + 1.5:g}") == 0
    assert load_model(out).grid.origin == (ox + 1, oy + 1.5)


def test_prior_options_are_the_library_prior(data, prior_file, tmp_path):
    """--origin, --cell, --cells free and --unknown give what prior_map_from_checkpoint gives for them."""
    from bff_jax import OccupancyMap, read_ros_map, write_ros_map
    from bff_jax.prior.prior_maps import prior_map_from_checkpoint

    kth = read_ros_map(data / "KTH_track/map.yaml")
    values = kth.values.copy()
    values[: values.shape[0] // 2][values[: values.shape[0] // 2] == 100] = -1  # half the walls unknown
    kth_map = write_ros_map(OccupancyMap(values, kth.grid), tmp_path / "unknown.yaml")
    occupancy = read_ros_map(kth_map)
    assert (occupancy.values == -1).any()
    ox, oy = occupancy.origin
    out = tmp_path / "p.npz"
    command = f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 1.0 --out {out}"
    assert bff(f"{command} --origin={ox + 1.5},{oy + 2} --cell 2 --cells free --unknown 0.5") == 0
    model = load_model(out)
    _, x1, _, y1 = occupancy.grid.extent
    grid = Grid.covering(ox + 1.5, oy + 2, x1, y1, 2.0)
    want = prior_map_from_checkpoint(PRIORS, occupancy, grid, 1.0, cells="free", unknown=0.5)
    assert model.grid == grid and model.grid.origin == (ox + 1.5, oy + 2)
    np.testing.assert_allclose(model.dirichlet.prior, want.prior, atol=1e-6)
    np.testing.assert_array_equal(model.cells["computed"], want.computed)
    assert not want.computed.all() and want.computed.any()  # "free" skipped some cells and computed others
    default = prior_map_from_checkpoint(PRIORS, occupancy, grid, 1.0, cells="free")
    assert np.abs(default.prior - want.prior).max() > 1e-3  # --unknown made a difference


def test_outputs_are_checked_before_anything_is_written(data, prior_file, tmp_path, capsys):
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    out = tmp_path / "post.npz"
    with pytest.raises(SystemExit):  # a model file named as the CSV export: refused before anything runs
        bff(f"update --prior {prior_file} --tracks {tracks} --out {tmp_path / 'other.npz'} --csv {out}")
    assert f"{out}: the export is .csv; name it .csv" in capsys.readouterr().err
    for extra, message in (
        (f"--csv {tracks}", f"--csv {tracks}: is also --tracks"),
        ("--png", "--png " + str(tmp_path / "post.png") + ": is a folder"),
        (f"--csv {tmp_path / 'c.csv'}/", f"--csv {tmp_path / 'c.csv'}/: ends in /, a folder's name; name a file"),
    ):
        (tmp_path / "post.png").mkdir(exist_ok=True)
        assert bff(f"update --prior {prior_file} --tracks {tracks} --out {out} {extra}") == 2, extra
        assert message in capsys.readouterr().err, extra
        assert not out.exists()
    before = prior_file.read_bytes()
    in_place = tmp_path / "in_place.npz"
    in_place.write_bytes(before)
    assert bff(f"update --prior {in_place} --tracks {tracks} --out {in_place}") == 0  # read first, then replaced
    assert load_model(in_place).kind == "posterior" and prior_file.read_bytes() == before


def test_a_failure_after_the_first_write_removes_what_was_written(data, prior_file, tmp_path, monkeypatch, capsys):
    """The model is written, then a figure fails: the command exits 2 and leaves no output at all."""
    from bff_jax import plots

    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    save = plots.save_figure

    def fail_on_uncertainty(fig, path):
        if "uncertainty" in str(path):
            raise OSError(28, "No space left on device", str(path))
        return save(fig, path)

    monkeypatch.setattr(plots, "save_figure", fail_on_uncertainty)
    out = tmp_path / "post.npz"
    kept = tmp_path / "post.csv"
    kept.write_text("an older export the failing command never reached\n")
    assert bff(f"update --prior {prior_file} --tracks {tracks} --out {out} --png --map {kth_map} --csv {kept}") == 2
    assert "--png post_uncertainty.png: No space left on device" in capsys.readouterr().err.replace(f"{tmp_path}/", "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["post.csv"]  # post.npz and post.png removed
    assert kept.read_text().startswith("an older export")


def test_one_file_under_two_spellings_is_refused(data, prior_file, tmp_path, capsys):
    tracks = tmp_path / "t.csv"
    tracks.write_bytes((data / "KTH_track/kth_trajectory_data.csv").read_bytes())
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.csv").symlink_to(tracks)
    out = tmp_path / "post.npz"
    for csv_path, what in ((tmp_path / "sub/../t.csv", "--tracks"), (tmp_path / "link.csv", "--tracks")):
        assert bff(f"update --prior {prior_file} --tracks {tracks} --out {out} --csv {csv_path}") == 2
        assert f"is also {what}" in capsys.readouterr().err
    assert tracks.read_bytes() == (data / "KTH_track/kth_trajectory_data.csv").read_bytes() and not out.exists()


def test_a_failed_update_in_place_puts_the_input_back(data, prior_file, tmp_path, monkeypatch, capsys):
    """--out is the --prior (or an earlier result) and a later output fails: the file is what it was before."""
    from bff_jax import plots

    def broken(fig, path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(plots, "save_figure", broken)
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    model = tmp_path / "m.npz"
    model.write_bytes(prior_file.read_bytes())
    assert bff(f"update --prior {model} --tracks {tracks} --out {model} --png") == 2
    assert f"--png {tmp_path / 'm.png'}: No space left on device" in capsys.readouterr().err
    assert model.read_bytes() == prior_file.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # no backup, no temporary left


def test_outputs_that_cannot_be_made_are_named_before_any_work(data, prior_file, tmp_path, capsys):
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    (tmp_path / "file").write_text("a file, not a folder")
    long_name = "a" * 260 + ".csv"  # over the 255 a file name may have
    for option, target, message in (
        ("--out", tmp_path / "file/post.npz", "not a folder"),
        ("--csv", tmp_path / long_name, "a name of 264 bytes, more than the 255 a file or folder name may have"),
    ):
        extra = f"--out {tmp_path / 'p.npz'} --csv {target}" if option == "--csv" else f"--out {target}"
        assert bff(f"update --prior {prior_file} --tracks {tracks} {extra}") == 2
        err = capsys.readouterr().err
        assert f"{option} {target}: " in err and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_ctrl_c_is_one_line_and_exit_130(prior_file, tmp_path, monkeypatch, capsys):
    def interrupted(model, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(model_file, "export_csv", interrupted)
    assert bff(f"export {prior_file} --out {tmp_path / 'e.csv'}") == 130
    assert capsys.readouterr().err == "bff export: interrupted; nothing written\n"


def test_messages_for_tracks_off_the_grid_a_box_off_the_map_and_an_origin_past_it(data, prior_file, tmp_path, capsys):
    from bff_jax import read_kth_csv, write_curated_csv

    metres = tmp_path / "m.csv"
    write_curated_csv(read_kth_csv(data / "KTH_track/kth_trajectory_data.csv"), metres)
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # the reader warns (metres read as mm), then the command fails
        assert bff(f"evaluate --model {prior_file} --tracks {metres} --length-unit mm") == 2
    err = capsys.readouterr().err
    assert err.startswith("bff: warning: ") and "positions span only" in err
    assert "none of its" in err and "(tracks: x -0.05" in err and "another --length-unit (mm, cm)" in err
    assert bff(f"plot {prior_file} --box=100,100,110,110 --out {tmp_path / 'f.png'}") == 2
    assert "--box 100,100,110,110: lies outside the model's grid" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"plot {prior_file} --box=-1e6,-1e6,1e6,1e6 --out {tmp_path / 'f.png'}") == 0
    assert "the model's grid fills 0.0" in capsys.readouterr().err
    (tmp_path / "f.png").unlink()
    kth_map = data / "KTH_track/map.yaml"
    assert (
        bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 1 --origin=100,100 --out {tmp_path / 'p.npz'}")
        == 2
    )
    assert "from origin 100,100 with --cell 1: Grid.covering: the box from (100, 100)" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.csv"]


def test_the_console_script_prints_warnings_on_one_line(data, prior_file, tmp_path):
    from bff_jax import read_kth_csv, write_curated_csv

    metres = tmp_path / "m.csv"
    write_curated_csv(read_kth_csv(data / "KTH_track/kth_trajectory_data.csv"), metres)
    command = [sys.executable, "-m", "bff_jax", "evaluate", "--model", str(prior_file), "--tracks", str(metres)]
    command += ["--length-unit", "mm"]
    proc = subprocess.run(command, capture_output=True, text=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 2, proc.stderr
    assert lines[0].startswith("bff: warning: ") and "positions span" in lines[0]
    assert lines[1].startswith("bff evaluate: ") and "none of its" in lines[1]


def test_outputs_may_not_overwrite_the_prior_or_the_maps_image(data, prior_file, tmp_path, capsys):
    """Only --out may be the --prior (an update in place); no output may be the image a --map YAML names."""
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    model = tmp_path / "post.png"
    model.write_bytes(prior_file.read_bytes())
    assert bff(f"update --prior {model} --tracks {tracks} --out {tmp_path / 'post.npz'} --png") == 2
    assert "--png " + str(model) + ": is also --prior" in capsys.readouterr().err
    kth_map = data / "KTH_track/map.yaml"
    image = data / "KTH_track/map.pgm"
    before = image.read_bytes()
    with pytest.raises(SystemExit):  # a figure named as the map's image: refused before anything runs
        bff(f"plot {prior_file} --map {kth_map} --out {image}")
    assert f"{image}: the figure is .png; name it .png" in capsys.readouterr().err
    png_map = tmp_path / "png_map.yaml"
    png_map.write_text(kth_map.read_text().replace("map.pgm", str(tmp_path / "map.png")))
    (tmp_path / "map.png").write_bytes(b"")
    assert bff(f"plot {prior_file} --map {png_map} --out {tmp_path / 'map.png'}") == 2
    assert f"--out {tmp_path / 'map.png'}: is also the image of --map {png_map}" in capsys.readouterr().err
    assert image.read_bytes() == before and model.read_bytes() == prior_file.read_bytes()


def test_long_names_and_a_checkpoint_step_folder(data, prior_file, tmp_path, capsys):
    name = "b" * 250 + ".csv"  # legal (255 at most); its temporary is cut short to stay legal too
    assert bff(f"export {prior_file} --out {tmp_path / name}") == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    step = next(p for p in (PRIORS / "checkpoints").iterdir() if p.name.isdigit())
    kth_map = data / "KTH_track/map.yaml"
    assert bff(f"prior --map {kth_map} --checkpoint {step} --resolution 1 --out {tmp_path / 'p.npz'}") == 2
    assert f"is one checkpoint (epoch {step.name}) of a run; give the run folder" in capsys.readouterr().err


def test_alpha_zero_figures_say_where_the_uncertainty_is_undefined(data, prior_file, tmp_path, capsys):
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {tracks} --alpha 0 --out {tmp_path / 'p.npz'} --png") == 0
    err = capsys.readouterr().err
    assert "bff: warning: p_uncertainty.png: entropy or information gain undefined in" in err


def test_format_auto_and_min_speed(data, prior_file, tmp_path, capsys):
    """--format auto says what it found; headerless files give the curated file's counts; --min-speed filters."""
    from bff_jax import read_kth_csv

    tracks = read_kth_csv(data / "KTH_track/kth_trajectory_data.csv", min_speed=0)
    rows = np.column_stack([tracks.time, tracks.person_id, tracks.x, tracks.y, tracks.velocity, tracks.motion_angle])
    rows[:10, 4] = 0.0  # ten standing rows
    headerless = tmp_path / "h.csv"
    np.savetxt(headerless, rows, delimiter=",", fmt=["%.2f", "%d", "%.3f", "%.3f", "%.3f", "%.4f"])
    out = tmp_path / "p.npz"
    capsys.readouterr()
    assert bff(f"update --prior {prior_file} --tracks {headerless} --out {out}") == 0
    printed = capsys.readouterr().out
    assert "no header, 6 columns" in printed and "10 rows slower than --min-speed 0.1 m/s left out" in printed
    model = load_model(out)
    assert model.n_observations == len(tracks) - 10 and model.provenance["updates"][-1]["dropped_slow"] == 10
    assert bff(f"update --prior {prior_file} --tracks {headerless} --min-speed 0 --format headerless --out {out}") == 0
    assert load_model(out).n_observations == len(tracks)
    with pytest.raises(SystemExit):
        bff(f"update --prior {prior_file} --tracks {headerless} --min-speed -1 --out {out}")
    assert "--min-speed: must be a number of m/s from 0 to below 1000" in capsys.readouterr().err
    rows[:, 4] *= 1000  # a velocity column in mm/s beside positions in metres: nobody is left out as standing
    np.savetxt(headerless, rows, delimiter=",", fmt=["%.2f", "%d", "%.3f", "%.3f", "%.3f", "%.4f"])
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {headerless} --out {out}") == 0
        assert bff(f"evaluate --model {out} --tracks {headerless}") == 0
    err = capsys.readouterr().err
    assert err.count(f"{headerless}: its median speed is ") == 2 and "a velocity column in mm/s or cm/s?" in err, err
    rows[:, 4] /= 1000 * 1000  # m/s read as if in mm/s (a headerless file takes its velocity in --length-unit)
    np.savetxt(headerless, rows, delimiter=",", fmt=["%.2f", "%d", "%.3f", "%.3f", "%.9f", "%.4f"])
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"evaluate --model {out} --tracks {headerless} --min-speed 0") == 0
    assert "people standing, or m/s divided by --length-unit" in capsys.readouterr().err


def test_shipped_prior_sets_by_name(data, prior_file, tmp_path, capsys):
    """pretrained:sim-mall at a resolution is that resolution's folder; bff pretrained lists each set's scores."""
    import json

    kth_map = data / "KTH_track/map.yaml"
    out = tmp_path / "named.npz"
    assert bff(f"prior --map {kth_map} --checkpoint pretrained:sim-mall --resolution 1.0 --out {out}") == 0
    np.testing.assert_array_equal(load_model(out).dirichlet.prior, load_model(prior_file).dirichlet.prior)
    for checkpoint, resolution, message in (
        ("pretrained:sim-mall", "0.5", "pretrained:sim-mall: no network at 0.5 m/px; it has 0.4, 0.8, 1 m/px"),
        (
            "pretrained:nowhere",
            "1",
            "pretrained:nowhere: no such prior set; shipped: general, corpus, atc-real, sim-mall",
        ),
    ):
        assert bff(f"prior --map {kth_map} --checkpoint {checkpoint} --resolution {resolution} --out {out}") == 2
        assert message in capsys.readouterr().err
    assert bff(f"prior --map {kth_map} --checkpoint {PRIORS} --out {out}") == 2
    assert "--resolution is required with a checkpoint folder" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 0.8 --out {out}") == 0
    assert "bff: warning: --resolution 0.8 m/px, but" in capsys.readouterr().err
    assert bff("pretrained") == 0
    table = capsys.readouterr().out
    sim = pretrained.load("sim-mall")
    history = json.loads((sim.checkpoint(0.4) / "history.json").read_text())
    best = min(history, key=lambda h: h["val_loss"])
    assert sim.validation[0.4] == {"val_loss": best["val_loss"], "epoch": best["epoch"], "epochs": len(history)}
    mean = sim.mean_score()[0.4]
    assert (
        f"| pretrained:sim-mall | simulated scenes | cpu | 0.4 | {len(history)} | {best['val_loss']:.5f} (epoch "
        f"{best['epoch']}) |  | {mean:.1f} |" in table
    )
    assert "| pretrained:atc-real" in table and "real: ATC pedestrian tracking, hours 9-14 |" in table
    assert "atc-real: the ATC dataset is for research purposes only" in table
    for name in pretrained.names():
        for calibration in pretrained.load(name).calibration.values():
            assert f"uniform {calibration['temper']:.2f}" in table
            if "blend" in calibration:
                assert f"{calibration['blend']['network']} {calibration['blend']['share']:.2f} |" in table


def test_a_console_without_the_tables_letters_gets_escapes_not_a_traceback(monkeypatch):
    import io

    raw = io.BytesIO()
    ascii_console = io.TextIOWrapper(raw, encoding="ascii", write_through=True)
    monkeypatch.setattr(sys, "stdout", ascii_console)
    assert bff("pretrained") == 0  # the table names THÖR and alpha
    printed = raw.getvalue().decode("ascii")
    assert "TH\\xd6R" in printed and "| pretrained:atc-real" in printed


def test_a_backend_jax_cannot_start_and_warnings_raised_as_errors_are_one_line(
    prior_file, tmp_path, monkeypatch, capsys
):
    import jax

    def no_plugin():
        raise AssertionError  # what JAX raises for JAX_PLATFORMS=cuda without the CUDA plugin

    monkeypatch.setenv("JAX_PLATFORMS", "cuda")
    monkeypatch.setattr(jax, "devices", no_plugin)
    assert bff(f"export {prior_file} --out {tmp_path / 'x.csv'}") == 2
    assert capsys.readouterr().err == (
        "bff export: JAX_PLATFORMS=cuda: JAX cannot start it here (its plugin is not installed); unset it to use "
        "the CPU\n"
    )
    monkeypatch.undo()
    assert bff(f"plot {prior_file} --box=-1e6,-1e6,1e6,1e6 --out {tmp_path / 'x.png'}") == 2  # -W error: it raises
    err = capsys.readouterr().err
    assert err.startswith("bff plot: --box") and err.endswith("(UserWarning, raised as an error by -W error)\n")


def test_the_default_prior_set_is_the_manifests_fixed_one_or_the_best_scored(data, tmp_path, capsys):
    """Without --checkpoint (and --resolution), bff prior takes the manifest's fixed default, or where none is
    fixed the shipped set and resolution of the highest mean held-out log-score %."""
    fixed = pretrained.read_manifest()["default"]
    if fixed.get("fixed"):
        name, resolution, why = fixed["set"], float(fixed["resolution"]), fixed["why"]
    else:
        means = {(n, r): m for n in pretrained.names() for r, m in pretrained.load(n).mean_score().items()}
        (name, resolution), why = max(means, key=lambda key: means[key]), "highest mean held-out log-score %"
    prior_set, chosen, _ = pretrained.default()
    assert (prior_set.name, chosen) == (name, resolution)
    kth_map = data / "KTH_track/map.yaml"
    out, named = tmp_path / "default.npz", tmp_path / "named.npz"
    assert bff(f"prior --map {kth_map} --out {out}") == 0
    printed = capsys.readouterr().out
    assert f"--checkpoint: pretrained:{name} ({why}" in printed
    assert f"--resolution: {resolution:g} m/px" in printed
    assert bff(f"prior --map {kth_map} --checkpoint pretrained:{name} --resolution {resolution} --out {named}") == 0
    np.testing.assert_array_equal(load_model(out).dirichlet.prior, load_model(named).dirichlet.prior)
    assert load_model(out).provenance["input_resolution"] == resolution
    calibration = prior_set.calibration.get(resolution, {})
    provenance = load_model(out).provenance
    assert provenance.get("temper", 0.0) == calibration.get("temper", 0.0)
    if "blend" in calibration:  # the companion network ran too, and its share is recorded
        assert provenance["companion"]["share"] == calibration["blend"]["share"]


def test_fit_alpha_people_keeps_people_per_cell_and_gives_the_effective_posterior(prior_file, days, tmp_path, capsys):
    from bff_jax.alpha import fit_alpha
    from bff_jax.effective_counts import effective_counts, people_per_cell
    from bff_jax.posterior import posterior

    tracks, files = days
    p1, p2 = tmp_path / "p1.npz", tmp_path / "p2.npz"
    assert bff(f"update --prior {prior_file} --tracks {files['day1']} --out {p1}") == 0
    assert bff(f"update --prior {p1} --tracks {files['day2']} --fit-alpha-people --out {p2}") == 0
    model = load_model(p2)
    grid, d = model.grid, model.dirichlet
    half = len(tracks) // 2  # each update adds its own people (one walking across the split counts twice)
    people = sum(people_per_cell(grid, t.person_id, t.x, t.y) for t in (tracks[:half], tracks[half:]))
    np.testing.assert_array_equal(model.cells["people"], people)
    counts = np.asarray(d.counts)
    alpha = fit_alpha(d.prior, effective_counts(counts, people))
    n = counts.sum(-1)
    np.testing.assert_allclose(
        np.asarray(d.alpha), np.where(people > 0, alpha * n / np.maximum(people, 1), alpha), rtol=1e-5
    )
    want = posterior(d.prior, effective_counts(counts, people), alpha)
    np.testing.assert_allclose(model.probabilities, want, atol=1e-5)
    assert "fitted on effective counts" in capsys.readouterr().out
    old = tmp_path / "old.npz"  # a posterior written before people were kept
    from bff_jax.io.model_file import save_model

    save_model(old, d, grid, model.provenance, cells={"computed": model.cells["computed"]})
    assert bff(f"update --prior {old} --tracks {files['day2']} --fit-alpha-people --out {tmp_path / 'x.npz'}") == 2
    assert "no people per cell" in capsys.readouterr().err


def test_export_to_cliff_maps_and_evaluate_them_on_a_map_grid(data, prior_file, tmp_path, capsys):
    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    model = load_model(prior_file)
    scores = {}
    for to, name in (("cliff-xml", "m.xml"), ("cliff-csv", "m.csv")):
        out = tmp_path / name
        assert bff(f"export {prior_file} --to {to} --out {out} --speed 1.2") == 0
        capsys.readouterr()
        assert bff(f"evaluate --model {out} --map {kth_map} --tracks {tracks}") == 0
        text = capsys.readouterr().out
        assert f"| {name} |" in text and "nearest location per observation" in text
        scores[name] = _printed(text, "average likelihood L")
    capsys.readouterr()
    assert bff(f"evaluate --model {prior_file} --tracks {tracks}") == 0
    direct = _printed(capsys.readouterr().out, "average likelihood L")
    # Written with sigma pi/16 each bin keeps 95 % of its mass: read back, L moves by less than the leak.
    assert scores["m.xml"] == pytest.approx(scores["m.csv"], abs=1e-4)
    assert abs(scores["m.csv"] - direct) < 0.05 * direct
    from bff_jax.io.cliff import read_cliff

    cliff = read_cliff(tmp_path / "m.csv")
    assert cliff.n_locations == int((model.probabilities.sum(-1) > 0).sum()) and np.allclose(cliff.speed, 1.2)
    assert bff(f"export {prior_file} --to cliff-csv --out {tmp_path / 's.csv'} --tracks {tracks}") == 0
    speeds = read_cliff(tmp_path / "s.csv").speed
    assert speeds.min() > 0 and speeds.std() > 0  # the tracks' mean speeds, per cell and direction
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("bff_jax._system.available_bytes", lambda: 1e8)  # 0.01 m cells of the KTH map need ~0.2 GB
        assert bff(f"evaluate --model {tmp_path / 'm.csv'} --map {kth_map} --tracks {tracks} --cell 0.01") == 2
    assert f"cells of 0.01 m over --map {kth_map} would need about" in capsys.readouterr().err


def test_update_by_period_writes_a_model_per_hour_with_the_all_day_prior(
    data, prior_file, tmp_path, capsys, monkeypatch
):
    from bff_jax.io.tracks import read_curated_csv, write_curated_csv
    from bff_jax.periods import period_index

    tracks_file = data / "KTH_track/kth_trajectory_data.csv"
    tracks = read_curated_csv(tracks_file, "m")
    out = tmp_path / "day.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {out} --period 1min --utc-offset 1") == 0
    minutes = np.floor(np.mod(tracks.time + 3600, 86_400) / 60).astype(int)
    np.testing.assert_array_equal(minutes, period_index(tracks.time, 60, 3600))
    files = sorted(tmp_path.glob("day_*.npz"))
    assert [f.name for f in files] == [f"day_{m // 60:02d}{m % 60:02d}.npz" for m in sorted(set(minutes))]
    all_day = load_model(out)
    for f in files:
        m = int(f.stem[-4:-2]) * 60 + int(f.stem[-2:])
        period = load_model(f)
        assert period.n_observations == int((minutes == m).sum())  # every tiny track lies on the grid
        info = period.provenance["updates"][-1]["period"]
        assert info["alpha_t_fitted"] and info["alpha_t"] > 0
        assert 0 < period.cells["people"].sum() <= period.n_observations  # the period's own people per cell
        np.testing.assert_array_equal(period.cells["computed"], load_model(prior_file).cells["computed"])
        np.testing.assert_allclose(np.asarray(period.dirichlet.prior).sum(-1), 1, atol=1e-5)
    assert all_day.n_observations == len(tracks)
    (tmp_path / "day_2359.npz").write_bytes(b"from an earlier run")  # a period the tracks do not reach
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {out} --period 1min --utc-offset 1") == 0
    assert "bff: warning: --period: day_2359.npz beside --out are not of this update" in capsys.readouterr().err
    hour_args = "--period hour --period-alpha 7"
    assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {tmp_path / 'h.npz'} {hour_args}") == 0
    hourly = sorted(tmp_path.glob("h_*.npz"))
    assert hourly and all(len(f.stem) == 4 for f in hourly)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {out} --period hour") == 0
    err = capsys.readouterr().err
    assert all(f.name in err for f in files)  # the minute files of the first run are not this update's
    assert {load_model(f).provenance["updates"][-1]["period"]["alpha_t"] for f in hourly} == {7.0}
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {out}") == 0
    err = capsys.readouterr().err
    assert "beside it are of an earlier update with --period, not of this one" in err
    assert all(f.name in err for f in files)  # an update without --period leaves the period files stale too
    ms = tmp_path / "ms.csv"  # the same day with times in milliseconds: "hours" of 3.6 s
    write_curated_csv(dataclasses.replace(tracks, time=tracks.time * 1000), ms)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"update --prior {prior_file} --tracks {ms} --out {tmp_path / 'ms.npz'} --period hour") == 0
    assert f"--tracks {ms}: a person's rows are a median of " in capsys.readouterr().err
    monkeypatch.setattr("bff_jax._system.available_bytes", lambda: 1e6)
    assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {tmp_path / 'mm.npz'} --period 1min") == 2
    assert "--period 1min: 1,440 periods x " in capsys.readouterr().err and not list(tmp_path.glob("mm*.npz"))


@pytest.mark.parametrize(
    ("command", "message"),
    [
        ("evaluate --model {prior} --tracks {tracks} --map {map}", "--map: only for a CLiFF-map --model"),
        ("evaluate --model {tmp}/c.csv --tracks {tracks}", "a CLiFF-map needs --map"),
        ("export {prior} --out {tmp}/x.csv --speed 2", "--speed: only with --to cliff-xml"),
        ("export {prior} --to cliff-csv --out {tmp}/x.csv --speed 2 --tracks {tracks}", "give one"),
        ("export {prior} --to cliff-xml --out {tmp}/x.csv", "--to cliff-xml writes a .xml file"),
        ("evaluate --model {prior} --tracks {tracks} --cell 2", "--cell: only for a CLiFF-map --model"),
        ("evaluate --model {tmp}/none.xml --map {map} --tracks {tracks}", "none.xml: no such file"),
        (
            "update --prior {prior} --tracks {tracks} --out {tmp}/o.npz --utc-offset 9",
            "--utc-offset: only with --period",
        ),
        (
            "evaluate --model {tmp}/c.csv --map {map} --tracks {tracks}",  # its one location, (0, 0), is off the map
            "no cell centre has a CLiFF location within",
        ),
    ],
)
def test_cliff_options_are_refused_where_they_mean_nothing(data, prior_file, tmp_path, capsys, command, message):
    (tmp_path / "c.csv").write_text("0,0,1,1,0.1,0,0,0.1,1,1,1\n")
    line = command.format(
        prior=prior_file,
        tracks=data / "KTH_track/kth_trajectory_data.csv",
        map=data / "KTH_track/map.yaml",
        tmp=tmp_path,
    )
    assert bff(line) == 2
    assert message in capsys.readouterr().err


def test_period_must_divide_the_day(prior_file, tmp_path, capsys):
    with pytest.raises(SystemExit):
        bff(f"update --prior {prior_file} --tracks x.csv --out {tmp_path / 'o.npz'} --period 7min")
    assert "dividing the 1440 minutes" in capsys.readouterr().err


def test_a_bug_keeps_its_traceback_while_bad_input_is_one_line(prior_file, tmp_path, monkeypatch, capsys):
    """Only a BffError (or an OSError) is bad input; any other exception is a bug and propagates."""
    from bff_jax.cli import export
    from bff_jax.errors import FormatError

    def buggy(args):
        raise ValueError("a bug")

    monkeypatch.setattr(export, "run", buggy)
    with pytest.raises(ValueError, match="a bug"):
        cli.main(["export", str(prior_file), "--out", str(tmp_path / "x.csv")])

    def bad(args):
        raise FormatError("x.npz: not a model file")

    monkeypatch.setattr(export, "run", bad)
    assert cli.main(["export", str(prior_file), "--out", str(tmp_path / "x.csv")]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == "bff export: x.npz: not a model file"


def test_curve_matches_update_then_evaluate_for_each_pool_size(data, prior_file, tmp_path, capsys):
    """bff curve's held-out numbers, against bff update on the first n pool people and bff evaluate on the rest."""
    import json

    from bff_jax import read_kth_csv, write_curated_csv
    from bff_jax.heldout import bff_name, first_appearance_order, split_people

    tracks = read_kth_csv(data / "KTH_track/kth_trajectory_data.csv")
    both = tmp_path / "tracks.csv"
    write_curated_csv(tracks, both)
    out, record = tmp_path / "curve.png", tmp_path / "curve.json"
    command = f"curve --prior {prior_file} --tracks {both} --alpha 3 --people 0,2,7 --out {out} --json {record}"
    assert bff(command) == 0
    assert out.stat().st_size > 0 and "catches up" in capsys.readouterr().out
    curves = json.loads(record.read_text())
    pool = split_people(tracks.person_id, tracks.time)
    write_curated_csv(tracks[~pool], tmp_path / "eval.csv")
    order = first_appearance_order(tracks.person_id[pool], tracks.time[pool])
    name = bff_name("prior", 3.0)
    for t, n in enumerate((0, 2, 7)):
        model = prior_file
        if n:
            first = tracks[pool][np.isin(tracks.person_id[pool], order[:n])]
            write_curated_csv(first, tmp_path / f"first{n}.csv")
            model = tmp_path / f"post{n}.npz"
            assert (
                bff(f"update --prior {prior_file} --tracks {tmp_path / f'first{n}.csv'} --alpha 3 --out {model}") == 0
            )
        capsys.readouterr()
        assert bff(f"evaluate --model {model} --tracks {tmp_path / 'eval.csv'}") == 0
        text = capsys.readouterr().out
        assert curves["people"][t] == n
        assert curves["scores"][name]["log"][t] == pytest.approx(_printed(text, "log score"), abs=2e-4)
        assert curves["scores"][name]["L"][t] == pytest.approx(_printed(text, "average likelihood L"), abs=2e-4)
        assert curves["scores"][name]["brier"][t] == pytest.approx(_printed(text, "Brier loss"), abs=2e-4)


def test_curve_never_overwrites_its_prior(prior_file, data, tmp_path, capsys):
    import shutil

    prior = tmp_path / "prior.npz"
    shutil.copy(prior_file, prior)
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    with pytest.raises(SystemExit):
        bff(f"curve --prior {prior} --tracks {tracks} --out {prior}")  # not a .png: argparse refuses it
    with pytest.raises(SystemExit):  # a .npz is no curves file: argparse refuses it
        bff(f"curve --prior {prior} --tracks {tracks} --out {tmp_path / 'prior.png'} --json {prior}")
    assert "the curves file is .json" in capsys.readouterr().err
    named = tmp_path / "prior.json"  # a model file read by its content, whatever its name
    shutil.copy(prior_file, named)
    assert bff(f"curve --prior {named} --tracks {tracks} --out {tmp_path / 'c.png'} --json {named}") == 2
    assert "is also --prior" in capsys.readouterr().err
    assert load_model(prior).kind == "prior" and load_model(named).kind == "prior"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("--alpha magic", "--alpha magic: expected one of"),
        ("--people 5,2", "sizes must increase"),
        ("--eval-tracks {tracks} --split random", "only without --eval-tracks"),
        ("--eval-tracks {tracks}", "is also --tracks"),
        ("--alpha inf", "a fixed alpha must be a number in 0..1e+30"),
    ],
)
def test_curve_rejects_bad_options_by_name(data, prior_file, tmp_path, capsys, extra, message):
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    extra = extra.format(tracks=tracks)
    assert bff(f"curve --prior {prior_file} --tracks {tracks} --out {tmp_path / 'c.png'} {extra}") == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "c.png").exists()


def test_periods_of_a_posterior_start_from_its_counts(data, prior_file, tmp_path):
    from bff_jax.io.tracks import read_curated_csv
    from bff_jax.periods import period_counts, period_index

    tracks_file = data / "KTH_track/kth_trajectory_data.csv"
    post = tmp_path / "post.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks_file} --out {post} --alpha 3") == 0
    base = load_model(post)
    assert base.n_observations > 0
    out = tmp_path / "day.npz"
    assert bff(f"update --prior {post} --tracks {tracks_file} --out {out} --period 1min --period-alpha 7") == 0
    tracks = read_curated_csv(tracks_file, "m")
    index = period_index(tracks.time, 60, 0)
    minutes = np.unique(index)
    q = np.asarray(period_counts(base.grid, tracks.x, tracks.y, tracks.motion_angle, index, 1440, base.k), float)
    prior, counts = np.asarray(base.dirichlet.prior, float), np.asarray(base.dirichlet.counts, float)
    for m in minutes:
        others = counts + q.sum(0) - q[m]  # the file's counts and every other minute's
        want = (others + 3.0 * prior) / (others.sum(-1, keepdims=True) + 3.0)
        got = load_model(tmp_path / f"day_{m // 60:02d}{m % 60:02d}.npz")
        np.testing.assert_allclose(np.asarray(got.dirichlet.prior), want, atol=1e-5)
        np.testing.assert_array_equal(np.asarray(got.dirichlet.counts), q[m])


def test_every_option_says_its_default():
    import argparse

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    flags = (argparse._HelpAction, argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._StoreConstAction)
    silent = [
        f"bff {name} {action.option_strings[0]}"
        for name, parser in sub.choices.items()
        for action in parser._actions
        if action.option_strings and not action.required and not isinstance(action, flags)
        if not any(g.required and action in g._group_actions for g in parser._mutually_exclusive_groups)
        if "default" not in (action.help or "") and "needed for" not in (action.help or "")
    ]
    assert not silent, f"options whose help names no default: {silent}"


def test_people_per_cell_that_would_overflow_are_refused(data, prior_file, tmp_path, capsys):
    from bff_jax.io.model_file import save_model

    tracks = data / "KTH_track/kth_trajectory_data.csv"
    post = tmp_path / "post.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks} --out {post}") == 0
    model = load_model(post)
    full = np.full(model.grid.shape, np.iinfo(np.int32).max, np.int64)
    cells = dict(model.cells) | {"people": full}
    counts = np.zeros((*model.grid.shape, model.k), np.int32)
    counts[..., 0] = np.iinfo(np.int32).max  # as many observations as people: a cell's total at its limit
    dirichlet = DirichletMap.create(model.dirichlet.prior, model.dirichlet.alpha, counts)
    save_model(post, dirichlet, model.grid, model.provenance, cells=cells)
    assert bff(f"update --prior {post} --tracks {tracks} --out {tmp_path / 'again.npz'}") == 2
    assert "beyond the int32 range (2,147,483,647)" in capsys.readouterr().err  # the counts pass it first
    assert not (tmp_path / "again.npz").exists()


def test_a_sigterm_whose_exception_was_swallowed_still_ends_with_143(prior_file, tmp_path, monkeypatch, capsys):
    import contextlib
    import os
    import signal

    from bff_jax.cli import plot

    def swallowing(args):  # as a callback run from C would: the handler's SystemExit never reaches main
        with contextlib.suppress(SystemExit):
            os.kill(os.getpid(), signal.SIGTERM)
        return []

    monkeypatch.setattr(plot, "run", swallowing)
    before = signal.getsignal(signal.SIGTERM)
    assert bff(f"plot {prior_file} --out {tmp_path / 'p.png'}") == 128 + signal.SIGTERM
    assert "terminated; what it wrote is complete" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before  # the command's handler is gone again


def test_a_sigterm_is_said_once_wherever_it_lands(prior_file, tmp_path, monkeypatch, capsys):
    import os
    import signal

    from bff_jax.cli import plot

    def killed(args):  # the handler's exception on its way out of the command
        os.kill(os.getpid(), signal.SIGTERM)
        return []

    class Dying:
        def __del__(self):  # the handler's exception raised inside a finaliser: Python would print it as ignored
            os.kill(os.getpid(), signal.SIGTERM)

    def dying(args):
        Dying()
        return []

    monkeypatch.setattr(plot, "run", killed)
    assert bff(f"plot {prior_file} --out {tmp_path / 'p.png'}") == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip() == "bff plot: terminated; nothing written"
    monkeypatch.setattr(plot, "run", dying)
    assert bff(f"plot {prior_file} --out {tmp_path / 'p.png'}") == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip() == "bff plot: terminated; what it wrote is complete"


def test_a_full_disk_names_the_output_being_written(prior_file, tmp_path, monkeypatch, capsys):
    import errno

    from bff_jax.cli import plot

    def full(args):
        raise OSError(errno.ENOSPC, "No space left on device")  # as a write reports it: no file name

    monkeypatch.setattr(plot, "run", full)
    assert bff(f"plot {prior_file} --out {tmp_path / 'p.png'}") == 2
    err = capsys.readouterr().err
    assert f"bff plot: writing --out {tmp_path / 'p.png'}: No space left on device" in err


def test_second_adversarial_pass_inputs_end_in_one_line(data, prior_file, tmp_path, capsys):
    import subprocess
    import sys

    kth = data / "KTH_track"
    tracks = kth / "kth_trajectory_data.csv"
    cases = [
        (f"update --prior {prior_file} --tracks '' --out {tmp_path / 'a.npz'}", "--tracks: an empty value"),
        (f"update --prior {prior_file} --tracks {tracks} --out {tmp_path / 'a.csv'}", "a model file is written as"),
        (f"predict --cvm --tracks {tracks} --horizon 1e7 --out {tmp_path / 'p'}", "would need about"),
        (f"predict --cvm --tracks {tracks} --horizon 1e300 --dt 1e-300 --out {tmp_path / 'p'}", "steps, too many"),
        (f"predict --cvm --tracks {tracks} --out ''", "--out: an empty value"),
    ]
    for command, message in cases:
        assert bff(command) == 2, command
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (command, err)
    assert not list(tmp_path.iterdir())
    far = tmp_path / "far.yaml"
    image = kth / read_yaml_image(kth / "map.yaml")
    far.write_text(f"image: {image}\nresolution: 0.05\norigin: [5000.0, 5000.0, 0]\n")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"plot {prior_file} --map {far} --out {tmp_path / 'p.png'}") == 0
    assert "does not overlap the model's grid" in capsys.readouterr().err
    closed = subprocess.run(  # a reader that stops at once: the work is still done and written
        f"{sys.executable} -m bff_jax.cli.main update --prior {prior_file} --tracks {tracks} "
        f"--out {tmp_path / 'piped.npz'} --no-compile-cache | head -c 0",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert closed.stderr.strip() == "" and load_model(tmp_path / "piped.npz").n_observations > 0


def read_yaml_image(path):
    import yaml

    return yaml.safe_load(path.read_text())["image"]


def test_third_adversarial_pass_inputs_end_in_one_line(data, prior_file, tmp_path, capsys, monkeypatch):
    import subprocess
    import sys

    from PIL import Image

    kth = data / "KTH_track"
    tracks = kth / "kth_trajectory_data.csv"
    Image.fromarray(np.zeros((40, 40), np.uint8), "L").save(tmp_path / "black.pgm")
    black = tmp_path / "black.yaml"
    black.write_text("image: black.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    out = tmp_path / "o"
    cases = [
        (f"curve --prior '' --tracks {tracks} --out {out}.png", "--prior: an empty value"),
        (
            f"update --prior {prior_file} --tracks {tracks} --out {out}.npz --map {kth}/map.yaml",
            "--map: only with --png",
        ),
        (f"export {prior_file} --out {out}.xml", "--to csv writes a .csv file"),
        (f"export {prior_file} --out {out}.csv --length-unit mm", "--length-unit: only with --tracks"),
        (f"export {prior_file} --out {out}.csv --angle-unit rad", "--angle-unit: only with --tracks"),
        (f"update --prior {prior_file} --tracks {os.devnull} --out {out}.npz", "is a character device, not a track"),
        (f"prior --map {black} --cells free --checkpoint {PRIORS} --resolution 1.0 --out {out}.npz", "no cell of"),
        (
            f"prior --map {black} --origin=-500,-500 --checkpoint {PRIORS} --resolution 1.0 --out {out}.npz",
            "% of the grid's 254,016 cells lie off the map",
        ),
    ]
    for command, message in cases:
        assert bff(command) == 2, command
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (command, err)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"prior --map {black} --origin=-4,-4 --checkpoint {PRIORS} --resolution 1.0 --out {out}w.npz") == 0
    assert "75.0 % of the grid's 64 cells lie off the map" in capsys.readouterr().err
    monkeypatch.setattr("bff_jax._system.available_bytes", lambda: 1e5)
    for command in (f"export {prior_file} --to cliff-xml --out {out}.xml", f"plot {prior_file} --out {out}.png"):
        assert bff(command) == 2
        assert "would need about" in capsys.readouterr().err
    assert not list(tmp_path.glob("o.*"))
    from bff_jax.cli.plot import BYTES_PER_CELL
    from bff_jax.io.maps import read_ros_map

    kth_map = data / "KTH_track/map.yaml"
    cells, pixels = load_model(prior_file).grid.n_cells, read_ros_map(kth_map).values.size
    monkeypatch.setattr("bff_jax._system.available_bytes", lambda: 2 * (BYTES_PER_CELL * cells + pixels))
    assert bff(f"plot {prior_file} --map {kth_map} --out {out}.png") == 2  # the cells fit, the map beneath does not
    assert f"over the {pixels:,} pixels of {kth_map} would need about" in capsys.readouterr().err
    assert not list(tmp_path.glob("o.*"))
    monkeypatch.undo()
    closed = subprocess.run(  # stderr closed by the shell: the work is still done, and the exit code says how
        f"{sys.executable} -c 'from bff_jax.cli.main import run; run()' update --prior {prior_file} "
        f"--tracks {tracks} --out {out}.npz --no-compile-cache 2>&-",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert closed.returncode == 0 and load_model(f"{out}.npz").n_observations > 0
    failed = subprocess.run(
        f"{sys.executable} -c 'from bff_jax.cli.main import run; run()' update --prior {tmp_path}/none.npz "
        f"--tracks {tracks} --out {out}2.npz 2>&-",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert failed.returncode == 2


def test_fourth_adversarial_pass_inputs(data, prior_file, tmp_path, capsys):
    import dataclasses
    import gzip

    from bff_jax.io.model_file import save_model
    from bff_jax.io.tracks import read_curated_csv, write_curated_csv

    kth = data / "KTH_track"
    tracks = kth / "kth_trajectory_data.csv"
    model = load_model(prior_file)
    onehot = np.zeros_like(model.probabilities)
    onehot[..., 0] = 1
    sure = save_model(tmp_path / "sure.npz", DirichletMap.create(onehot, 5.0), model.grid, {})
    nan_alpha = np.full(model.grid.shape, 5.0)
    nan_alpha[0, 0] = np.nan
    bad_alpha = tmp_path / "nan_alpha.npz"
    np.savez(bad_alpha, **(dict(np.load(prior_file)) | {"alpha": nan_alpha}))
    fast = write_curated_csv(
        dataclasses.replace(t := read_curated_csv(tracks, "m"), velocity=np.full(len(t), 1e300)), tmp_path / "fast.csv"
    )
    (tmp_path / "twice.csv.gz").write_bytes(gzip.compress(gzip.compress(tracks.read_bytes())))
    out = tmp_path / "o"
    cases = [
        (f"update --prior {prior_file} --tracks {tracks} --tracks {tracks} --out {out}.npz", "--tracks: given twice"),
        (f"evaluate --model {prior_file} --tracks {tracks} --cell abc", "argument --cell: must be a positive number"),
        (f"plot {prior_file} --out {out}.png --bogus", "bff plot: error: unrecognized option --bogus"),
        (
            f"update --prior {prior_file} --tra {tracks} --out {out}.npz",
            "unrecognized option --tra (did you mean --tracks?)",
        ),
        (f"update --prior {prior_file} --tracks {tracks} --out {out}.npz --min-speed 0_5", "--min-speed"),
        (f"update --prior {bad_alpha} --tracks {tracks} --out {out}.npz", "alpha: must be finite, got 1 NaN"),
        (f"curve --prior {prior_file} --tracks {tracks} --out {out}.png --seed 7", "--seed: only with --split random"),
        (
            f"curve --prior {prior_file} --tracks {tracks} --out {out}.png --alpha 5 --alpha 5.0",
            "--alpha 5: given twice",
        ),
        (f"curve --prior {prior_file} --tracks {tracks} --out {out}.png --people 3,3", "sizes must increase"),
        (f"curve --prior {prior_file} --tracks {tracks} --out {out}.png --people 1_0", "expected whole numbers"),
        (f"curve --prior {prior_file} --tracks {tracks} --out {out}.png --json {out}.npz", "is .json"),
        (f"prior --map {kth}/map.yaml --out {out}.npz --csv {out}.npz", "the table is .csv"),
        (f"export {prior_file} --to cliff-csv --out {out}.csv --tracks {fast}", "velocities are m/s; another unit?"),
        (f"plot {prior_file} --out {out}.png --box=-40,-20,-39.9999,-19.9999", "holds no cell centre"),
        (f"update --prior {prior_file} --tracks {tmp_path}/twice.csv.gz --out {out}.npz", "gzip-compressed twice"),
        (f"evaluate --model {sure} --tracks {tracks} --missing skip", None),
    ]
    for command, message in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("always")  # fast.csv's speeds are also warned about as another unit's
            try:
                code = bff(command)
            except SystemExit as exit:  # argparse's errors end the parse
                code = exit.code
        err = "".join(line for line in capsys.readouterr().err.splitlines(True) if not line.startswith("bff: warning"))
        if message is None:
            assert code == 0, (command, err)
            continue
        assert code == 2 and message in err and err.count("\n") == 1, (command, err)
    assert not list(tmp_path.glob("o*"))
    assert bff(f"evaluate --model {sure} --tracks {tracks}") == 0  # probability 0: log score minus infinity
    text = capsys.readouterr().out
    assert "log score: minus infinity: the model gives" in text and "| -inf |" in text
    assert bff(f"update --prior {prior_file} --tracks {tracks} --out {out}.npz --alpha 1e30") == 0
    assert float(load_model(f"{out}.npz").dirichlet.alpha) == np.float32(1e30)
    typo = tmp_path / "typo.yaml"
    typo.write_text(
        f"image: {kth / read_yaml_image(kth / 'map.yaml')}\nresolution: 1.0\norigin: [0, 0, 0]\nocupied_thresh: 0.9\n"
    )
    far = tmp_path / "far.yaml"
    far.write_text(f"image: {kth / read_yaml_image(kth / 'map.yaml')}\nresolution: 0.05\norigin: [5000.0, 5000.0, 0]\n")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"plot {prior_file} --map {typo} --out {tmp_path / 't.png'}") == 0
        assert "key 'ocupied_thresh' is not read (did you mean occupied_thresh?)" in capsys.readouterr().err
        assert bff(f"export {prior_file} --to cliff-csv --map {far} --out {tmp_path / 'far.csv'}") == 0
        assert "does not overlap the model's grid" in capsys.readouterr().err


def test_fifth_adversarial_pass_inputs(data, prior_file, tmp_path, capsys):
    from PIL import Image

    Image.fromarray(np.full((40, 40), 254, np.uint8), "L").save(tmp_path / "free.pgm")
    free = tmp_path / "free.yaml"
    free.write_text("image: free.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    tracks = data / "KTH_track/kth_trajectory_data.csv"
    cases = [
        (
            f"update --pri {prior_file} --tracks {tracks} --out {tmp_path}/o.npz",
            "unrecognized option --pri (did you mean",
        ),
        (
            f"export {prior_file} --to cliff-csv --speed 0 --out {tmp_path}/o.csv",
            "argument --speed: must be a positive",
        ),
        (
            f"prior --map {free} --cell 1000 --checkpoint {PRIORS} --resolution 1.0 --out {tmp_path}/o.npz",
            "the cells are larger than the map",
        ),
    ]
    for command, message in cases:
        try:
            code = bff(command)
        except SystemExit as exit:
            code = exit.code
        err = capsys.readouterr().err
        assert code == 2 and message in err and err.count("\n") == 1, (command, err)
    assert not list(tmp_path.glob("o.*"))


def test_number_options_read_minus_zero_as_zero():
    from bff_jax.cli import options

    value = options.non_negative("-0")
    assert value == 0.0 and str(value) == "0.0"  # printed as 0, not -0


def test_evaluate_leaves_cells_the_network_skipped_to_the_missing_policy(tmp_path, capsys):
    from bff_jax import Tracks
    from bff_jax.io.model_file import save_model
    from bff_jax.io.tracks import write_curated_csv

    grid = Grid((0.0, 0.0), 1.0, (1, 2))
    prior = np.array([[[0.5, 0.5 / 7, *[0.5 / 7] * 6], [1 / 8] * 8]], np.float32)
    computed = np.array([[True, False]])  # cell (0, 1) was left uniform, no network ran there
    model = save_model(tmp_path / "m.npz", DirichletMap.create(prior), grid, {}, cells={"computed": computed})
    x = np.array([0.5] * 4 + [1.5] * 6)
    tracks = Tracks(
        time=np.arange(10.0),
        person_id=np.arange(10),
        x=x,
        y=np.full(10, 0.5),
        velocity=np.ones(10),
        motion_angle=np.zeros(10),
    )
    write_curated_csv(tracks, tmp_path / "t.csv")
    assert bff(f"evaluate --model {model} --tracks {tmp_path / 't.csv'} --missing skip") == 0
    out = capsys.readouterr().out
    assert "average likelihood L = 0.5000" in out and "6 in cells without a model; missing=skip" in out
    assert "| m.npz | 0.5000 | 42.9 |" in out  # uniform and the upper bound on the same 4 observations
    assert "| upper bound (FF of these tracks, in-sample) | 1.0000 |" in out
    write_curated_csv(dataclasses.replace(tracks, x=np.where(np.arange(10) == 0, 9.5, x)), tmp_path / "off.csv")
    assert bff(f"evaluate --model {model} --tracks {tmp_path / 'off.csv'} --missing zero") == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| uniform |")]
    assert rows and rows[0].split(" | ")[4] == "n/a"  # an observation off the grid: log scores of -inf, no range
    argv = f"curve --prior {model} --tracks {tmp_path / 't.csv'} --people 0,2 --alpha 5 --out {tmp_path / 'c.png'}"
    assert bff(f"{argv} --missing skip") == 2
    assert "--prior m's network skipped 1 cells (--cells free)" in capsys.readouterr().err
