"""`bff predict`: sampled futures of people from their first observed rows, over a map of dynamics, scored."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from bff_jax.cli import options
from bff_jax.errors import ConfigError, InputError

OUTPUT_FILES = ("predictions.csv", "table.md", "table.json", "futures.png")
REPORTED = (1.2, 2.4, 4.8, 8.0, 10.0, 12.0, 20.0, 30.0, 40.0, 50.0, 60.0)
FIGURE_PEOPLE = 6
# The step chosen with pretrained:general on the people of ETH, hotel and Zara (experiments/predict_thor3).
CHOSEN_BETA, CHOSEN_SHARPEN = 8.0, 4.0


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "predict",
        help="where people will walk: sampled futures from each person's first observed rows over a map of "
        "dynamics (or constant velocity), with ADE/FDE per horizon",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--model",
        help="the map: a model file (.npz, from bff prior or bff update) or a CLiFF-map (.xml, .csv); this or --cvm",
    )
    which.add_argument(
        "--cvm",
        action="store_true",
        help="constant velocity instead of a map (the reference): straight through walls; a --map with it is only "
        "the figure's background",
    )
    p.add_argument(
        "--map",
        help="occupancy map (ROS .yaml): walls a future may not cross (default: none; a CLiFF-map with --lookup "
        "cells needs it for its grid)",
    )
    options.add_tracks(p, purpose="tracks of the people to predict", min_speed=0.0)
    p.add_argument("--observe", type=_whole, default=8, help="rows observed before the prediction starts (default 8)")
    p.add_argument("--horizon", type=options.positive_seconds, default=12.0, help="seconds to predict (default 12)")
    p.add_argument("--samples", type=_whole, default=None, help="sampled futures per person (default 20)")
    p.add_argument(
        "--dt", type=options.positive_seconds, help="seconds a step (default: the tracks' sampling interval)"
    )
    p.add_argument(
        "--beta",
        type=options.number(lambda v: 0 <= v <= 1e6, "must be a number from 0 to 1e6"),
        default=None,
        help="turning kernel exp(-beta d^2), d in radians: larger turns less towards a drawn direction far from "
        f"the heading (default {CHOSEN_BETA:g}, chosen with pretrained:general on ETH, hotel and Zara; the "
        "published step: 1)",
    )
    p.add_argument(
        "--sharpen",
        type=options.number(lambda v: 0 < v < 100, "must be a number in (0, 100)"),
        default=None,
        help=f"draw directions from p^sharpen, renormalised (default {CHOSEN_SHARPEN:g}, chosen with --beta; "
        "the published step: 1, the map as it is)",
    )
    p.add_argument(
        "--lookup",
        choices=("cells", "locations"),
        default=None,
        help="what a step draws from: the grid cell under the future (default), or as the published client "
        "the best-observed location within --radius and a heading from its mixture (a CLiFF-map's own "
        "locations; a model file's cells as bff export writes them)",
    )
    p.add_argument(
        "--radius",
        type=options.positive,
        help="with --lookup locations: metres within which a location is found (default: the locations' "
        "spacing; the client's --radius r reaches sqrt(r) m)",
    )
    p.add_argument(
        "--choose",
        choices=("observed", "nearest"),
        help="with --lookup locations: the location within --radius with the highest observation_ratio "
        "(default, the client's rule; ties go to the nearest) or the nearest",
    )
    p.add_argument(
        "--within",
        choices=("uniform", "centre"),
        help="with --lookup cells: a drawn direction bin's heading, uniform inside the bin (default) or its centre",
    )
    p.add_argument(
        "--walls",
        choices=("resample", "stop", "none"),
        default=None,
        help="a step into a wall: draw again (default), stop the sample there, or walk through",
    )
    p.add_argument(
        "--unmapped",
        choices=("walk", "end"),
        default="walk",
        help="a future in a cell with no model or off the map: walks on at its heading (default), or ends there, "
        "as the published client's do (later steps are not written; ADE/FDE average the futures still running)",
    )
    p.add_argument(
        "--confidence-half",
        type=options.number(lambda v: v > 0, "must be a positive number"),
        help="weigh each cell against the heading by c / (c + this), c = N + alpha its concentration "
        "(default: weight 1, the published step)",
    )
    p.add_argument(
        "--unknown",
        type=options.unit_interval,
        default=None,
        help="unknown map space: 1 occupied (default), 0 free (outside a camera's view: people leave)",
    )
    p.add_argument("--origin", type=options.pair, help="grid origin x,y in metres of a CLiFF-map (default: the map's)")
    p.add_argument("--cell", type=options.positive, help="grid cell of a CLiFF-map, metres (default 1)")
    p.add_argument("--seed", type=_seed, default=None, help="random seed, 0 to 2^32 - 1 (default 0)")
    p.add_argument("--out", required=True, help="folder to write predictions.csv, table.md, table.json, futures.png")
    return p


def _whole(text: str) -> int:
    try:
        value = options.to_int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = options.to_int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be a whole number from 0 to 2^32 - 1, got {text!r}")
    return value


BYTES_PER_POINT = 540  # a future's point: peak memory grew 513 B a point from 1.8 to 5.4 million (CPU, with its CSV)


def _check_memory(args, people: int, steps: int) -> None:
    """ConfigError, before any work, when people x samples x steps would need more than half the free memory."""
    from bff_jax._system import check_memory

    check_memory(
        float(people) * (1 if args.cvm else args.samples) * steps * BYTES_PER_POINT,
        f"--horizon {args.horizon:g} s, --samples {args.samples}, --dt {args.dt or 'of the tracks'}: "
        f"{people:,} people x {steps:,} steps",
        "predict fewer futures, a shorter horizon or longer steps",
        ConfigError,
    )


def _warn_walled_in(args, occupancy, start) -> None:
    """Warn when no person starts on --map, or people start on its blocked pixels (their futures walk out of
    them freely)."""
    import numpy as np

    from bff_jax.predict.rollout import blocked_pixels

    row, col, on = (np.asarray(a) for a in occupancy.grid.cell_index(start[:, 0], start[:, 1]))
    if not on.any():
        x0, x1, y0, y1 = occupancy.grid.extent
        warnings.warn(
            f"--map {args.map}: no person starts on it (map x {x0:g}..{x1:g}, y {y0:g}..{y1:g}); its walls bound "
            "nothing (is it the tracks' map and frame?)",
            stacklevel=2,
        )
        return
    walled = on & blocked_pixels(occupancy, args.unknown)[row, col]
    if walled.any():
        warnings.warn(
            f"--map {args.map}: {int(walled.sum()):,} of {len(start):,} people start on occupied "
            f"{'or unknown ' if args.unknown >= 0.5 else ''}pixels; their futures walk out of walls freely "
            "(is it the tracks' map and frame?)",
            stacklevel=2,
        )


def outputs(args) -> list[Path]:
    """The files `bff predict` writes into --out."""
    return [Path(args.out) / name for name in OUTPUT_FILES]


def _map_of(args, occupancy):
    """(probabilities, grid, concentration or None) of --model."""
    import numpy as np

    from bff_jax.cliff_maps import cliff_to_grid
    from bff_jax.io.cliff import read_cliff
    from bff_jax.io.model_file import load_model

    if Path(args.model).suffix.lower() in (".xml", ".csv"):
        if occupancy is None:
            raise ConfigError(f"--model {args.model}: a CLiFF-map needs --map for its grid")
        grid = options.map_grid(occupancy, args, 1.0 if args.cell is None else args.cell)
        return cliff_to_grid(read_cliff(args.model), grid), grid, None
    given = [f"--{o}" for o in ("origin", "cell") if getattr(args, o) is not None]
    if given:
        raise ConfigError(f"{', '.join(given)}: only for a CLiFF-map --model; {args.model} has its own grid")
    model = load_model(args.model)
    p = model.modelled_probabilities()  # a cell the network skipped has a model only where someone was observed
    concentration = np.asarray(model.dirichlet.n_observations() + model.dirichlet.alpha, np.float64)
    return p, model.grid, np.broadcast_to(concentration, model.grid.shape)


DEFAULTS = {"beta": CHOSEN_BETA, "sharpen": CHOSEN_SHARPEN, "lookup": "cells", "walls": "resample", "unknown": 1.0}
DEFAULTS |= {"samples": 20, "seed": 0}
MAP_ONLY: tuple[str, ...] = ("lookup", "radius", "choose", "within", "confidence_half", "cell", "origin", "beta")
MAP_ONLY += ("sharpen", "walls", "unknown")
SAMPLED = ("samples", "seed")  # constant velocity has one future, drawn from nothing


def _settle(args) -> None:
    """ConfigError for options that do nothing in this run (map options with --cvm, walls without --map, the
    other --lookup's); then the defaults of those left out."""
    given = [o for o in MAP_ONLY if getattr(args, o) is not None]
    if args.cvm and given:
        raise ConfigError(f"{', '.join(_flag(o) for o in given)}: not with --cvm (constant velocity reads no map)")
    sampled = [o for o in SAMPLED if getattr(args, o) is not None]
    if args.cvm and sampled:
        raise ConfigError(f"{', '.join(_flag(o) for o in sampled)}: not with --cvm (constant velocity has one future)")
    if args.map is None:
        without = [o for o in ("walls", "unknown") if getattr(args, o) is not None]
        if without:
            raise ConfigError(f"{', '.join(_flag(o) for o in without)}: only with --map (the walls they are about)")
    if args.unknown is not None and args.walls == "none":
        raise ConfigError("--unknown: not with --walls none (no pixel blocks a future then)")
    if args.unknown not in (None, 0.0, 1.0):
        raise ConfigError(
            f"--unknown: 0 or 1 for the walls a future meets (a pixel blocks or not), got {args.unknown:g}"
        )
    for option, value in DEFAULTS.items():
        if getattr(args, option) is None:
            setattr(args, option, value)
    if args.cvm:
        args.samples, args.seed = 1, None  # as table.json records the run
    else:
        _check_lookup(args)


def _flag(option: str) -> str:
    return "--" + option.replace("_", "-")


def _check_lookup(args) -> None:
    """ConfigError for options of the other --lookup."""
    if args.lookup == "locations":
        given = [f"--{o.replace('_', '-')}" for o in ("within", "confidence_half") if getattr(args, o) is not None]
        if given:
            raise ConfigError(f"{', '.join(given)}: only with --lookup cells (a location's mixture has no bins)")
    else:
        given = [f"--{o}" for o in ("radius", "choose") if getattr(args, o) is not None]
        if given:
            raise ConfigError(f"{', '.join(given)}: only with --lookup locations")


def _locations_of(args, occupancy):
    """(`CliffMotionMap` of --model, the CLiFF-map it steps on) for --lookup locations."""
    import numpy as np

    from bff_jax.cliff_maps import cliff_from_probabilities, location_spacing
    from bff_jax.io.cliff import read_cliff
    from bff_jax.predict.rollout import cliff_motion_map

    if Path(args.model).suffix.lower() in (".xml", ".csv"):
        given = [f"--{o}" for o in ("origin", "cell") if getattr(args, o) is not None]
        if given:
            raise ConfigError(f"{', '.join(given)}: not with --lookup locations (the CLiFF-map's own locations)")
        cliff = read_cliff(args.model)
    else:
        p, grid, concentration = _map_of(args, occupancy)
        cliff = cliff_from_probabilities(p, grid, evidence=concentration)
    if args.choose == "observed" and not np.isfinite(np.asarray(cliff.observation_ratio, float)).any():
        raise ConfigError(
            f"--choose observed: {args.model} has no observation ratios (a mod_ros XML keeps none), so every step "
            "would take the nearest location: leave --choose out or give --choose nearest"
        )
    radius = float(args.radius if args.radius is not None else location_spacing(cliff))
    mod = cliff_motion_map(cliff, radius, occupancy, args.unknown, args.choose or "observed", args.sharpen)
    return mod, cliff, radius


def _check_reach(args, cliff, radius: float, cases) -> None:
    """ConfigError unless some people start within `radius` of a location with a model."""
    import numpy as np

    from bff_jax.cliff_maps import nearest_locations

    found = nearest_locations(cliff, cases.start[:, 0], cases.start[:, 1], radius) >= 0
    if not found.any():
        lx, ly = np.asarray(cliff.xy).T
        raise ConfigError(
            f"--model {args.model}: no person starts within --radius {radius:g} m of a location with a model "
            f"(locations x {lx.min():g}..{lx.max():g}, y {ly.min():g}..{ly.max():g}); is it the tracks' frame?"
        )
    print(f"--model {args.model}: {found.mean():.0%} of the people start within {radius:g} m of a location")


def _check_overlap(args, p, grid, cases) -> None:
    """ConfigError unless some people start in a cell with a model (a map in another frame predicts nothing)."""
    import numpy as np

    row, col, inside = grid.cell_index(cases.start[:, 0], cases.start[:, 1])
    modelled = np.asarray(inside) & (p.sum(-1)[np.asarray(row), np.asarray(col)] > 0)
    if not modelled.any():
        x0, x1, y0, y1 = grid.extent
        raise ConfigError(
            f"--model {args.model}: no person starts in a cell with a model (grid x {x0:g}..{x1:g}, "
            f"y {y0:g}..{y1:g}); is it the tracks' frame?"
        )
    print(f"--model {args.model}: {modelled.mean():.0%} of the people start in a cell with a model")


def run(args) -> list[Path]:
    import jax
    import numpy as np

    from bff_jax import plots
    from bff_jax.io.maps import read_ros_map
    from bff_jax.predict.rollout import concentration_confidence, constant_velocity, motion_map, rollout
    from bff_jax.predict.scores import (
        displacement_errors,
        horizon_steps,
        markdown_table,
        prediction_cases,
        sampling_interval,
        summary_table,
    )

    _settle(args)
    occupancy = read_ros_map(args.map) if args.map else None
    tracks = options.read_tracks(args)
    options.warn_time_unit(args, tracks, "its steps and horizons are seconds")
    try:
        dt = args.dt if args.dt is not None else sampling_interval(tracks)
    except InputError as err:
        raise InputError(f"--tracks {args.tracks}: {err} with --dt") from None
    if args.horizon < dt:
        raise ConfigError(f"--horizon {args.horizon:g}: shorter than one step of {dt:g} s")
    steps = args.horizon / dt
    if not steps < 1e9:
        raise ConfigError(f"--horizon {args.horizon:g} s in steps of {dt:.3g} s: {steps:.3g} steps, too many")
    if abs(steps - round(steps)) > 1e-6 * steps:
        warnings.warn(
            f"--horizon {args.horizon:g} s is {steps:.4g} steps of {dt:.3g} s: predicting {int(steps)} "
            f"({int(steps) * dt:.4g} s)",
            stacklevel=1,
        )
    _check_memory(args, len(np.unique(tracks.person_id)), round(steps))
    try:
        cases = prediction_cases(tracks, args.observe, args.horizon, dt)
    except InputError as err:
        raise InputError(f"--tracks {args.tracks}: {err}") from None
    steps = cases.truth.shape[1]
    unknown = f"; {cases.unknown_velocity:,} of them for an unknown velocity" if cases.unknown_velocity else ""
    print(
        f"{args.tracks}: {len(cases):,} people to predict, {cases.skipped:,} left out (too short, or standing"
        f"{unknown}); {steps} steps of {dt:.3g} s"
    )
    reached = np.flatnonzero(cases.valid.any(0))
    if reached.size and reached[-1] + 1 < steps:
        warnings.warn(
            f"--horizon {args.horizon:g}: no person's truth reaches past {(reached[-1] + 1) * dt:.4g} s; the "
            f"{steps - reached[-1] - 1:,} steps beyond are predicted and never scored (a shorter --horizon?)",
            stacklevel=1,
        )
    if args.cvm:
        if args.unmapped != "walk":
            raise ConfigError("--unmapped: constant velocity has no map to leave; leave it out with --cvm")
        method = "constant velocity"
        predicted = constant_velocity(cases.start, cases.speed, cases.heading, steps, dt)
    else:
        method = f"map {Path(args.model).name}"
        if args.lookup == "locations":
            mod, cliff, radius = _locations_of(args, occupancy)
            _check_reach(args, cliff, radius, cases)
        else:
            p, grid, concentration = _map_of(args, occupancy)
            _check_overlap(args, p, grid, cases)
            confidence = None
            if args.confidence_half is not None:
                if concentration is None:
                    raise ConfigError("--confidence-half: a CLiFF-map has no concentration; leave it out")
                confidence = concentration_confidence(concentration, args.confidence_half)
            try:
                mod = motion_map(p, grid, occupancy, args.unknown, confidence, args.sharpen)
            except InputError as err:
                raise InputError(f"--model {args.model}: {err}") from None
        if occupancy is not None:
            _warn_walled_in(args, occupancy, cases.start)
        predicted = np.asarray(
            rollout(
                jax.random.key(args.seed),
                mod,
                cases.person_id,
                cases.start,
                cases.speed,
                cases.heading,
                steps=steps,
                samples=args.samples,
                dt=dt,
                beta=args.beta,
                within=args.within or "uniform",
                walls=args.walls,
                unmapped=args.unmapped,
            )
        )
        if args.unmapped == "end":
            ended = np.isnan(predicted[:, :, -1, 0]).mean()
            print(f"--unmapped end: {ended:.0%} of the futures left the map's model before {args.horizon:g} s")
    horizons = horizon_steps((*REPORTED, args.horizon), dt, steps)
    table = summary_table({method: displacement_errors(predicted, cases.truth)}, cases.valid, horizons)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [_write_csv(out / OUTPUT_FILES[0], cases, predicted, dt)]
    text = f"# {method} on {args.tracks}\n\n" + markdown_table(table, "mean") + "\n" + markdown_table(table, "best")
    written.append(_write_text(out / OUTPUT_FILES[1], text))
    record = {
        "method": method,
        "settings": {k: v for k, v in vars(args).items() if k not in ("module", "func")},
        "dt": dt,
        "people": len(cases),
        "left_out": cases.skipped,
        "left_out_unknown_velocity": cases.unknown_velocity,
        "table": {m: {f"{h:g}": row for h, row in rows.items()} for m, rows in table.items()},
    }
    if not any(row["pairs"] for rows in table.values() for row in rows.values()):
        warnings.warn(
            f"--tracks {args.tracks}: no person has a score at any horizon (no truth that far, or every future "
            "ended): the tables are empty",
            stacklevel=2,
        )
    written.append(_write_text(out / OUTPUT_FILES[2], json.dumps(_nulls(record), indent=1, default=str) + "\n"))
    shown = np.argsort(-cases.valid.sum(1), kind="stable")[:FIGURE_PEOPLE]
    observed = np.concatenate([cases.observed, cases.start[:, None]], axis=1)
    truth = np.concatenate([cases.start[:, None], cases.truth], axis=1)
    fig = plots.futures_figure(
        occupancy,
        observed[shown],
        truth[shown],
        predicted[shown],
        [f"person {cases.person_id[i]}" for i in shown],
    )
    written.append(plots.save_figure(fig, out / OUTPUT_FILES[3]))
    print(text)
    return written


def _nulls(value):
    """The record with NaN (a horizon nobody reaches) as null: strict JSON."""
    if isinstance(value, dict):
        return {k: _nulls(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nulls(v) for v in value]
    if isinstance(value, float) and value != value:
        return None
    return value


def _write_csv(path: Path, cases, predicted, dt: float) -> Path:
    import numpy as np

    from bff_jax._files import atomic_path

    people, samples, steps, _ = predicted.shape
    person = np.repeat(cases.person_id, samples * steps)  # int64: ids past 2^53 stay exact
    sample = np.tile(np.repeat(np.arange(samples), steps), people)
    step = np.tile(np.arange(1, steps + 1), people * samples)
    time = np.repeat(cases.t0, samples * steps) + dt * step
    xy = predicted.reshape(-1, 2)
    kept = np.isfinite(xy[:, 0])  # a future that ended (--unmapped end) has no later rows
    columns = [("%d", person), ("%d", sample), ("%d", step), ("%.3f", time), ("%.4f", xy[:, 0]), ("%.4f", xy[:, 1])]
    text = [np.char.mod(fmt, values[kept]) for fmt, values in columns]
    lines = text[0]
    for column in text[1:]:
        lines = np.char.add(np.char.add(lines, ","), column)
    with atomic_path(path) as tmp:
        tmp.write_text("person_id,sample,step,time,x,y\n" + "".join(f"{line}\n" for line in lines.tolist()))
    return path


def _write_text(path: Path, text: str) -> Path:
    from bff_jax._files import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path
