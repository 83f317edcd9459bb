"""Writers interrupted half-way (an exception, as Ctrl-C or the CLI's SIGTERM handler raises) leave nothing behind."""

import numpy as np
import pytest
import yaml

from bff_jax import DirichletMap, Grid, OccupancyMap, read_ros_map, write_ros_map
from bff_jax.io import maps, model_file
from bff_jax.io.model_file import load_model, save_model
from bff_jax.prior.prior_maps import PriorMap

GRID = Grid((0.0, 0.0), 1.0, (2, 3))


class Interrupted(BaseException):
    """Raised by a patched writer after it wrote part of its file (BaseException, like KeyboardInterrupt)."""


def half_then_interrupt(write):
    """A writer that writes its file, truncates it to half and raises."""

    def patched(target, *args, **kwargs):
        write(target, *args, **kwargs)
        if hasattr(target, "truncate"):
            target.truncate(max(target.tell() // 2, 1))
        raise Interrupted

    return patched


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_model_file_interrupted(tmp_path, monkeypatch):
    dirichlet = DirichletMap.create(np.full((2, 3, 8), 1 / 8), 5.0, np.ones((2, 3, 8), np.int32))
    old = save_model(tmp_path / "m.npz", DirichletMap.create(np.full((2, 3, 8), 1 / 8)), GRID, {"old": True})
    monkeypatch.setattr(model_file.np, "savez_compressed", half_then_interrupt(np.savez_compressed))
    with pytest.raises(Interrupted):
        save_model(tmp_path / "m.npz", dirichlet, GRID, {"new": True})
    with pytest.raises(Interrupted):
        save_model(tmp_path / "fresh.npz", dirichlet, GRID, {})
    assert leftovers(tmp_path) == ["m.npz"]
    assert load_model(old).provenance == {"old": True}  # the earlier file is intact


def test_prior_map_interrupted(tmp_path, monkeypatch):
    pm = PriorMap(np.full((2, 3, 8), 1 / 8, np.float32), GRID, 0.4, 4, np.ones((2, 3), bool), {"checkpoint": "c"})
    monkeypatch.setattr(model_file.np, "savez_compressed", half_then_interrupt(np.savez_compressed))
    with pytest.raises(Interrupted):
        pm.save(tmp_path / "prior.npz")
    assert leftovers(tmp_path) == []


def test_ros_map_interrupted_leaves_neither_image_nor_yaml(tmp_path, monkeypatch):
    occupancy = OccupancyMap(np.zeros((4, 5), np.int8), Grid((0.0, 0.0), 0.1, (4, 5)))

    def interrupted_dump(*args, **kwargs):
        assert any(p.name.startswith(".map.pgm.") for p in tmp_path.iterdir())  # the image is written by now
        raise Interrupted

    original = yaml.safe_dump
    monkeypatch.setattr(maps.yaml, "safe_dump", interrupted_dump)
    with pytest.raises(Interrupted):
        write_ros_map(occupancy, tmp_path / "map.yaml")
    assert leftovers(tmp_path) == []
    monkeypatch.setattr(maps.yaml, "safe_dump", original)
    (tmp_path / ".map.pgm.abc.tmp").write_bytes(b"left by a killed process")
    write_ros_map(occupancy, tmp_path / "map.yaml")
    assert leftovers(tmp_path) == ["map.pgm", "map.yaml"]
    assert read_ros_map(tmp_path / "map.yaml").values.shape == (4, 5)


def test_a_killed_writers_temporary_goes_with_the_next_write(tmp_path):
    (tmp_path / ".m.npz.x1y2.tmp").write_bytes(b"\0" * 1000)
    (tmp_path / ".other.npz.x1y2.tmp").write_bytes(b"not ours")
    save_model(tmp_path / "m.npz", DirichletMap.create(np.full((2, 3, 8), 1 / 8)), GRID, {})
    assert leftovers(tmp_path) == [".other.npz.x1y2.tmp", "m.npz"]


def test_a_write_leaves_live_writers_temporaries_and_removes_dead_ones_and_their_backups(tmp_path):
    import os
    import subprocess
    import sys

    from bff_jax._files import atomic_path

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = tmp_path / f".m.txt.{int(gone.stdout)}.abc.tmp"  # a writer killed with SIGKILL
    live = tmp_path / f".m.txt.{os.getppid()}.def.tmp"  # a writer still running (our parent stands in for it)
    backup = tmp_path / f".m.txt.{int(gone.stdout)}.backup"  # the old file kept by an update in place, killed
    live_backup = tmp_path / f".m.txt.{os.getppid()}.backup"
    for path in (dead, live, backup, live_backup):
        path.write_text("left behind")
    with atomic_path(tmp_path / "m.txt") as tmp:
        tmp.write_text("new")
    assert (tmp_path / "m.txt").read_text() == "new" and live.exists() and live_backup.exists()
    assert not dead.exists() and not backup.exists()


def test_two_commands_writing_one_output_never_clobber_each_other(tmp_path):
    import os
    import subprocess
    import sys

    from bff_jax import testing
    from bff_jax._files import exclusive

    data = testing.write_tiny_layout(tmp_path, people=20)
    kth = data / "KTH_track"
    prior = tmp_path / "prior.npz"
    x0, x1, y0, y1 = read_ros_map(kth / "map.yaml").grid.extent
    grid = Grid.covering(x0, y0, x1, y1, 1.0)
    save_model(prior, DirichletMap.create(np.full((*grid.shape, 8), 1 / 8, np.float32)), grid, {})
    out = tmp_path / "post.npz"
    command = [sys.executable, "-m", "bff_jax.cli.main", "update", "--prior", str(prior), "--out", str(out)]
    command += ["--tracks", str(kth / "kth_trajectory_data.csv"), "--no-compile-cache"]
    env = os.environ | {"JAX_PLATFORMS": "cpu"}
    with exclusive(out):  # this process writes post.npz: another command must refuse, not wait or clobber
        held = subprocess.run(command, capture_output=True, text=True, env=env)
    assert held.returncode == 2 and f"another process (pid {os.getpid()}) is writing it" in held.stderr
    assert not out.exists()
    runs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for _ in "ab"]
    errors = [p.communicate()[1] for p in runs]
    results = [(p.returncode, err) for p, err in zip(runs, errors)]
    assert all(code == 0 or (code == 2 and "is writing it" in err) for code, err in results), results
    assert any(code == 0 for code, _ in results)
    assert load_model(out).n_observations > 0  # whole, whichever finished last
    assert not [name for name in leftovers(tmp_path) if name.startswith(".")]  # no temporary, backup or lock left


def test_a_write_never_replaces_a_link_a_pipe_or_a_folder(tmp_path):
    import os

    from bff_jax._files import atomic_path

    (tmp_path / "target.csv").write_text("kept")
    (tmp_path / "link.csv").symlink_to(tmp_path / "target.csv")
    os.mkfifo(tmp_path / "pipe.csv")
    (tmp_path / "folder.csv").mkdir()
    for name, kind in (("link.csv", "a link"), ("pipe.csv", r"a pipe \(FIFO\)"), ("folder.csv", "a folder")):
        with pytest.raises(ValueError, match=f"{name}: is {kind}"), atomic_path(tmp_path / name) as tmp:
            tmp.write_text("new")
    assert (tmp_path / "link.csv").is_symlink() and (tmp_path / "target.csv").read_text() == "kept"
    assert (tmp_path / "pipe.csv").is_fifo() and (tmp_path / "folder.csv").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.csv", "link.csv", "pipe.csv", "target.csv"]
