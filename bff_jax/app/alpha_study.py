"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes.

For each environment and prior: the curves with alpha = 5 and with alpha
fitted on the first n observations at every n; the alpha fitted on all the
data by empirical Bayes and by held-out log likelihood (first half fits,
second half scores); and a per-cell alpha from the prior's entropy.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from bff_jax import alpha as alpha_fit
from bff_jax.app import pipeline, plots
from bff_jax.app.rundir import RunDir
from bff_jax.app.settings import preset
from bff_jax.app.tables import markdown_table
from bff_jax.io import datasets, ewap
from bff_jax.likelihood import FF, UNIFORM, Curves

REPORT_N = (0, 2000, 10000)
EWAP_CHUNK = 200


def fitted_alphas(env: pipeline.Environment, priors: dict, k: int) -> dict:
    counts = pipeline.counts_of(env.grid, env.evaluation, k)
    half = len(env.evaluation) // 2
    first = pipeline.counts_of(env.grid, env.evaluation[:half], k)
    second = pipeline.counts_of(env.grid, env.evaluation[half:], k)
    out = {}
    for label, pm in priors.items():
        params, _ = alpha_fit.fit_alpha_per_cell(pm.prior, counts)
        out[label] = {
            "empirical_bayes": alpha_fit.fit_alpha(pm.prior, counts),
            "held_out_log_likelihood": alpha_fit.fit_alpha_heldout(pm.prior, first, second),
            "per_cell_from_entropy": {"a": float(params[0]), "b": float(params[1])},
        }
    return out


def merged(fixed: Curves, fitted: Curves) -> Curves:
    values = dict(fixed.values)
    values |= {f"{name[:-1]}, fitted alpha)": v for name, v in fitted.values.items() if name != FF}
    return dataclasses.replace(fixed, values=values, alpha="5 and fitted")


def study(env, priors, settings, out: RunDir) -> tuple[dict, Curves]:
    fixed = pipeline.evaluate(env, priors, settings)
    fitted = pipeline.evaluate(env, priors, dataclasses.replace(settings, alpha="fit"))
    record = {
        "environment": env.name,
        "label": env.label,
        "n": fixed.n.tolist(),
        "L_fixed_alpha_5": {k: v.tolist() for k, v in fixed.values.items()},
        "L_fitted_alpha": {k: v.tolist() for k, v in fitted.values.items() if k != FF},
        "alpha_per_n": {k: v.tolist() for k, v in fitted.alphas.items()},
        "upper_bound": fixed.upper_bound,
        "fitted_on_all_data": fitted_alphas(env, priors, settings.net.k),
        "git_commit": pipeline.git_commit(),
    }
    out.write_json(f"alpha_curves_{env.name}.json", record)
    return record, merged(fixed, fitted)


def table(records: list[dict]) -> str:
    header = [
        "environment",
        "model",
        *[f"n={n} {a}" for n in REPORT_N for a in ("alpha 5", "fitted")],
        "EB alpha (all data)",
        "held-out alpha",
    ]
    rows = []
    for r in records:
        n = np.asarray(r["n"])
        idx = [int(np.argmin(np.abs(n - v))) for v in REPORT_N]
        for name, fixed in r["L_fixed_alpha_5"].items():
            if name == FF:
                rows.append([r["environment"], "FF", *[c for i in idx for c in (f"{fixed[i]:.3f}", "-")], "-", "-"])
                continue
            fitted = r["L_fitted_alpha"][name]
            label = "uniform" if name == UNIFORM else name.removeprefix("BFF(").removesuffix(")")
            fa = r["fitted_on_all_data"].get(label, {})
            eb = f"{fa['empirical_bayes']:.3g}" if fa else "-"
            ho = f"{fa['held_out_log_likelihood']:.3g}" if fa else "-"
            rows.append(
                [r["environment"], name, *[c for i in idx for c in (f"{fixed[i]:.3f}", f"{fitted[i]:.3f}")], eb, ho]
            )
    return markdown_table(header, rows)


def run(
    workdir: str | Path,
    priors: RunDir,
    data_dir: str | Path | None = None,
    ewap_dir: str | Path | None = None,
    max_n: int = 140_000,
) -> list[dict]:
    """The study on the mall and library (and the ETH scenes when `ewap_dir` is given); one record per environment."""
    if not priors.has_trained_priors():
        raise ValueError(f"{priors.path} holds no trained priors")
    _, net, _ = priors.trained()
    settings = dataclasses.replace(preset("cpu"), net=net, resolutions=priors.resolutions(), max_n=max_n)
    out = RunDir(Path(workdir))
    data_dir = Path(data_dir) if data_dir else datasets.default_data_dir()
    envs = [(pipeline.load_atc(data_dir, settings)[0], 1.0), (pipeline.load_kth(data_dir, settings), 1.0)]
    if ewap_dir:
        for name in ("eth", "hotel"):
            envs.append((pipeline.ewap_environment(ewap.load_scene(ewap_dir, f"seq_{name}"), settings), 0.0))
    records, curves = [], {}
    for env, unknown in envs:
        s = dataclasses.replace(settings, chunk=EWAP_CHUNK if env.name in ("eth", "hotel") else settings.chunk)
        maps = pipeline.map_priors(priors.prior_dirs(), env, RunDir(out / "priors"), net.k, unknown=unknown)
        record, merged_curves = study(env, maps, s, out)
        records.append(record)
        curves[env.name] = merged_curves
    plots.save_figure(plots.curves_figure(curves, [r["label"] for r in records]), out / "alpha_curves.png")
    text = table(records)
    out.write_text("alpha_table.md", text)
    print(text)
    print(f"results in {out.path}/: alpha_curves.png, alpha_table.md, alpha_curves_<env>.json")
    return records
