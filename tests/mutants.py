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
        "index = cell_floor(time + float(utc_offset_s), 0.0, float(period_s))",
        "index = cell_floor(time, 0.0, float(period_s))",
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
        "counts=_widened(self.counts) + jnp.broadcast_to(",
        "counts=0 * _widened(self.counts) + jnp.broadcast_to(",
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
        'f"average likelihood L = {report.likelihood:.4f}',
        'f"average likelihood L = {uniform.likelihood:.4f}',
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
    "fit_alpha without bisection": (
        "bff_jax/alpha.py",
        "jax.lax.scan(bisect, bounds, None, length=30)",
        "jax.lax.scan(bisect, bounds, None, length=0)",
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
        "bad = np.isfinite(angle) & (np.abs(angle) > MAX_RADIANS)",
        "bad = np.isfinite(angle) & (np.abs(angle) > 1e9)",
        ["tests/test_tracks.py"],
    ),
    "UTM origins in float32": (
        "bff_jax/grid.py",
        "col = cell_floor(x, self.origin[0], self.resolution)",
        "col = cell_floor(x.astype(np.float32), np.float32(self.origin[0]), np.float32(self.resolution))",
        ["tests/test_floor_field.py"],
    ),
    "models not validated": ("bff_jax/scores.py", "    check_model(model)\n", "\n", ["tests/test_likelihood.py"]),
    "cells by rounding": (
        "bff_jax/grid.py",
        "return xp.where(xp.abs(q - nearest) <= slack, nearest, xp.floor(q))",
        "return xp.round(q)",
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
        "needed = (2 * padded + float(n) * size * size * 4) * layers",
        "needed = 0.0 * layers",
        ["tests/test_windows.py"],
    ),
    "the client's step takes the nearest location, not the best observed": (
        "bff_jax/predict/rollout.py",
        "best = safe[jnp.argmax(jnp.where(near & (rank == rank.max()), -d2, -jnp.inf))]",
        "best = safe[jnp.argmax(jnp.where(near, -d2, -jnp.inf))]",
        ["tests/test_predict.py"],
    ),
    "a location at the radius is out of reach": (
        "bff_jax/predict/rollout.py",
        "near = inside & (index >= 0) & (d2 <= mod.radius**2)",
        "near = inside & (index >= 0) & (d2 < mod.radius**2)",
        ["tests/test_predict.py"],
    ),
    "a mixture's weights are not sharpened": (
        "bff_jax/predict/rollout.py",
        "w = (weight[kept] / top) ** sharpen",
        "w = (weight[kept] / top) ** 1.0",
        ["tests/test_predict.py"],
    ),
    "a point just below a cell edge lands in the cell above": (
        "bff_jax/grid.py",
        "return xp.where(xp.abs(q - nearest) <= slack, nearest, xp.floor(q))",
        "return xp.where(xp.abs(q - nearest) <= slack, nearest, xp.floor(q + 1e-6))",
        ["tests/test_cell_edges.py"],
    ),
    "cells found in float32": (
        "bff_jax/grid.py",
        "row = cell_floor(y, self.origin[1], self.resolution)",
        "row = cell_floor(y.astype(np.float32), np.float32(self.origin[1]), np.float32(self.resolution))",
        ["tests/test_cell_edges.py"],
    ),
    "an empty direction bin takes the grid's mean speed": (
        "bff_jax/cliff_maps.py",
        "return np.where(count > 0, total / np.maximum(count, 1), cell)",
        "return np.where(count > 0, total / np.maximum(count, 1), overall)",
        ["tests/test_cliff.py"],
    ),
    "the CSV writer swaps the ratios": (
        "bff_jax/io/cliff.py",
        "weight[i, j], motion[i], observed[i])",
        "weight[i, j], observed[i], motion[i])",
        ["tests/test_cliff.py"],
    ),
    "the XML writer rounds positions to 9 digits": (
        "bff_jax/io/cliff.py",
        'f"            <x>{_exact(xy[0])}</x>"',
        'f"            <x>{_g(xy[0])}</x>"',
        ["tests/test_cliff.py"],
    ),
    "period maps forget the model file's counts": (
        "bff_jax/cli/periods.py",
        "all_day_maps(model.dirichlet.prior, q, alpha, np.asarray(model.dirichlet.counts))",
        "all_day_maps(model.dirichlet.prior, q, alpha)",
        ["tests/test_cli.py"],
    ),
    "export writes the prior of a posterior": (
        "bff_jax/cli/export.py",
        "        model.probabilities, model.grid, speed, angle_sigma,",
        "        model.dirichlet.prior, model.grid, speed, angle_sigma,",
        ["tests/test_cli_predict.py"],
    ),
    "export ignores --angle-sigma": (
        "bff_jax/cli/export.py",
        "angle_sigma = DEFAULT_ANGLE_SIGMA if args.angle_sigma is None else args.angle_sigma",
        "angle_sigma = DEFAULT_ANGLE_SIGMA",
        ["tests/test_cli_predict.py"],
    ),
    "training validates on its training pairs": (
        "bff_jax/prior/train.py",
        "(windows, targets) if val_data is None else",
        "(windows, targets) if True else",
        ["tests/test_train.py"],
    ),
    "curated CSVs written in metres whatever the unit": (
        "bff_jax/io/tracks.py",
        "np.asarray(tracks.x, np.float64) / scale, np.asarray(tracks.y, np.float64) / scale",
        "np.asarray(tracks.x, np.float64), np.asarray(tracks.y, np.float64)",
        ["tests/test_tracks.py"],
    ),
    "a quarter turn turns windows the other way": (
        "bff_jax/prior/augment.py",
        "jnp.rot90(windows, k=-q, axes=(1, 2))",
        "jnp.rot90(windows, k=q, axes=(1, 2))",
        ["tests/test_augment.py"],
    ),
    "futures walk on off the map with unmapped end": (
        "bff_jax/predict/rollout.py",
        "ended = ended | ~has",
        "ended = ended | (~has & False)",
        ["tests/test_predict.py"],
    ),
    "ended futures count as zero error": (
        "bff_jax/predict/scores.py",
        '"ade_mean": ade.sum(1) / np.maximum(count, 1),',
        '"ade_mean": ade.sum(1) / errors.shape[1],',
        ["tests/test_predict.py"],
    ),
    "a duplicate YAML key takes its last value": (
        "bff_jax/io/map_yaml.py",
        "            if key in seen:",
        "            if key in seen and False:",
        ["tests/test_maps.py"],
    ),
    "a model file's declared array sizes go unchecked": (
        "bff_jax/io/model_file.py",
        "        if declared > budget:",
        "        if declared > budget * 1e6:",
        ["tests/test_model_file.py"],
    ),
    "a dead writer's temporary is kept, a live one's removed": (
        "bff_jax/_files.py",
        '        if not _alive(stale.name[len(prefix) :].split(".", 1)[0]):',
        "        if True:",
        ["tests/test_interrupted_writes.py"],
    ),
    "the curated writer rounds person ids through float64": (
        "bff_jax/io/tracks.py",
        '"i8" if name == "person_id" else "f8"',
        '"f8"',
        ["tests/test_tracks.py"],
    ),
    "a block's mean divides by its cells without a model too": (
        "bff_jax/plots.py",
        "means = sums / np.maximum(n, 1)[..., None]",
        "means = sums / (block * block)",
        ["tests/test_plots.py"],
    ),
    "alpha may add cell axes": (
        "bff_jax/posterior.py",
        "return jnp.broadcast_shapes(cells, shape) == cells",
        "return jnp.broadcast_shapes(cells, shape) is not None",
        ["tests/test_posterior.py", "tests/test_bad_arguments.py"],
    ),
}


def run(name: str, file: str, old: str, new: str, tests: list[str]) -> subprocess.CompletedProcess:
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
    return proc


def main(names: list[str]) -> int:
    chosen = {n: MUTANTS[n] for n in names} if names else MUTANTS
    for name, (file, old, _, _) in chosen.items():  # every mutant applies, before any test runs
        if (ROOT / file).read_text().count(old) != 1:
            raise SystemExit(f"mutant {name!r}: {old!r} is not in {file} exactly once (stale mutant)")
    # The control: the unmutated copy must pass the same tests, or a "kill" would mean nothing.
    tests = sorted({t for *_, files in chosen.values() for t in files})
    control = run("control", "pyproject.toml", "[project]", "[project]", tests)
    if control.returncode != 0:
        print(control.stdout[-3000:], control.stderr[-1000:], sep="\n")
        raise SystemExit(f"the unmutated tree fails {', '.join(tests)}: fix that first (its output is above)")
    print(f"control: the unmutated tree passes {len(tests)} test files", flush=True)
    killed = 0
    for name, (file, old, new, tests) in chosen.items():
        t0 = time.perf_counter()
        dead = run(name, file, old, new, tests).returncode != 0
        killed += dead
        verdict = "killed  " if dead else "SURVIVED"
        print(f"{verdict} {name} ({file}; {', '.join(tests)}; {time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"{killed} of {len(chosen)} mutants killed")
    return 0 if killed == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
