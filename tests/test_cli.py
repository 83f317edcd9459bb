"""Every `bff` command end to end on a small map and tracks, and its error paths."""

import csv
import shlex
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bff_jax import Grid, testing
from bff_jax.app import cli, rundir
from bff_jax.io.model_file import load_model, save_model

pytestmark = pytest.mark.slow

PRIORS = rundir.pretrained().prior_dir(1.0)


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
    assert rows[0] == ["x", "y", *(f"p{i}" for i in range(8))] and len(rows) == 16 * 20 + 1


@pytest.mark.parametrize("alpha_args", ["--alpha 5", "--fit-alpha"])
def test_update_evaluate_plot_export(data, prior_file, tmp_path, capsys, alpha_args):
    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    post = tmp_path / "post.npz"
    assert bff(f"update --prior {prior_file} --tracks {tracks} {alpha_args} --out {post} --png --map {kth_map}") == 0
    model = load_model(post)
    assert model.kind == "posterior"
    assert set(model.arrays) >= {"prior", "counts", "alpha", "variance", "entropy", "information_gain"}
    assert model.provenance["alpha_fitted"] == (alpha_args == "--fit-alpha")
    assert (tmp_path / "post_uncertainty.png").stat().st_size > 0
    capsys.readouterr()
    assert bff(f"evaluate --model {post} --tracks {tracks}") == 0
    out = capsys.readouterr().out
    assert "average likelihood L =" in out and "| post.npz |" in out
    assert bff(f"plot {post} --map {kth_map} --out {tmp_path / 'f.png'}") == 0
    assert bff(f"export {post} --out {tmp_path / 'post.csv'}") == 0
    assert (tmp_path / "f.png").stat().st_size > 0 and (tmp_path / "post.csv").read_text().startswith("x,y,p0")


def test_help_for_each_command(capsys):
    for command in ("prior", "update", "evaluate", "plot", "export"):
        with pytest.raises(SystemExit) as err:
            bff(f"{command} --help")
        assert err.value.code == 0
        assert "usage: bff " + command in capsys.readouterr().out


def test_error_paths(data, prior_file, tmp_path, capsys):
    tracks, kth_map = data / "KTH_track/kth_trajectory_data.csv", data / "KTH_track/map.yaml"
    out, prior_out = tmp_path / "o.npz", tmp_path / "p.npz"
    assert bff(f"update --prior {tmp_path / 'none.npz'} --tracks {tracks} --out {out}") == 2
    assert "no such model file" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("time,person_id,x\n1,2,3\n")
    assert bff(f"evaluate --model {prior_file} --tracks {tmp_path / 'bad.csv'}") == 2
    assert "lacks column" in capsys.readouterr().err
    far = tmp_path / "far.csv"
    far.write_text("time,person_id,x,y,velocity,motion_angle\n0,1,500,500,1,0\n")
    assert bff(f"update --prior {prior_file} --tracks {far} --out {out}") == 2
    assert "none of its 1 observations" in capsys.readouterr().err
    assert bff(f"prior --map {tmp_path / 'no.yaml'} --checkpoint {PRIORS} --resolution 1 --out {prior_out}") == 2
    assert "no.yaml" in capsys.readouterr().err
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
        with pytest.raises(SystemExit):
            bff(f"prior --map {kth_map} --checkpoint {PRIORS} --resolution 1 {option} {value} --out {prior_out}")
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bff(f"plot {prior_file} --box nan,0,1,1 --out {tmp_path / 'x.png'}")
    assert "--box: expected four finite numbers" in capsys.readouterr().err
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


def test_model_file_round_trip(tmp_path):
    grid = Grid((1.0, 2.0), 0.5, (2, 3))
    p = np.full((2, 3, 8), 1 / 8)
    path = save_model(tmp_path / "m.npz", p, grid, "posterior", {"a": 1}, counts=np.ones((2, 3, 8)))
    m = load_model(path)
    assert m.grid == grid and m.provenance == {"a": 1} and m.arrays["counts"].shape == (2, 3, 8)
    with pytest.raises(ValueError, match="do not match grid"):
        save_model(tmp_path / "x.npz", p[:1], grid, "prior", {})
    inflated = save_model(tmp_path / "inflated.npz", p * 1.5, grid, "posterior", {})
    with pytest.raises(ValueError, match=r"inflated\.npz: 6 of 6 cells are neither all zero"):
        load_model(inflated)


def test_sigterm_during_a_write_leaves_nothing_behind(prior_file, tmp_path):
    """bff export killed (SIGTERM) while it writes: no output and no temporary; a SIGKILL leftover goes next time."""
    out = tmp_path / "slow.csv"
    script = textwrap.dedent(f"""
        import time, numpy as np
        from bff_jax.app import cli
        write = np.savetxt
        def slow(*args, **kwargs):
            write(*args, **kwargs)
            print("writing", flush=True)
            time.sleep(30)
        np.savetxt = slow
        cli.main(["export", {str(prior_file)!r}, "--out", {str(out)!r}])
        """)
    with subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True) as proc:
        assert proc.stdout.readline().strip() == "writing"
        assert list(tmp_path.glob(".slow.csv.*.tmp"))  # the temporary exists while the write is under way
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    assert not out.exists() and not list(tmp_path.glob(".slow.csv.*.tmp"))
    (tmp_path / ".slow.csv.abc123.tmp").write_text("left by a killed process")
    assert bff(f"export {prior_file} --out {out}") == 0
    assert out.exists() and not list(tmp_path.glob(".slow.csv.*.tmp"))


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
    np.testing.assert_array_equal(model.arrays["counts"], counts)
    capsys.readouterr()
    assert bff(f"evaluate --model {post} --tracks {tracks_file}") == 0
    printed = float(capsys.readouterr().out.split("average likelihood L = ")[1].split()[0])
    want = average_likelihood(model.probabilities, model.grid, tracks.x, tracks.y, tracks.motion_angle)
    assert printed == pytest.approx(want, abs=5e-5) and abs(want - 0.125) > 0.01
    assert bff(f"export {post} --out {tmp_path / 'post.csv'}") == 0
    table = np.loadtxt(tmp_path / "post.csv", delimiter=",", skiprows=1)
    cx, cy = model.grid.cell_centres()
    keep = model.probabilities.sum(-1) > 0
    np.testing.assert_allclose(table[:, :2], np.column_stack([cx[keep], cy[keep]]), atol=1e-3)
    np.testing.assert_allclose(table[:, 2:], model.probabilities[keep], atol=1e-6)
