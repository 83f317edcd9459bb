"""`bff update --period`: one model per period of the day, each a BFF whose prior is the all-day map."""

from __future__ import annotations

import argparse
import re
import warnings
from pathlib import Path

from bff_jax._system import check_memory
from bff_jax.cli import options
from bff_jax.defaults import HOUR_S
from bff_jax.errors import ConfigError, InputError
from bff_jax.tables import markdown_table

BYTES_PER_PERIOD_BIN = 16  # a period's count, all-day map and temporaries: 14.4 measured (1,440 periods, 5,120 cells)


def add_arguments(p: argparse.ArgumentParser) -> None:
    times = p.add_argument_group("time-of-day maps")
    times.add_argument(
        "--period",
        type=_period_text,
        help="also write one model per period of the day, OUT_<hh>.npz (hour) or OUT_<hhmm>.npz (<N>min), each "
        "a BFF whose prior is the all-day map (the posterior from the tracks outside the period; default: none)",
    )
    times.add_argument(
        "--utc-offset",
        type=options.number(lambda v: -24 < v < 24, "expected hours above -24 and below 24"),
        help="hours added to the tracks' times to get local time (ATC, Unix seconds in UTC: 9; default 0)",
    )
    times.add_argument(
        "--period-alpha",
        type=options.non_negative,
        help="alpha_t of every period (default: fitted by empirical Bayes per period)",
    )


def check_options(args) -> None:
    """--utc-offset and --period-alpha only mean something with --period."""
    if args.period is None:
        extra = [f"--{o.replace('_', '-')}" for o in ("utc_offset", "period_alpha") if getattr(args, o) is not None]
        if extra:
            raise ConfigError(f"{', '.join(extra)}: only with --period")


def _period_seconds(text: str) -> float:
    """Seconds of a --period: "hour" or "<N>min" (N minutes dividing the day)."""
    if text == "hour":
        return HOUR_S
    match = re.fullmatch(r"(\d+)\s*min", text)
    if not match or int(match.group(1)) < 1 or 1440 % int(match.group(1)):
        raise argparse.ArgumentTypeError(
            f"expected hour or <N>min with N dividing the 1440 minutes of a day, got {text!r}"
        )
    return 60.0 * int(match.group(1))


def _period_text(text: str) -> str:
    _period_seconds(text)
    return text


def period_files(args) -> list[tuple[str, Path]]:
    """(local start, file) of every period of --period: OUT_<hh>.npz by the hour, OUT_<hhmm>.npz by minutes."""
    from bff_jax.periods import n_periods

    out, period_s = Path(args.out), _period_seconds(args.period)
    files = []
    for t in range(n_periods(period_s)):
        minutes = round(t * period_s / 60)
        label = f"{minutes // 60:02d}" if args.period == "hour" else f"{minutes // 60:02d}{minutes % 60:02d}"
        files.append((f"{minutes // 60:02d}:{minutes % 60:02d}", out.with_name(f"{out.stem}_{label}{out.suffix}")))
    return files


def with_step(provenance: dict, step: dict) -> dict:
    """A model file's provenance with one more update step."""
    earlier = provenance.get("updates", [])
    return provenance | {"updates": [*(earlier if isinstance(earlier, list) else [earlier]), step]}


def update_periods(args, model, tracks, alpha, step: dict) -> list[Path]:
    """One model per period with observations: Dir(alpha_t x all-day map) updated with the period's counts.

    The all-day map of a period is the --prior file (its counts included)
    updated with the tracks of every other period, at the all-day alpha.
    """
    import numpy as np

    from bff_jax.periods import all_day_maps, period_counts, period_index

    period_s, offset_h = _period_seconds(args.period), args.utc_offset or 0.0
    try:
        index = period_index(tracks.time, period_s, offset_h * HOUR_S)
    except InputError as err:
        raise InputError(f"--tracks {args.tracks}: {err}") from None
    options.warn_time_unit(args, tracks, f"--period {args.period} counts {period_s:g} s of the time column")
    files = period_files(args)
    check_memory(
        BYTES_PER_PERIOD_BIN * len(files) * model.grid.n_cells * model.k,
        f"--period {args.period}: {len(files):,} periods x {model.grid.n_cells:,} cells x {model.k} directions",
        "a longer --period or larger cells",
        ConfigError,
    )
    q = np.asarray(period_counts(model.grid, tracks.x, tracks.y, tracks.motion_angle, index, len(files), model.k))
    maps = np.asarray(all_day_maps(model.dirichlet.prior, q, alpha, np.asarray(model.dirichlet.counts)), np.float32)
    present = np.flatnonzero(q.sum((1, 2, 3)) > 0)
    alphas = _period_alphas(args, maps[present], q[present])
    written, lines = [], []
    for t, alpha_t in zip(present, alphas):
        start, path = files[t]
        period = {
            "period": args.period,
            "start_local": start,
            "length_s": period_s,
            "utc_offset_h": offset_h,
            "alpha_t": float(alpha_t),
            "alpha_t_fitted": args.period_alpha is None,
            "all_day_map": f"{args.prior} updated with the tracks outside this period, "
            f"alpha {options.alpha_text(alpha)}",
            "observations_on_grid": int(q[t].sum()),
        }
        _save_period(path, model, tracks, index == t, maps[t], q[t], float(alpha_t), step | {"period": period})
        written.append(path)
        lines.append([start, f"{int(q[t].sum()):,}", f"{float(alpha_t):.4g}", path.name])
    how = "fitted by empirical Bayes" if args.period_alpha is None else "given by --period-alpha"
    print(f"--period {args.period} (UTC{offset_h:+g} h): {len(present)} periods with observations; alpha_t {how}")
    print(markdown_table(["period (local)", "observations", "alpha_t", "file"], lines), end="")
    warn_stale(Path(args.out), written)
    return written


def _period_alphas(args, maps, q):
    """alpha_t of each period with observations: --period-alpha, else empirical Bayes per period."""
    import numpy as np

    from bff_jax.periods import fit_period_alphas

    if args.period_alpha is not None:
        return np.full(len(q), args.period_alpha)
    try:
        return fit_period_alphas(maps, q)
    except InputError as err:
        raise InputError(f"--period {args.period}: cannot fit alpha_t by empirical Bayes: {err}") from None


def _save_period(path: Path, model, tracks, mask, all_day, counts, alpha_t: float, step: dict) -> None:
    from bff_jax.dirichlet import DirichletMap
    from bff_jax.effective_counts import people_per_cell
    from bff_jax.io.model_file import save_model

    people = people_per_cell(model.grid, tracks.person_id[mask], tracks.x[mask], tracks.y[mask])
    dirichlet = DirichletMap.create(all_day / all_day.sum(-1, keepdims=True), alpha_t, counts)
    kept = {name: model.cells[name] for name in ("computed",) if name in model.cells}  # where the network ran
    save_model(path, dirichlet, model.grid, with_step(model.provenance, step), cells=kept | {"people": people})


def warn_stale(out: Path, written: list[Path]) -> None:
    """Say which period files beside --out this update did not write (they are left as they were)."""
    mine = {path.name for path in written}
    pattern = re.compile(rf"{re.escape(out.stem)}_(\d{{2}}|\d{{4}}){re.escape(out.suffix)}")
    stale = sorted(p.name for p in out.parent.glob("*") if pattern.fullmatch(p.name) and p.name not in mine)
    if not stale:
        return
    if written:
        message = (
            f"--period: {', '.join(stale)} beside --out are not of this update (periods without observations in "
            "--tracks, or of another --period): left as they were"
        )
    else:
        message = (
            f"--out: {', '.join(stale)} beside it are of an earlier update with --period, not of this one: "
            "left as they were"
        )
    warnings.warn(message, stacklevel=1)
