"""Fixed alpha = 5 against alpha fitted by empirical Bayes, on the simulated scenes and the ETH scenes.

python -m experiments.alpha_study [--priors RUN] [--ewap-dir ../shared/data/ewap] [--out runs/alpha_study]

For each environment and prior: the curves with alpha = 5 and with alpha
fitted on the first n observations at every n; the alpha fitted on all the
data by empirical Bayes and by held-out log likelihood (first half fits,
second half scores); and a per-cell alpha from the prior's entropy.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from bff_jax import alpha as alpha_fit
from bff_jax import datasets, ewap, pipeline, plots, presets
from bff_jax.likelihood import FF, UNIFORM, Curves
from bff_jax.nets import NetConfig
from experiments.transfer_kth import choose_priors, complete_run

REPORT_N = (0, 2000, 10000)


def fitted_alphas(env: pipeline.Environment, priors: dict, k: int) -> dict:
    counts = pipeline.counts_of(env.grid, env.evaluation, k)
    half = len(env.evaluation) // 2
    first, second = pipeline.counts_of(env.grid, env.evaluation[:half], k), pipeline.counts_of(env.grid, env.evaluation[half:], k)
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


def study(env, priors, settings, out: Path) -> dict:
    fixed = pipeline.evaluate(env, priors, settings)
    fitted = pipeline.evaluate(env, priors, dataclasses.replace(settings, alpha="fit"))
    record = {"environment": env.name, "label": env.label, "n": fixed.n.tolist(),
              "L_fixed_alpha_5": {k: v.tolist() for k, v in fixed.values.items()},
              "L_fitted_alpha": {k: v.tolist() for k, v in fitted.values.items() if k != FF},
              "alpha_per_n": {k: v.tolist() for k, v in fitted.alphas.items()},
              "upper_bound": fixed.upper_bound, "fitted_on_all_data": fitted_alphas(env, priors, settings.net.k),
              "git_commit": pipeline.git_commit()}
    pipeline.write_json(out / f"alpha_curves_{env.name}.json", record)
    return record, merged(fixed, fitted)


def table(records: list[dict]) -> str:
    lines = ["| environment | model | " + " | ".join(f"n={n} alpha 5 | n={n} fitted" for n in REPORT_N) + " | EB alpha (all data) | held-out alpha |",
             "|---|---|" + "---|" * (2 * len(REPORT_N) + 2)]
    for r in records:
        n = np.asarray(r["n"])
        idx = [int(np.argmin(np.abs(n - v))) for v in REPORT_N]
        for name, fixed in r["L_fixed_alpha_5"].items():
            if name == FF:
                lines.append(f"| {r['environment']} | FF | " + " | ".join(f"{fixed[i]:.3f} | -" for i in idx) + " | - | - |")
                continue
            fitted = r["L_fitted_alpha"][name]
            label = "uniform" if name == UNIFORM else name.removeprefix("BFF(").removesuffix(")")
            fa = r["fitted_on_all_data"].get(label, {})
            eb = f"{fa['empirical_bayes']:.3g}" if fa else "-"
            ho = f"{fa['held_out_log_likelihood']:.3g}" if fa else "-"
            lines.append(f"| {r['environment']} | {name} | " + " | ".join(f"{fixed[i]:.3f} | {fitted[i]:.3f}" for i in idx) + f" | {eb} | {ho} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--priors", help="a train_atc results folder (default runs/train_atc, else the shipped priors)")
    parser.add_argument("--data-dir", help="the BFF layout (default: the embedded scenes)")
    default_ewap = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ewap"
    parser.add_argument("--ewap-dir", default=str(default_ewap) if default_ewap.is_dir() else None)
    parser.add_argument("--max-n", type=int, default=140_000)
    parser.add_argument("--out", default="runs/alpha_study")
    args = parser.parse_args(argv)
    priors_dir, chosen = choose_priors(args.priors)
    if not complete_run(priors_dir):
        parser.exit(2, f"alpha_study: {priors_dir} holds no trained priors\n")
    trained = json.loads((priors_dir / "settings.json").read_text())
    settings = dataclasses.replace(presets.preset("cpu"), net=NetConfig.from_dict(trained["net"]),
                                   resolutions=tuple(trained["resolutions"]), max_n=args.max_n)
    print(f"priors: {chosen} ({priors_dir})")
    out = Path(args.out)
    data_dir = Path(args.data_dir) if args.data_dir else datasets.default_data_dir()
    runs = {r: priors_dir / "priors" / f"{r:g}" for r in settings.resolutions}
    envs = [pipeline.load_atc(data_dir, settings)[0], pipeline.load_kth(data_dir, settings)]
    unknown = [1.0, 1.0]
    if args.ewap_dir:
        for name in ("eth", "hotel"):
            envs.append(pipeline.ewap_environment(ewap.load_scene(args.ewap_dir, f"seq_{name}"), settings))
            unknown.append(0.0)
    records, curves = [], {}
    for env, unk in zip(envs, unknown):
        chunk = 200 if env.name in ("eth", "hotel") else settings.chunk
        s = dataclasses.replace(settings, chunk=chunk)
        priors = pipeline.map_priors(runs, env, out / "priors", s, unknown=unk)
        record, merged_curves = study(env, priors, s, out)
        records.append(record)
        curves[env.name] = merged_curves
    plots.save_figure(plots.curves_figure(curves, [r["label"] for r in records]), out / "alpha_curves.png")
    text = table(records)
    (out / "alpha_table.md").write_text(text)
    print(text)
    print(f"results in {out}/: alpha_curves.png, alpha_table.md, alpha_curves_<env>.json")
    return records


if __name__ == "__main__":
    main()
