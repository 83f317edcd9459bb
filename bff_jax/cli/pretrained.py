"""`bff pretrained`: the prior sets shipped with the package, what they were trained on and how well they do."""

from __future__ import annotations

import argparse

from bff_jax import pretrained
from bff_jax.tables import markdown_table


def add_parser(sub) -> argparse.ArgumentParser:
    return sub.add_parser(
        "pretrained", help="the prior sets shipped with the package, with their training data, terms and scores"
    )


def run(args) -> None:
    default, default_resolution, why = pretrained.default()
    rows = []
    for name in pretrained.names():
        prior_set = pretrained.load(name)
        means = prior_set.mean_score()
        for resolution in prior_set.resolutions:
            chosen = (name, resolution) == (default.name, default_resolution)
            best = prior_set.validation[resolution]
            score = means.get(resolution)
            rows.append(
                [
                    f"{pretrained.PREFIX}{name}" + (" (default)" if chosen else ""),
                    training_text(prior_set.training_data),
                    prior_set.preset,
                    _resolution_text(resolution, prior_set.scales),
                    str(best["epochs"]),
                    f"{best['val_loss']:.5f} (epoch {best['epoch']})",
                    _calibration_text(prior_set.calibration.get(resolution)),
                    "" if score is None else f"{score:.1f}",
                ]
            )
    scenes = ", ".join(pretrained.SCORED_SCENES)
    header = [
        "set",
        "training data",
        "preset",
        "m/px",
        "epochs",
        "best validation loss",
        "blended with",
        f"{pretrained.SCORE_TEXT} ({scenes})",
    ]
    print(markdown_table(header, rows), end="")
    print(f"default of bff prior and the experiments: {default.name} at {default_resolution:g} m/px ({why})")
    for name in pretrained.names():
        data = pretrained.load(name).training_data
        terms = data.get("terms") or data.get("atc", {}).get("terms")
        if "scenes" in data:
            terms = "; ".join(f"{scene} {e.get('licence', '?')}" for scene, e in data["scenes"].items())
        if terms:
            print(f"{name}: {terms}")


def training_text(data: dict) -> str:
    """A set's training data in a few words: "real: ATC pedestrian tracking, hours 9-14", "corpus of 30 buildings"."""
    if data.get("kind") == "real scenes":
        start = f", from {data['start'].split(' ')[0]}" if data.get("start") else ""
        return f"{len(data.get('scenes', {}))} real scenes{start}"
    if data.get("kind") == "real":
        hours = f", hours {data['train_hours']}" if "train_hours" in data else ""
        return f"real: {data.get('dataset', '?').split(' (')[0]}{hours}"
    if data.get("kind") == "corpus":
        atc = f" + real ATC hours {data['atc']['hours']}" if "atc" in data else ""
        return f"corpus of {data.get('buildings', '?')} buildings{atc}"
    return str(data.get("kind", "?"))


def _calibration_text(calibration: dict | None) -> str:
    """The shares mixed into the network's priors: uniform's, and a companion's ("" where it has none)."""
    if not calibration:
        return ""
    text = f"uniform {calibration['temper']:.2f}"
    if "blend" in calibration:
        text += f", {calibration['blend']['network']} {calibration['blend']['share']:.2f}"
    return text


def _resolution_text(resolution: float, scales) -> str:
    """ "0.4", or for a multi-scale network "0.4, 0.8, 1.6 (one network)"."""
    if list(scales) == [1]:
        return f"{resolution:g}"
    return ", ".join(f"{resolution * m:g}" for m in scales) + " (one network)"
