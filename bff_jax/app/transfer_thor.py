"""Priors on a real lab room no network saw (THÖR3): prior maps over the room, Table I, curves, Fig. 4.

The curves add the room's observations in time order (as a robot collects
them) in small steps (100 by default: the run holds about 2,600 moving
observations). Beside the chosen priors, every shipped prior set gets rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bff_jax import plots
from bff_jax.app import pipeline
from bff_jax.app.pipeline import Environment
from bff_jax.app.rundir import RunDir, choose_priors, installed_sets, pretrained
from bff_jax.app.settings import Settings
from bff_jax.io import datasets, thor
from bff_jax.trajectories import people_seen

DEFAULT_OUT = Path("runs/transfer_thor")
DEFAULT_CHUNK = 100
CLIFF_NOTE = "given; built from THÖR3 runs its source does not name"


def cliff_label(path: str | Path) -> str:
    """The Table I row of a CLiFF-map file of the room."""
    return f"CLiFF-map {Path(path).name} ({CLIFF_NOTE})"


def environment(room: thor.Room, settings: Settings) -> Environment:
    """The room as an environment: grid from the map's origin, models from the first n in time order."""
    grid = datasets.floor_field_grid(room.occupancy, room.occupancy.origin, settings.grid_resolution)
    label = f"{room.name.upper().replace('THOR', 'THÖR')} (real lab room, unseen)"
    return Environment(room.name, label, room.occupancy, grid, room.tracks, room.tracks)


def free_cells(env: Environment) -> np.ndarray:
    """(rows, cols) bool: cells whose centre lies on a free map pixel."""
    cx, cy = env.grid.cell_centres()
    row, col, inside = env.occupancy.grid.cell_index(cx, cy)
    values = env.occupancy.values[np.asarray(row), np.asarray(col)]
    return np.asarray(inside) & (values == 0)


def shipped_sets_besides(run: RunDir) -> dict[str, RunDir]:
    """The shipped sets other than `run` that exist, by name."""
    sets = {}
    for name in installed_sets():
        other = pretrained(name)
        if other.has_trained_priors() and other.path.resolve() != run.path.resolve():
            sets[name] = other
    return sets


def run(
    settings: Settings,
    workdir: str | Path,
    data_dir: str | Path,
    priors: str | Path | None = None,
    preset_given: bool = False,
    progress: bool = True,
    cliffs: Sequence[str | Path] = (),
) -> dict:
    """Map the priors over the room and score them; returns the curves record.

    Args:
      settings: evaluation settings; network and resolutions come from the priors' run.
      workdir: the results folder.
      data_dir: a THÖR folder (`bff_jax.io.thor`).
      priors: a run folder or `pretrained:<name>` (default: the shipped set
        of `rundir.default_pretrained`).
      preset_given: the user chose the preset; a network other than the priors' is then refused.
      cliffs: CLiFF-map files (XML or CSV) of the room, each a Table I row.
    """
    source_run, chosen = choose_priors(priors, latest_run=False)
    cliff_maps = pipeline.read_cliffs(cliffs)
    settings = source_run.settings_for_priors(settings, preset_given)
    print(f"priors: {chosen} ({source_run.path}), trained with the {settings.preset} preset")
    room = thor.load_room(data_dir, settings.min_speed)
    env = environment(room, settings)
    out = RunDir(Path(workdir))
    k = settings.net.k
    source = {
        "kind": "real",
        "path": str(data_dir),
        "dataset": "THÖR (Rudenko et al., IEEE RA-L 2020)",
        "files": list(room.files),
        "observations": len(room.tracks),
        "dropped_slow": room.tracks.n_slow,
        "dropped_non_finite": room.tracks.n_dropped,
        "min_speed": settings.min_speed,
    }
    scene = plots.scene_figure(room.occupancy, room.tracks, env.label)
    written = [plots.save_figure(scene, out.scene_figure_file(room.name))]
    networks = source_run.prior_dirs(settings.resolutions)
    maps = pipeline.map_priors(networks, env, out, k, expected_net=settings.net, progress=progress)
    chosen_maps = dict(maps)
    for name, other in shipped_sets_besides(source_run).items():
        maps |= pipeline.map_priors(other.prior_dirs(), env, out, k, progress=progress, tag=f" {name}")
    curves = pipeline.evaluate(env, maps, settings)
    people = people_seen(env.fit.person_id, curves.n)
    record = pipeline.curves_record(env, curves, settings, source, maps) | {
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
    written.append(out.write_json(out.curves_file(room.name), record))
    written.append(pipeline.fig3({env.name: record}, out.fig3_file))
    table = pipeline.write_table(out, {env.name: record})
    walkable = free_cells(env)[..., None]
    over_room = plots.map_of_dynamics_figure(
        {f"prior {label}/px": np.where(walkable, pm.prior, 0) for label, pm in chosen_maps.items()},
        env.grid,
        env.occupancy,
        title=f"{env.label}: the priors where the room is free",
    )
    written.append(plots.save_figure(over_room, out.path / f"priors_{room.name}.png"))
    best = pipeline.best_prior(curves)
    written += [*out.table_files, pipeline.fig4(env, best, maps[best], settings, out.fig4_file(room.name))]
    written += [out.prior_map_file(env.name, r) for r in networks]
    print(pipeline.summary(f"transfer_thor: {env.label}", settings, source, table, out, written))
    return record
