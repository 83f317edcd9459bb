"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes.

For each environment and prior: the curves with alpha = 5 and with alpha
fitted on the first n observations at every n; the alpha fitted on all the
data by empirical Bayes and by held-out log likelihood (first half fits,
second half scores); and a per-cell alpha from the prior's entropy.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bff_jax import alpha as alpha_fit
from bff_jax import plots
from bff_jax.io import datasets, ewap
from bff_jax.likelihood import FF, UNIFORM, Curves
from bff_jax.tables import markdown_table
from experiments.alpha_study.config import Config
from experiments.common import pipeline, scenes
from experiments.common.rundir import RunDir, choose_priors

REPORT_N = (0, 2000, 10000)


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
    out.write_json(out.path / f"alpha_curves_{env.name}.json", record)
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
        n = list(r["n"])
        idx = [n.index(v) if v in n else None for v in REPORT_N]  # a size the curves did not reach: no value

        def shown(values, i):
            return "n/a" if i is None else f"{values[i]:.3f}"

        for name, fixed in r["L_fixed_alpha_5"].items():
            if name == FF:
                rows.append([r["environment"], "FF", *[c for i in idx for c in (shown(fixed, i), "-")], "-", "-"])
                continue
            fitted = r["L_fitted_alpha"][name]
            label = "uniform" if name == UNIFORM else name.removeprefix("BFF(").removesuffix(")")
            fa = r["fitted_on_all_data"].get(label, {})
            eb = f"{fa['empirical_bayes']:.3g}" if fa else "-"
            ho = f"{fa['held_out_log_likelihood']:.3g}" if fa else "-"
            rows.append(
                [r["environment"], name, *[c for i in idx for c in (shown(fixed, i), shown(fitted, i))], eb, ho]
            )
    return markdown_table(header, rows)


def run(config: Config, workdir: Path) -> list[dict]:
    """The study on the mall and library (and the ETH scenes when `ewap_dir` is given); one record per environment.

    The network and resolutions come from the priors' run; the ETH scenes
    use curve steps of `scenes.EWAP_CHUNK` observations.
    """
    unseen = frozenset(ewap.SCENE_NAMES) if config.ewap_dir else frozenset()  # the real scenes it scores
    source_run, chosen = choose_priors(config.priors, unseen=unseen)
    config = source_run.settings_for_priors(config)
    print(f"priors: {chosen} ({source_run.path})")
    out = RunDir(workdir)
    data_dir = Path(config.data_dir) if config.data_dir else datasets.default_data_dir()
    envs = [(pipeline.load_atc(data_dir, config)[0], 1.0), (pipeline.load_kth(data_dir, config), 1.0)]
    if config.ewap_dir:
        for name in ewap.SCENE_NAMES:
            env = scenes.ewap_environment(ewap.load_scene(config.ewap_dir, f"seq_{name}"), config)
            envs.append((env, scenes.EWAP_UNKNOWN_AS))
    records, curves = [], {}
    for env, unknown in envs:
        s = dataclasses.replace(config, chunk=scenes.EWAP_CHUNK) if env.name in ewap.SCENE_NAMES else config
        maps = pipeline.map_priors(
            source_run.prior_dirs(), env, out, config.net.k, unknown=unknown, progress=config.progress
        )
        record, merged_curves = study(env, maps, s, out)
        records.append(record)
        curves[env.name] = merged_curves
    table_file, figure_file = out.path / "alpha_table.md", out.path / "alpha_curves.png"
    plots.save_figure(plots.curves_figure(curves, [r["label"] for r in records]), figure_file)
    text = table(records)
    out.write_text(table_file, text)
    print(text)
    print(f"results in {out.path}/: {figure_file.name}, {table_file.name}, alpha_curves_<environment>.json, prior maps")
    return records
