"""What a shipped set says of the data it learnt from: the manifest's training data, and the NOTICE of real data."""

from __future__ import annotations

SIMULATED = "simulated by this project (JuPedSim); weights under the project's MIT license"


def training_data(source: dict) -> dict:
    """The manifest's `training_data` of a run's data source: kind, dataset, hours, citation and terms."""
    kind = source.get("kind")
    fields = ("description", "licence", "citation", "people", "observations")
    scenes = {n: {k: e[k] for k in fields if k in e} for n, e in source.get("scenes", {}).items()}
    if kind == "real" and "scenes" in source:
        out: dict = {"kind": "real scenes", "scenes": scenes}
        if "corpus" in source:
            simulator = source["corpus"].get("index", {}).get("simulator")
            out["corpus"] = {"folder": source["corpus"].get("folder"), "simulator": simulator, "terms": SIMULATED}
        return out
    if kind == "real":
        keep = ("dataset", "citation", "terms", "train_hours")
        return {"kind": "real"} | {k: source[k] for k in keep if k in source}
    if kind == "corpus":
        out = {
            "kind": "corpus",
            "buildings": len(source.get("train_buildings", [])),
            "simulator": source.get("corpus_index", {}).get("simulator"),
            "terms": SIMULATED,
        }
        if "atc" in source:
            out["atc"] = {k: source["atc"][k] for k in ("dataset", "citation", "terms", "hours") if k in source["atc"]}
        if scenes:
            out["scenes"] = scenes
        return out
    return {"kind": kind, "simulator": source.get("simulator"), "seed": source.get("seed"), "terms": SIMULATED}


def notice(settings: dict) -> str | None:
    """What a set trained on real data owes its data: the dataset, its citation and terms (None for other sets).

    Real data is the whole source of a train_atc, real_atc or transfer_real run, or the ATC hours or real scenes
    added to a corpus run.
    """
    source = settings.get("data_source", {})
    if source.get("kind") == "real" and "scenes" in source:
        return scenes_notice(source["scenes"])
    if source.get("kind") == "corpus" and source.get("scenes"):
        return scenes_notice(source["scenes"], "experiments.train_corpus, beside procedurally generated buildings")
    if source.get("kind") == "corpus":
        source = source.get("atc", {})
        hours = f", hours {source['hours']}" if "hours" in source else ""
        after = ", beside procedurally generated buildings"
    elif source.get("kind") == "real":
        hours = (
            f", hours {source['train_hours']} (validation: the same hours' _test files)"
            if "train_hours" in source
            else ""
        )
        after = ""
    else:
        return None
    if not source:
        return None
    lines = [
        "# Trained on real data",
        "",
        f"These networks were trained on {source.get('dataset', source.get('path'))}{hours}{after}.",
        "Only the trained weights, their training histories and the results are shipped, no data.",
    ]
    if "citation" in source:
        lines += ["", f"Cite the data: {source['citation']}."]
    if "terms" in source:
        lines += ["", f"Terms: {source['terms']}."]
    return "\n".join(lines) + "\n"


def scenes_notice(scenes: dict, by: str = "experiments.transfer_real") -> str:
    """The NOTICE of a set trained on several real scenes: each one's source, citation and terms."""
    lines = [
        "# Trained on real data",
        "",
        f"These networks were trained on {len(scenes)} real scenes ({by}).",
        "Only the trained weights, their training histories and the results are shipped, no data.",
        "",
    ]
    for name, e in scenes.items():
        lines += [
            f"- {name}: {e.get('description', '')}. Cite: {e.get('citation', '?')}. Terms: {e.get('licence', '?')}."
        ]
    return "\n".join(lines) + "\n"
