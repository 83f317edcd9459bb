"""`bff plot`: a model's arrows over its map."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from bff_jax._system import check_memory
from bff_jax.cli import options
from bff_jax.errors import InputError


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("plot", help="arrows of a model over its map")
    p.add_argument("model", help="model file (.npz)")
    p.add_argument("--map", help="ROS map YAML drawn under the arrows (default: none, arrows alone)")
    p.add_argument("--out", required=True, type=options.suffixed(".png", "figure"), help="PNG to write")
    p.add_argument(
        "--box",
        type=options.box,
        help="x_min,y_min,x_max,y_max in metres (default: the whole grid; --box=-5,-5,5,5 when x_min is negative)",
    )
    return p


BYTES_PER_CELL = 400  # peak memory per grid cell, measured on 360,000 cells (arrows are drawn in blocks)
BYTES_PER_PIXEL = 80  # and per pixel of --map, drawn beneath them (about 75 measured)


def run(args) -> list[Path]:
    from bff_jax import plots
    from bff_jax.io.maps import read_ros_map
    from bff_jax.io.model_file import load_model

    model = load_model(args.model)
    check_memory(
        BYTES_PER_CELL * model.grid.n_cells, f"a figure of the {model.grid.n_cells:,} cells of {args.model}", ""
    )
    if args.box is not None:
        x0, x1, y0, y1 = model.grid.extent
        bx0, by0, bx1, by1 = args.box
        if bx1 <= x0 or bx0 >= x1 or by1 <= y0 or by0 >= y1:
            raise InputError(
                f"--box {bx0:g},{by0:g},{bx1:g},{by1:g}: lies outside the model's grid "
                f"(x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m)"
            )
        cx, cy = model.grid.cell_centres()
        if not ((cx[0] >= bx0) & (cx[0] <= bx1)).any() or not ((cy[:, 0] >= by0) & (cy[:, 0] <= by1)).any():
            raise InputError(
                f"--box {bx0:g},{by0:g},{bx1:g},{by1:g}: holds no cell centre of the model's grid "
                f"({model.grid.resolution:g} m cells); a larger box?"
            )
        shown = min((min(bx1, x1) - max(bx0, x0)) / (bx1 - bx0), (min(by1, y1) - max(by0, y0)) / (by1 - by0))
        if shown < 0.01:
            warnings.warn(
                f"--box {bx0:g},{by0:g},{bx1:g},{by1:g}: the model's grid fills {100 * shown:.2g} % of its width or "
                f"height (grid x {x0:g} to {x1:g}, y {y0:g} to {y1:g} m): its arrows will be too small to see",
                stacklevel=2,
            )
    occupancy = read_ros_map(args.map) if args.map else None
    if occupancy is not None:
        pixels = occupancy.values.size
        check_memory(
            BYTES_PER_CELL * model.grid.n_cells + BYTES_PER_PIXEL * pixels,
            f"a figure of the {model.grid.n_cells:,} cells of {args.model} over the {pixels:,} pixels of {args.map}",
            "",
        )
        options.warn_if_apart(args.map, occupancy, model.grid)
    fig = plots.map_of_dynamics_figure(
        {f"{Path(args.model).name} ({model.kind})": model.probabilities}, model.grid, occupancy, box=args.box
    )
    return [plots.save_figure(fig, args.out)]
