import json
import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.bench import config as bench_config
from benchmarks.bench import main as bench
from benchmarks.bench import network as bench_network
from benchmarks.bench import peer as bench_peer
from benchmarks.bench import report as bench_report


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    sets = ["sections=limits,core,ingest,stream,cli,predict", "n_eval=20000", "n_fit=20000", "stream_rows=60000"]
    sets += ["loop_subset=2000", "ingest_rows=5000", "bandwidth_bytes=8000000", "repeats=1", "predict_people=3"]
    bench.main(["--preset", "test", *[arg for s in sets for arg in ("--set", s)], "--workdir", str(out)])
    return out


@pytest.mark.slow
def test_writes_json_and_markdown(small_run):
    result = json.loads((small_run / "bench.json").read_text())
    assert result["config"]["sections"] == ["limits", "core", "ingest", "stream", "cli", "predict"]
    assert result["predict"]["people"] == 3 and sum("predict: 3 people" in r["step"] for r in result["steps"]) == 4
    assert result["machine"]["jax"] == jax.__version__ and result["machine"]["cpus"] >= 1
    assert {r["step"] for r in result["steps"]} and all(math.isfinite(r["steady_s"]) for r in result["steps"])
    assert set(result["limits"]) >= {"memory_bandwidth_GB_per_s", "matmul_GFLOP_per_s"}
    assert result["core"]["n_eval"] == 20000 and result["core"]["n_sizes"] == 11
    assert result["core"]["n_models"] == 5 and math.isfinite(result["core"]["speedup_vs_loop"])
    assert set(result["ingest"]) == {"plain", "gzip"}
    text = (small_run / "bench.md").read_text()
    assert "| step | first call or compile (s) | steady (s) | peak RSS (MB) |" in text
    assert "Stream: 60,000 rows" in text
    cli = result["cli"]
    assert not cli["help_loads_jax"] and cli["bff_help_s"] > 0 and cli["prior_warm_s"] > 0 and cli["prior_cold_s"] > 0
    assert len(cli["prior_runs"]["cold"]) == len(cli["prior_runs"]["warm"]) == 1


@pytest.mark.slow
def test_stream_counts_every_row_and_checks_memory(small_run):
    stream = json.loads((small_run / "bench.json").read_text())["stream"]
    assert stream["rows"] == 60000 and stream["bounded"]
    assert stream["rss_growth_mb"] <= stream["bound_mb"]


def test_stream_rows_must_be_a_multiple(tmp_path):
    with pytest.raises(ValueError, match="multiple of n_eval"):
        bench_config.Config(sections=("stream",), n_eval=20000, n_fit=20000, stream_rows=30000)


def test_unknown_section(tmp_path, capsys):
    with pytest.raises(SystemExit):
        bench.main(["--set", "sections=core,gpu", "--out", str(tmp_path)])
    assert "unknown ['gpu']" in capsys.readouterr().err


def test_profile_attributes_operations_to_layers():
    compiled = (
        jax.jit(jax.grad(lambda w, x: jnp.sum(jnp.tanh(x @ w)))).lower(jnp.ones((3, 2)), jnp.ones((4, 3))).compile()
    )
    assert bench_network._op_metadata(compiled.as_text())  # instruction names with their JAX call paths
    assert bench_network._layer_of(
        "jit(train_step)/transpose(jvp(FCDenseNet))/DenseBlock_3/DenseLayer_1/Conv_0/conv"
    ) == (
        "DenseBlock_3",
        "backward",
    )
    assert bench_network._layer_of("jit(train_step)/jvp(FCDenseNet)/TransitionDown_0/max") == (
        "TransitionDown_0",
        "forward",
    )
    assert bench_network._layer_of("jit(train_step)/adam/mul")[0] == "(optimizer, loss, augmentation)"


def test_peer_kernels_are_checked():
    with pytest.raises(ValueError, match="peer_kernels: unknown"):
        bench_config.Config(sections=("peer",), peer_kernels=("narrow", "cuda"))


def test_inference_is_timed_over_at_least_64_windows():
    assert [bench_network.inference_calls(b) for b in (1, 4, 16, 60, 64, 65, 256)] == [64, 16, 4, 2, 1, 1, 1]
    for bad in ({"infer_batch": 0}, {"repeats": 0}):
        with pytest.raises(ValueError, match="must be at least 1"):
            bench_config.Config(sections=("peer",), **bad)


def test_timed_inference_reports_seconds_per_call():
    from bff_jax.prior import nets

    net = nets.tiny_config()
    variables = nets.init_variables(net, jax.random.key(0))
    windows = jnp.zeros((32, net.window, net.window, 1), jnp.float32)
    compiled, _, per_call, _ = bench_network.timed_inference(net, variables, windows, True, repeats=1)
    assert compiled(variables, windows).shape == (32, net.k) and per_call > 0


def test_peer_interpreter_prefers_the_given_one(tmp_path, monkeypatch):
    assert bench_peer.peer_interpreter("/opt/python") == "/opt/python"
    monkeypatch.setattr(bench_peer, "PEER_VENV_PYTHON", tmp_path / "bin" / "python")  # no .venv-peer
    found = bench_peer.peer_interpreter("")
    assert found is None or found == sys.executable  # this interpreter only if it has torch
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "python").touch()
    assert bench_peer.peer_interpreter("") in (sys.executable, str(tmp_path / "bin" / "python"))


def test_peer_summary_says_when_torch_did_not_run():
    text = bench_report.peer_summary({"kernel": "narrow", "windows_per_s": 101.0, "torch": None})
    assert "101.0 windows/s" in text and "did not run" in text and "make peer-env" in text
    text = bench_report.peer_summary(
        {
            "kernel": "narrow",
            "windows_per_s": 101.0,
            "torch": {},
            "train_step_ratio": 1.25,
            "inference_ratio": 2.5,
            "train_step_ratio_default_allocator": 1.75,
        }
    )
    assert "= 1.25" in text and "= 2.50" in text and "JAX is 1.75" in text
    failed = bench_report.peer_summary(
        {"kernel": "narrow", "windows_per_s": 1.0, "torch": None, "peer_error": "boom\nx"}
    )
    assert "failed: boom" in failed


def test_the_pytorch_twin_has_the_networks_parameters():
    """benchmarks/peer_torch.py builds the same layers: the parameter counts of a tiny network agree."""
    python = bench_peer.peer_interpreter("")
    if python is None:
        pytest.skip("no interpreter with torch (make peer-env builds .venv-peer)")
    from bff_jax.prior import nets

    net = nets.tiny_config()
    peer = bench_peer.run_peer(python, net, batch=2, infer_batch=2, repeats=1, env=dict(os.environ))
    assert peer["parameters"] == nets.parameter_count(net)
    assert peer["train_step_s"] > 0 and peer["inference_windows_per_s"] > 0


def test_the_numpy_baseline_computes_what_the_library_computes():
    """The bench's plain NumPy curves give the library's numbers, so timing them side by side is fair."""
    from benchmarks.bench import numpy_curves
    from bff_jax import Grid, likelihood_curves
    from bff_jax.heldout import FF, FF_ONE, bff_name, heldout_curves

    rng = np.random.default_rng(1)
    grid = Grid((0.0, 0.0), 1.0, (4, 6))
    x, y, a = rng.uniform(-1, 7, 900), rng.uniform(-1, 5, 900), rng.uniform(-np.pi, np.pi, 900)
    priors = {"p": rng.dirichlet(np.ones(8), grid.shape)}
    sizes = np.array([0, 100, 300, 600])
    fit, ev = (x[:600], y[:600], a[:600]), (x, y, a)
    lib = likelihood_curves(grid, fit, ev, sizes, priors, alpha=5.0)
    plain = numpy_curves.likelihood_curves(grid, fit, ev, sizes, priors, 5.0)
    np.testing.assert_allclose(plain["FF"], lib.values["FF"], rtol=1e-5)
    np.testing.assert_allclose(plain["p"], lib.values["BFF(p)"], rtol=1e-5)
    person = np.arange(600) // 20
    held = heldout_curves(grid, (*fit, person, np.arange(600.0)), ev, sizes // 20, priors, alphas=(5.0,))
    plain_held = numpy_curves.heldout_scores(grid, fit, ev, sizes, priors, 5.0)
    for score in ("L", "log", "brier"):
        np.testing.assert_allclose(plain_held["p"][score], held.scores[bff_name("p", 5.0)][score], rtol=1e-5)
        np.testing.assert_allclose(plain_held["FF smoothed"][score], held.scores[FF_ONE][score], rtol=1e-5)
    np.testing.assert_allclose(plain_held["FF"]["L"], held.scores[FF]["L"], rtol=1e-5)
