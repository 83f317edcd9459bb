"""Priors on a real lab room no network saw (THÖR3): prior maps over the room, Table I, curves, Fig. 4.

The curves add the room's observations in time order (as a robot collects
them) in small steps (100 by default: the run holds about 2,600 moving
observations). Beside the chosen priors, every shipped prior set gets rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bff_jax import plots, pretrained
from bff_jax.errors import ConfigError
from bff_jax.io import thor
from bff_jax.trajectories import people_seen
from experiments.common import pipeline, scenes
from experiments.common.pipeline import Environment
from experiments.common.rundir import RunDir, choose_priors
from experiments.transfer_thor.config import Config

CLIFF_NOTE = "given; built from THÖR3 runs its source does not name"


def cliff_label(path: str | Path) -> str:
    """The Table I row of a CLiFF-map file of the room."""
    return f"CLiFF-map {Path(path).name} ({CLIFF_NOTE})"


def check_cliffs_of_room(cliff_maps: dict, env: Environment) -> None:
    """ConfigError for a CLiFF-map whose locations mostly lie off the room's map: a map of another place,
    which the rows' label ("built from THÖR3 runs") would misname."""
    x0, x1, y0, y1 = env.occupancy.grid.extent
    for path, cliff in cliff_maps.values():
        xy = np.asarray(cliff.xy)
        on = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        if on.mean() < 0.5:
            raise ConfigError(
                f"cliff: {path}: {on.mean():.0%} of its locations lie on the room's map (x {x0:g}..{x1:g}, "
                f"y {y0:g}..{y1:g} m): a CLiFF-map of another place"
            )


def free_cells(env: Environment) -> np.ndarray:
    """(rows, cols) bool: cells whose centre lies on a free map pixel."""
    cx, cy = env.grid.cell_centres()
    row, col, inside = env.occupancy.grid.cell_index(cx, cy)
    values = env.occupancy.values[np.asarray(row), np.asarray(col)]
    return np.asarray(inside) & (values == 0)


ROOM = "thor3"  # the registry's name of the room scored


def shipped_sets_besides(run: RunDir) -> dict[str, RunDir]:
    """The shipped sets other than `run` that exist and never saw the room, by name; those that did are named."""
    sets = {}
    for name in pretrained.names():
        other = RunDir(pretrained.load(name).folder)
        if other.path.resolve() == run.path.resolve():
            continue
        if ROOM in other.seen_scenes():
            print(f"transfer_thor: {pretrained.PREFIX}{name} left out: it was trained on {ROOM}, the room scored")
            continue
        sets[name] = other
    return sets


def run(config: Config, workdir: Path) -> dict:
    """Map the priors over the room and score them; returns the curves record.

    The network and resolutions come from the priors' run; every other shipped set gets rows too.
    """
    if config.data_dir is None:
        raise ConfigError("data_dir is required: the THÖR folder (--set data_dir=../shared/data/thor)")
    data_dir = config.data_dir
    source_run, chosen = choose_priors(config.priors, latest_run=False, unseen=frozenset({ROOM}))
    cliff_maps = pipeline.read_cliffs(config.cliff)
    config = source_run.settings_for_priors(config)
    print(f"priors: {chosen} ({source_run.path}), trained with the {config.preset} preset")
    room = thor.load_room(data_dir, config.min_speed)
    env = scenes.thor_environment(room, config)
    check_cliffs_of_room(cliff_maps, env)
    out = RunDir(workdir)
    k = config.net.k
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": "THÖR (Rudenko et al., IEEE RA-L 2020)",
        "files": list(room.files),
        "observations": len(room.tracks),
        "dropped_slow": room.tracks.n_slow,
        "dropped_non_finite": room.tracks.n_dropped,
        "min_speed": config.min_speed,
    }
    scene = plots.scene_figure(room.occupancy, room.tracks, env.label)
    written = [plots.save_figure(scene, out.scene_figure_file(room.name))]
    networks = source_run.prior_dirs(config.resolutions)
    chosen_maps = pipeline.map_priors(networks, env, out, k, expected_net=config.net, progress=config.progress)
    maps = dict(chosen_maps)
    for name, other in shipped_sets_besides(source_run).items():
        maps |= pipeline.map_priors(other.prior_dirs(), env, out, k, progress=config.progress, tag=f" {name}")
    curves = pipeline.evaluate(env, maps, config)
    people = people_seen(env.fit.person_id, curves.n)
    record = pipeline.curves_record(env, curves, config, source, maps) | {
        "priors_from": str(source_run.path),
        "people": people.tolist(),
        "order": "time",
        "paper_counterpart": "KTH",
    }
    if cliff_maps:
        record["fixed_models"] = {
            name: pipeline.add_reached(pipeline.cliff_model(c, path, env, cliff_label(path)), curves)
            for name, (path, c) in cliff_maps.items()
        }
    fixed = {cliff_label(path): pipeline.cliff_probabilities(c, env) for path, c in cliff_maps.values()}
    held, part = pipeline.heldout_record(env, maps, config, fixed)
    record |= part
    written.append(out.write_json(out.curves_file(room.name), record))
    written.append(pipeline.heldout_figure({env.name: held}, {env.name: record}, out.heldout_figure_file))
    written.append(pipeline.fig3({env.name: record}, out.fig3_file))
    table = pipeline.write_table(out, {env.name: record})
    written.append(_priors_over_room(env, chosen_maps, out.path / f"priors_{room.name}.png"))
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, maps[best], config, out.fig4_file(room.name))]
    written += [out.prior_map_file(env.name, r) for r in networks]
    print(pipeline.summary(f"transfer_thor: {env.label}", config, source, table, out, written))
    return record


def _priors_over_room(env: Environment, maps: dict, path: Path) -> Path:
    """The chosen priors as arrows, drawn only where the room is free."""
    walkable = free_cells(env)[..., None]
    figure = plots.map_of_dynamics_figure(
        {f"prior {label}/px": np.where(walkable, pm.prior, 0) for label, pm in maps.items()},
        env.grid,
        env.occupancy,
        title=f"{env.label}: the priors where the room is free",
    )
    return plots.save_figure(figure, path)
