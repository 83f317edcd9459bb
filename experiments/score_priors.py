"""Score a prior set at n = 0 on the unseen real scenes (THÖR3, eth, hotel) and record it with the set.

python -m experiments.score_priors --priors pretrained:atc-real --data-root ../shared/data

--data-root holds thor/ and ewap/; the scores go to <set>/transfer_scores.json,
where `bff prior` and the transfer experiments read them to choose their
default set. The work is done by `bff_jax.app.score_priors.run`.
"""

from __future__ import annotations

import argparse
import json

from bff_jax.app import score_priors
from bff_jax.app.rundir import run_dir


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--priors", required=True, help="a run folder or pretrained:NAME")
    parser.add_argument("--data-root", required=True, help="folder holding thor/ and ewap/ (e.g. ../shared/data)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    try:
        path = score_priors.run(run_dir(args.priors), args.data_root, progress=not args.no_progress)
    except ValueError as err:
        parser.exit(2, f"score_priors: {err}\n")
    record = json.loads(path.read_text())
    for scene, row in record["percent"].items():
        print(f"{scene:>6}: " + ", ".join(f"{r} m/px {p:.1f} %" for r, p in row.items()))
    print("  mean: " + ", ".join(f"{r} m/px {p:.1f} %" for r, p in record["mean_percent"].items()))
    print(f"written to {path}")


if __name__ == "__main__":
    main()
