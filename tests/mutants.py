"""Deliberate bugs the test suite must catch: each applied alone to a copy of the tree, then its tests run.

python tests/mutants.py [NAME ...]    (make mutants)

A mutant is "killed" when the tests named for it fail. Prints one line per
mutant and the tally; exits 1 if any survives.
"""

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# name: (file, original text, mutated text, test files that must fail)
MUTANTS = {
    "wrapped normals without their wraps": (
        "bff_jax/cliff_maps.py",
        "jnp.arange(-WRAPS, WRAPS + 1, dtype=mean.dtype)",
        "jnp.arange(0, 1, dtype=mean.dtype)",
        ["tests/test_cliff.py"],
    ),
    "CLiFF weights not normalised per location": (
        "bff_jax/cliff_maps.py",
        "share = np.divide(weight, total, out=np.zeros_like(weight), where=total > 0)",
        "share = weight",
        ["tests/test_cliff.py"],
    ),
    "a tie goes to a location without a model": (
        "bff_jax/cliff_maps.py",
        "rank = np.where(tie & has_model[index], index, 2 * n_locations)",
        "rank = np.where(tie, index, 2 * n_locations)",
        ["tests/test_cliff.py"],
    ),
    "the all-day map counts the period's own observations": (
        "bff_jax/periods.py",
        "others = counts.sum(0, keepdims=True) - counts",
        "others = counts.sum(0, keepdims=True) + 0 * counts",
        ["tests/test_periods.py"],
    ),
    "periods ignore the time-zone offset": (
        "bff_jax/periods.py",
        "local = np.mod(time + float(utc_offset_s), float(cycle_s))",
        "local = np.mod(time, float(cycle_s))",
        ["tests/test_periods.py"],
    ),
    "update writes the prior": (
        "bff_jax/cli/update.py",
        "updated = model.dirichlet.update(counts)",
        "updated = model.dirichlet",
        ["tests/test_cli.py"],
    ),
    "an update forgets the counts already in": (
        "bff_jax/dirichlet.py",
        "counts=self.counts + jnp.broadcast_to(",
        "counts=0 * self.counts + jnp.broadcast_to(",
        ["tests/test_dirichlet.py"],
    ),
    "--fit-alpha fits on no counts at all": (
        "bff_jax/cli/update.py",
        "fit_alpha(updated.prior, updated.counts)",
        "fit_alpha(updated.prior, updated.counts - updated.counts)",
        ["tests/test_cli.py"],
    ),
    "old posteriors load without their counts": (
        "bff_jax/io/model_file.py",
        "dirichlet = DirichletMap.create(prior, alpha, _whole_counts(counts))",
        "dirichlet = DirichletMap.create(prior, alpha)",
        ["tests/test_model_file.py"],
    ),
    "evaluate prints uniform's L": (
        "bff_jax/cli/evaluate.py",
        'f"average likelihood L = {report.value:.4f}',
        'f"average likelihood L = {uniform:.4f}',
        ["tests/test_cli.py"],
    ),
    "fitted alpha leaks the evaluation set": (
        "bff_jax/likelihood.py",
        "empirical_bayes_alpha(p, c))(q_seen)",
        "empirical_bayes_alpha(p, e[seen].astype(dtype)))(q_seen)",
        ["tests/test_alpha.py"],
    ),
    "no model counts 1/8, not 1/k": (
        "bff_jax/likelihood.py",
        'value = 1.0 / k if missing == "uniform"',
        'value = 1.0 / 8 if missing == "uniform"',
        ["tests/test_likelihood.py"],
    ),
    "Table I % against uniform at n = 0": (
        "bff_jax/likelihood.py",
        "base = float(self.values[UNIFORM][index])",
        "base = float(self.values[UNIFORM][0])",
        ["tests/test_likelihood.py"],
    ),
    "fit_alpha without Newton": (
        "bff_jax/alpha.py",
        "jax.lax.scan(newton, start, None, length=8)",
        "jax.lax.scan(newton, start, None, length=0)",
        ["tests/test_alpha.py"],
    ),
    "cumulative counts off by one": (
        "bff_jax/floor_field.py",
        'jnp.searchsorted(sizes, obs_index, side="right")',
        'jnp.searchsorted(sizes, obs_index, side="left")',
        ["tests/test_floor_field.py"],
    ),
    "bin edges shifted": (
        "bff_jax/directions.py",
        "(k / two_pi) + 0.5",
        "(k / two_pi) + 0.45",
        ["tests/test_directions.py"],
    ),
    "posterior drops alpha": (
        "bff_jax/posterior.py",
        "mean = (counts + alpha * prior) /",
        "mean = (counts + prior) /",
        ["tests/test_posterior.py"],
    ),
    "floor field normalised by N + 1": (
        "bff_jax/floor_field.py",
        "q / jnp.where(n > 0, n, 1)",
        "q / (n + 1)",
        ["tests/test_floor_field.py"],
    ),
    "raw maps keep values above 100": (
        "bff_jax/io/maps.py",
        "(raw >= 0) & (raw <= 100)",
        "(raw >= 0)",
        ["tests/test_maps.py"],
    ),
    "fractional person ids accepted": (
        "bff_jax/io/tracks.py",
        "whole = np.isfinite(pid) & (pid == np.round(pid))",
        "whole = np.isfinite(pid)",
        ["tests/test_tracks.py"],
    ),
    "degrees taken as radians": (
        "bff_jax/io/tracks.py",
        "(np.abs(angle) > MAX_RADIANS)",
        "(np.abs(angle) > 1e9)",
        ["tests/test_tracks.py"],
    ),
    "UTM origins in float32": (
        "bff_jax/floor_field.py",
        "if is_traced(x, y) or grid.origin == (0.0, 0.0):",
        "if True:",
        ["tests/test_floor_field.py"],
    ),
    "models not validated": ("bff_jax/likelihood.py", "    check_model(model)\n", "\n", ["tests/test_likelihood.py"]),
    "cells by rounding": (
        "bff_jax/grid.py",
        "row = jnp.asarray(np.floor(",
        "row = jnp.asarray(np.round(",
        ["tests/test_grid.py"],
    ),
    "flip of x moves targets wrongly": (
        "bff_jax/prior/augment.py",
        "(k // 2 - j) % k",
        "(k // 2 + j) % k",
        ["tests/test_augment.py"],
    ),
    "window memory never checked": (
        "bff_jax/prior/windows.py",
        "if needed > available / 2:",
        "if needed > available * 1000:",
        ["tests/test_windows.py"],
    ),
}


def run(name: str, file: str, old: str, new: str, tests: list[str]) -> bool:
    with tempfile.TemporaryDirectory(prefix="bff-mutant-") as tmp:
        copy = Path(tmp) / "tree"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "__pycache__", "*.egg-info"))
        source = copy / file
        text = source.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"mutant {name!r}: {old!r} is not in {file} exactly once (stale mutant)")
        source.write_text(text.replace(old, new))
        command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
        proc = subprocess.run(
            command, cwd=copy, env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True
        )
    return proc.returncode != 0


def main(names: list[str]) -> int:
    chosen = {n: MUTANTS[n] for n in names} if names else MUTANTS
    for name, (file, old, _, _) in chosen.items():  # every mutant applies, before any test runs
        if (ROOT / file).read_text().count(old) != 1:
            raise SystemExit(f"mutant {name!r}: {old!r} is not in {file} exactly once (stale mutant)")
    # The control: the unmutated copy must pass the same tests, or a "kill" would mean nothing.
    tests = sorted({t for *_, files in chosen.values() for t in files})
    if run("control", "pyproject.toml", "[project]", "[project]", tests):
        raise SystemExit(f"the unmutated tree fails {', '.join(tests)}: fix that first")
    print(f"control: the unmutated tree passes {len(tests)} test files", flush=True)
    killed = 0
    for name, (file, old, new, tests) in chosen.items():
        t0 = time.perf_counter()
        dead = run(name, file, old, new, tests)
        killed += dead
        verdict = "killed  " if dead else "SURVIVED"
        print(f"{verdict} {name} ({file}; {', '.join(tests)}; {time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"{killed} of {len(chosen)} mutants killed")
    return 0 if killed == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
