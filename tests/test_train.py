import json
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from bff_jax import train
from bff_jax.nets import tiny_config

NET = tiny_config()
CONFIG = train.TrainConfig(epochs=4, batch_size=8, eval_batch=16, keep_last=3)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    windows = (rng.random((40, 16, 16, 1)) < 0.3).astype(np.float32)
    targets = rng.dirichlet(np.ones(8), 40).astype(np.float32)
    return windows, targets


@pytest.fixture(scope="module")
def straight(data, tmp_path_factory):
    run = tmp_path_factory.mktemp("straight")
    return train.fit(NET, CONFIG, data, data, run, progress=False)


def leaves_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def test_one_step_changes_state(data):
    state = train.create_state(NET, CONFIG)
    before = jax.device_get(state)
    step = train.jitted_train_step(NET, CONFIG)
    new, metrics = step(state, data[0][:8], data[1][:8])
    assert int(new.step) == 1 and np.isfinite(float(metrics["loss"]))
    assert not leaves_equal(before.batch_stats, new.batch_stats)
    assert not leaves_equal(before.params, new.params)
    assert all(np.all(np.isfinite(x)) for x in jax.tree_util.tree_leaves(new.params))


def test_fit_outputs(straight):
    assert [h["epoch"] for h in straight.history] == [1, 2, 3, 4]
    assert int(straight.state.step) == 4 * 5
    run = straight.run_dir
    assert json.loads((run / "history.json").read_text()) == straight.history
    assert (run / "history.csv").read_text().startswith("epoch,train_loss,val_loss,step")
    assert (run / "loss.png").stat().st_size > 0
    assert sorted(p.name for p in (run / "checkpoints" / "last").iterdir() if p.name.isdigit()) == ["2", "3", "4"]
    best = [p.name for p in (run / "checkpoints" / "best").iterdir() if p.name.isdigit()]
    assert best == [str(straight.best_epoch)]


def test_fit_is_deterministic_and_resume_is_bitwise(data, straight, tmp_path):
    first = train.fit(NET, CONFIG, data, data, tmp_path, progress=False, stop_after_epochs=2)
    assert len(first.history) == 2
    resumed = train.fit(NET, CONFIG, data, data, tmp_path, progress=False)
    assert resumed.history == straight.history
    assert leaves_equal(jax.device_get(resumed.state), jax.device_get(straight.state))


def test_load_variables_and_config_mismatch(straight):
    net, variables, meta = train.load_variables(straight.run_dir)
    assert net == NET and meta["epoch"] == straight.best_epoch
    assert set(variables) == {"params", "batch_stats"}
    net, variables, meta = train.load_variables(straight.run_dir, which="last")
    assert meta["epoch"] == 4 and leaves_equal(variables["params"], jax.device_get(straight.state.params))
    with pytest.raises(ValueError, match="different network configuration.*growth=4 vs 6"):
        train.load_variables(straight.run_dir, net=tiny_config(growth=6))


def test_resume_refuses_other_network(data, straight):
    with pytest.raises(ValueError, match="different network configuration"):
        train.fit(tiny_config(first_filters=6), CONFIG, data, data, straight.run_dir, progress=False)


def test_bad_training_data(data, tmp_path):
    with pytest.raises(ValueError, match="train_data: windows must be"):
        train.fit(NET, CONFIG, (data[0][:, :8, :8], data[1]), None, tmp_path, progress=False)
    with pytest.raises(ValueError, match="targets must be"):
        train.fit(NET, CONFIG, (data[0], data[1][:, :4]), None, tmp_path, progress=False)
    with pytest.raises(ValueError, match="no checkpoint"):
        train.load_variables(tmp_path / "nothing")


def test_interrupted_save_is_never_listed(straight, tmp_path):
    """A process killed inside orbax's save, just before its final rename, leaves no valid checkpoint."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(straight.run_dir, run)
    script = textwrap.dedent(
        f"""
        import os, jax
        from bff_jax import train
        from bff_jax.nets import tiny_config
        net, variables, meta = train.load_variables({str(run)!r}, which="last")
        state = train.create_state(net, train.TrainConfig(**meta["train"]))
        ckpt = train.Checkpoints({str(run / "checkpoints")!r})
        os.rename = lambda *a, **k: os._exit(3)
        ckpt.save(5, state, meta | {{"epoch": 5}}, is_best=True)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    assert any("tmp" in p.name for p in (run / "checkpoints" / "last").iterdir())
    _, _, meta = train.load_variables(run, which="last")
    assert meta["epoch"] == 4
    ckpt = train.Checkpoints(run / "checkpoints")
    assert ckpt.latest_epoch() == 4
    ckpt.close()


def test_prior_map_from_checkpoint_records_its_source(straight):
    from bff_jax import Grid, OccupancyMap
    from bff_jax.prior_maps import prior_map_from_checkpoint

    occupancy = OccupancyMap.from_occupied(np.zeros((40, 40), bool), resolution=0.05)
    pm = prior_map_from_checkpoint(straight.run_dir, occupancy, Grid((0, 0), 1.0, (2, 2)), 0.1)
    assert pm.prior.shape == (2, 2, 8)
    assert pm.source["checkpoint"].endswith(f"best/{straight.best_epoch}") and pm.source["epoch"] == straight.best_epoch
    with pytest.raises(ValueError, match="different network configuration"):
        prior_map_from_checkpoint(straight.run_dir, occupancy, Grid((0, 0), 1.0, (2, 2)), 0.1, net=tiny_config(k=4))
