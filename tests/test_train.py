import dataclasses
import json
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from bff_jax import Grid, OccupancyMap
from bff_jax.prior import checkpoints, train
from bff_jax.prior.inference import load_variables
from bff_jax.prior.nets import tiny_config
from bff_jax.prior.prior_maps import prior_map_from_checkpoint

pytestmark = pytest.mark.slow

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
    """Same structure and bitwise the same leaves."""
    if jax.tree_util.tree_structure(a) != jax.tree_util.tree_structure(b):
        return False
    return all(
        np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    )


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
    kept = sorted(int(p.name) for p in (run / "checkpoints").iterdir() if p.name.isdigit())
    assert kept == sorted({2, 3, 4, straight.best_epoch})
    mgr = checkpoints.manager(run / "checkpoints", read_only=True)
    assert mgr.best_step() == straight.best_epoch and mgr.latest_step() == 4
    mgr.close()


def test_fit_is_deterministic_and_resume_is_bitwise(data, straight, tmp_path):
    first = train.fit(NET, CONFIG, data, data, tmp_path, progress=False, stop_after_epochs=2)
    assert len(first.history) == 2
    resumed = train.fit(NET, CONFIG, data, data, tmp_path, progress=False)
    assert resumed.history == straight.history
    assert leaves_equal(jax.device_get(resumed.state), jax.device_get(straight.state))


def test_load_variables_and_config_mismatch(straight):
    net, variables, meta = load_variables(straight.run_dir)
    assert net == NET and meta["epoch"] == straight.best_epoch
    assert set(variables) == {"params", "batch_stats"}
    net, variables, meta = load_variables(straight.run_dir, which="latest")
    assert meta["epoch"] == 4 and leaves_equal(variables["params"], jax.device_get(straight.state.params))
    with pytest.raises(ValueError, match=r"different network configuration.*growth=4 vs 6"):
        load_variables(straight.run_dir, net=tiny_config(growth=6))


def test_resume_refuses_other_network(data, straight):
    with pytest.raises(ValueError, match="different network configuration"):
        train.fit(tiny_config(first_filters=6), CONFIG, data, data, straight.run_dir, progress=False)


def test_resume_refuses_other_settings_and_names_them(data, straight, tmp_path):
    train.fit(NET, CONFIG, data, data, tmp_path, progress=False, stop_after_epochs=1)
    other = dataclasses.replace(CONFIG, learning_rate=0.01, seed=3)
    with pytest.raises(ValueError, match=r"learning_rate=0\.001 vs 0\.01, seed=0 vs 3"):
        train.fit(NET, other, data, data, tmp_path, progress=False)
    # Settings that do not change the result may differ on resume.
    lenient = dataclasses.replace(CONFIG, eval_batch=8, keep_last=2)
    resumed = train.fit(NET, lenient, data, data, tmp_path, progress=False)
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in straight.history]
    # Validation in batches of 8 rather than 16 rounds differently.
    np.testing.assert_allclose(
        [h["val_loss"] for h in resumed.history], [h["val_loss"] for h in straight.history], rtol=1e-5
    )


def test_a_run_resumes_with_another_conv_kernel(data, straight, tmp_path):
    """NetConfig.conv is a speed setting: half a run with XLA's convolutions, the rest with the narrow kernels."""
    xla, narrow = dataclasses.replace(NET, conv="xla"), dataclasses.replace(NET, conv="narrow")
    train.fit(xla, CONFIG, data, data, tmp_path, progress=False, stop_after_epochs=2)
    resumed = train.fit(narrow, CONFIG, data, data, tmp_path, progress=False)
    # The checkpoints saved "xla" (epochs 1-2) and "narrow"; loading for a network keeps that network's kernels.
    assert load_variables(tmp_path, narrow)[0].conv == "narrow"
    assert load_variables(tmp_path, xla)[0].conv == "xla"
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3, 4]
    for got, want in zip(resumed.history, straight.history, strict=True):
        assert got["train_loss"] == pytest.approx(want["train_loss"], rel=1e-3)
        assert got["val_loss"] == pytest.approx(want["val_loss"], rel=1e-3)


def test_bad_training_data(data, tmp_path):
    with pytest.raises(ValueError, match="train_data: windows must be"):
        train.fit(NET, CONFIG, (data[0][:, :8, :8], data[1]), None, tmp_path, progress=False)
    with pytest.raises(ValueError, match="targets must be"):
        train.fit(NET, CONFIG, (data[0], data[1][:, :4]), None, tmp_path, progress=False)
    with pytest.raises(ValueError, match="no such run or checkpoint folder"):
        load_variables(tmp_path / "nothing")


def test_interrupted_save_is_never_listed(straight, tmp_path):
    """A process killed inside orbax's save, just before its final rename, leaves no valid checkpoint."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(straight.run_dir, run)
    script = textwrap.dedent(
        f"""
        import os
        from bff_jax.prior import checkpoints, train
        from bff_jax.prior.nets import tiny_config
        net, config = tiny_config(), train.TrainConfig(**{CONFIG.__dict__!r})
        state = train.create_state(net, config)
        mgr = checkpoints.manager({str(run / "checkpoints")!r})
        os.rename = lambda *a, **k: os._exit(3)
        checkpoints.save(mgr, 5, state.variables, state.optimisation, {{"epoch": 5}}, 0.0)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    assert any("tmp" in p.name for p in (run / "checkpoints").iterdir())
    _, _, meta = load_variables(run, which="latest")
    assert meta["epoch"] == 4
    mgr = checkpoints.manager(run / "checkpoints")
    assert mgr.latest_step() == 4
    mgr.close()


def test_prior_map_from_checkpoint_records_its_source(straight):
    occupancy = OccupancyMap.from_occupied(np.zeros((40, 40), bool), resolution=0.05)
    pm = prior_map_from_checkpoint(straight.run_dir, occupancy, Grid((0, 0), 1.0, (2, 2)), 0.1)
    assert pm.prior.shape == (2, 2, 8)
    assert (
        pm.source["checkpoint"].endswith(f"checkpoints/{straight.best_epoch}")
        and pm.source["epoch"] == straight.best_epoch
    )
    with pytest.raises(ValueError, match="different network configuration"):
        prior_map_from_checkpoint(straight.run_dir, occupancy, Grid((0, 0), 1.0, (2, 2)), 0.1, net=tiny_config(k=4))


@pytest.fixture(scope="module")
def legacy_run(straight, tmp_path_factory):
    """A run folder in the layout before bff_jax 0.2: checkpoints/best/<epoch>/state holding the whole TrainState."""
    run = tmp_path_factory.mktemp("legacy")
    meta = {"epoch": 4, "net": NET.to_dict(), "train": CONFIG.__dict__, "history": straight.history}
    mgr = ocp.CheckpointManager(
        run / "checkpoints" / "best", options=ocp.CheckpointManagerOptions(enable_async_checkpointing=False)
    )
    mgr.save(4, args=ocp.args.Composite(state=ocp.args.StandardSave(straight.state), meta=ocp.args.JsonSave(meta)))
    mgr.wait_until_finished()
    mgr.close()
    return run


def test_legacy_runs_load_but_do_not_resume(legacy_run, straight, data):
    net, variables, meta = load_variables(legacy_run)
    assert net == NET and meta["epoch"] == 4 and meta["checkpoint"].endswith("best/4")
    assert leaves_equal(variables["params"], jax.device_get(straight.state.params))
    assert leaves_equal(load_variables(legacy_run / "checkpoints" / "best")[1], variables)
    for resume in (True, False):  # never new checkpoints beside the old ones
        with pytest.raises(checkpoints.LegacyLayoutError, match=r"made by bff_jax 0\.1"):
            train.fit(NET, CONFIG, data, data, legacy_run, progress=False, resume=resume)
    assert checkpoints.has_checkpoint(legacy_run) and not checkpoints.has_checkpoint(legacy_run / "nothing")


def test_convert_legacy_gives_the_same_network(legacy_run, straight, tmp_path):
    assert train.convert_legacy(legacy_run, tmp_path) == 4
    _, variables, meta = load_variables(tmp_path)
    assert meta["checkpoint"].endswith("checkpoints/4") and meta["history"] == straight.history
    assert leaves_equal(variables, jax.device_get(straight.state.variables))
    resumed = train.fit(
        NET,
        CONFIG,
        (np.zeros((8, 16, 16, 1), np.float32), np.full((8, 8), 1 / 8, np.float32)),
        None,
        tmp_path,
        progress=False,
    )
    assert leaves_equal(jax.device_get(resumed.state), jax.device_get(straight.state))  # 4 of 4 epochs: nothing to do


# TensorStore reads still pending when orbax gives up on a truncated file call back into orbax's closed
# event loop ("Event loop is closed", reported as unraisable); they are waited for and let through here.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_corrupted_or_foreign_checkpoints_are_named(straight, tmp_path):
    import gc
    import shutil
    import time

    run = tmp_path / "run"
    shutil.copytree(straight.run_dir, run)
    best = run / "checkpoints" / str(straight.best_epoch)
    meta_file = best / "meta" / "metadata"
    meta = json.loads(meta_file.read_text())
    meta["net"]["depth"] = 3
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=rf"checkpoints/{straight.best_epoch}: NetConfig: unknown fields \['depth'\]"):
        load_variables(run)
    meta_file.write_text("{not json")
    with pytest.raises(ValueError, match=rf"checkpoints/{straight.best_epoch}: cannot read the checkpoint"):
        load_variables(run)
    for data in (best / "variables").rglob("d/*"):
        data.write_bytes(data.read_bytes()[:20])
    latest = run / "checkpoints" / "4"
    for data in (latest / "variables").rglob("d/*"):
        data.write_bytes(data.read_bytes()[:20])
    with pytest.raises(ValueError, match=r"checkpoints/4: cannot read the checkpoint \(truncated or corrupted\?\)"):
        load_variables(run, which="latest")
    time.sleep(1.0)
    gc.collect()


def test_checkpoints_carry_a_digest_of_their_variables(straight, tmp_path):
    """Array data that decode to other numbers are caught by the digest saved with them; damaged metrics are not
    fatal (the checkpoint ranks last for "best")."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(straight.run_dir, run)
    best = run / "checkpoints" / str(straight.best_epoch)
    _, variables, meta = load_variables(run)
    assert meta[checkpoints.DIGEST] == checkpoints.variables_digest(variables)
    changed = jax.tree_util.tree_map(lambda a: a, variables)
    changed["params"]["Conv_0"]["kernel"] = np.asarray(changed["params"]["Conv_0"]["kernel"]) + 1e-6
    assert checkpoints.variables_digest(changed) != meta[checkpoints.DIGEST]
    meta_file = best / "meta" / "metadata"
    stored = json.loads(meta_file.read_text())
    meta_file.write_text(json.dumps(stored | {checkpoints.DIGEST: "0" * 64}))
    with pytest.raises(ValueError, match=rf"checkpoints/{straight.best_epoch}: the checkpoint's arrays do not match"):
        load_variables(run)
    meta_file.write_text(json.dumps(stored))
    (best / "metrics" / "metrics").write_text("{}")
    epochs = {int(p.name) for p in (run / "checkpoints").iterdir() if p.name.isdigit()}
    loaded = load_variables(run)[2]["epoch"]
    assert len(epochs) > 1 and loaded in epochs - {straight.best_epoch}  # the damaged one is no longer "best"


def test_a_damaged_checkpoint_gives_bff_prior_one_line_of_stderr(straight, tmp_path):
    """The console command (python -m bff_jax) on a checkpoint whose network does not fit its arrays: exit 2, one
    line, none of the tracebacks orbax's pending reads print as they fail."""
    import shutil

    from bff_jax import write_ros_map

    run = tmp_path / "run"
    shutil.copytree(straight.run_dir, run)
    meta_file = run / "checkpoints" / str(straight.best_epoch) / "meta" / "metadata"
    stored = json.loads(meta_file.read_text())
    stored["net"]["k"] = 4
    meta_file.write_text(json.dumps(stored))
    occupancy = OccupancyMap(np.zeros((40, 40), np.int8), Grid((0.0, 0.0), 0.05, (40, 40)))
    yaml_path = write_ros_map(occupancy, tmp_path / "map.yaml")
    out = tmp_path / "p.npz"
    command = [sys.executable, "-m", "bff_jax", "prior", "--map", str(yaml_path), "--checkpoint", str(run)]
    proc = subprocess.run([*command, "--resolution", "0.1", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bff prior: ") and "cannot read the checkpoint" in lines[0], lines
    assert not out.exists()


def test_weighted_fit_replays_after_a_restart_and_checks_the_weights(data, tmp_path):
    weights = np.r_[np.full(30, 1.0), np.full(10, 3.0)]
    whole = train.fit(NET, CONFIG, data, data, tmp_path / "whole", progress=False, weights=weights)
    train.fit(NET, CONFIG, data, data, tmp_path / "parts", progress=False, weights=weights, stop_after_epochs=1)
    parts = train.fit(NET, CONFIG, data, data, tmp_path / "parts", progress=False, weights=weights)
    assert parts.history == whole.history
    assert leaves_equal(jax.device_get(parts.state), jax.device_get(whole.state))
    for bad, match in ((np.ones(39), "40 finite"), (np.full(40, -1.0), "non-negative"), (np.zeros(40), "all zero")):
        with pytest.raises(ValueError, match=match):
            train.fit(NET, CONFIG, data, data, tmp_path / "bad", progress=False, weights=bad)


def test_centre_losses_match_loops():
    rng = np.random.default_rng(5)
    probs = rng.dirichlet(np.ones(8), 6).astype(np.float32)
    targets = rng.dirichlet(np.full(8, 0.3), 6).astype(np.float32)
    targets[0] = np.eye(8)[2]  # a target with zeros: 0 log 0 = 0
    mse = np.mean([np.mean((p - t) ** 2) for p, t in zip(probs, targets)])
    kl = np.mean([sum(ti * np.log(ti / pi) for ti, pi in zip(t, p) if ti > 0) for p, t in zip(probs, targets)])
    assert float(train.centre_loss(probs, targets, "mse")) == pytest.approx(mse, rel=1e-5)
    assert float(train.centre_loss(probs, targets, "kl")) == pytest.approx(kl, rel=1e-5)
    assert float(train.centre_loss(targets, targets, "kl")) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="loss must be one of"):
        train.TrainConfig(loss="l1")


def test_kl_training_learns_and_a_run_does_not_resume_under_another_loss(data, straight, tmp_path):
    kl = dataclasses.replace(CONFIG, loss="kl", epochs=2)
    result = train.fit(NET, kl, data, data, tmp_path, progress=False)
    assert all(np.isfinite(h["train_loss"]) for h in result.history)
    with pytest.raises(ValueError, match="loss='kl' vs 'mse'"):
        train.fit(NET, dataclasses.replace(CONFIG, epochs=3), data, data, tmp_path, progress=False)


def _loop_dm_loss(probs, counts, alpha):
    """Minus the mean over cells of the sequential log predictive of the cell's observations, per observation."""
    total = 0.0
    for p, q in zip(np.asarray(probs, np.float64), np.asarray(counts)):
        p = np.maximum(p, train.KL_FLOOR)
        p = p / p.sum()
        seen, logp = np.zeros(8), 0.0
        for b in np.repeat(np.arange(8), q.astype(int)):  # any order: the marginal is exchangeable
            logp += np.log((seen[b] + alpha * p[b]) / (seen.sum() + alpha))
            seen[b] += 1
        total += -logp / max(q.sum(), 1)
    return total / len(probs)


def test_dm_loss_is_the_mean_sequential_log_score_and_validates_on_counts():
    rng = np.random.default_rng(7)
    probs = rng.dirichlet(np.ones(8), 5).astype(np.float32)
    counts = rng.poisson(2.0, (5, 8)).astype(np.float32)
    counts[0] = 0
    counts[0, 3] = 4  # one direction only
    for alpha in (0.5, 5.0, 200.0):
        got = float(train.centre_loss(probs, counts, "dm", alpha))
        assert got == pytest.approx(_loop_dm_loss(probs, counts, alpha), rel=2e-5)
    assert train.validation_loss(probs, counts, "dm", 5.0) == pytest.approx(_loop_dm_loss(probs, counts, 5.0), rel=2e-5)
    # A large concentration: the prior's cross-entropy with the cell's directions.
    ce = np.mean([-(q * np.log(p)).sum() / q.sum() for p, q in zip(probs, counts)])
    assert float(train.centre_loss(probs, counts, "dm", 1e6)) == pytest.approx(ce, rel=1e-3)
    grads = jax.grad(lambda p: train.centre_loss(p, counts, "dm", 5.0))(probs)
    assert grads.shape == probs.shape and np.all(np.isfinite(grads))
    for bad in (0.0, -1.0, float("inf"), True, "5"):
        with pytest.raises(ValueError, match="concentration must be a positive number"):
            train.TrainConfig(concentration=bad)


def test_dm_training_learns_on_counts_and_resumes_only_with_its_concentration(data, tmp_path):
    counts = np.rint(data[1] * 6).astype(np.float32)
    dm = dataclasses.replace(CONFIG, loss="dm", epochs=2)
    result = train.fit(NET, dm, (data[0], counts), None, tmp_path, progress=False)
    assert all(np.isfinite(h["train_loss"]) and np.isfinite(h["val_loss"]) for h in result.history)
    with pytest.raises(ValueError, match="train_data: the dm loss takes counts"):
        train.fit(NET, dm, data, None, tmp_path / "distributions", progress=False)
    with pytest.raises(ValueError, match=r"concentration=5\.0 vs 1\.0"):
        train.fit(NET, dataclasses.replace(dm, concentration=1.0, epochs=3), (data[0], counts), None, tmp_path)


def test_a_warm_start_begins_at_the_given_network_and_a_checkpoint_wins(straight, data, tmp_path):
    variables = jax.device_get(straight.state.variables)

    def start(run, init):
        mgr = checkpoints.manager(run / "checkpoints")
        try:
            return train.restore_or_init(mgr, NET, CONFIG, run, True, init)
        finally:
            mgr.close()

    fresh, _ = start(tmp_path / "a", variables)
    assert leaves_equal(jax.device_get(fresh.params), variables["params"])
    assert int(fresh.step) == 0
    resumed, history = start(straight.run_dir, jax.device_get(train.create_state(NET, CONFIG).variables))
    assert len(history) == 4 and leaves_equal(jax.device_get(resumed.params), variables["params"])
    one = dataclasses.replace(CONFIG, epochs=1)
    init = jax.tree.map(jnp.array, variables)  # device arrays: two runs from them, though training donates
    first = train.fit(NET, one, data, None, tmp_path / "c", progress=False, init=init)
    second = train.fit(NET, one, data, None, tmp_path / "d", progress=False, init=init)
    assert leaves_equal(jax.device_get(first.state.params), jax.device_get(second.state.params))
    other = jax.device_get(train.create_state(tiny_config(first_filters=4), CONFIG).variables)
    with pytest.raises(ValueError, match="init: its params are not those of the network"):
        train.fit(NET, CONFIG, data, None, tmp_path / "b", progress=False, init=other)


def test_validation_uses_the_validation_pairs_given(data, tmp_path):
    windows, targets = data
    rng = np.random.default_rng(1)
    held = ((rng.random((24, 16, 16, 1)) < 0.5).astype(np.float32), rng.dirichlet(np.ones(8), 24).astype(np.float32))
    config = dataclasses.replace(CONFIG, epochs=1)
    result = train.fit(NET, config, data, held, tmp_path / "run", progress=False)
    predict = train.jitted_predict(NET)
    on_held = train.eval_model(predict, result.state.variables, *held, config.eval_batch, config)
    on_train = train.eval_model(predict, result.state.variables, windows, targets, config.eval_batch, config)
    assert result.history[-1]["val_loss"] == pytest.approx(on_held, rel=1e-5)
    assert abs(on_held - on_train) > 1e-4 * on_held  # the two sets score apart: validating on the wrong one shows
