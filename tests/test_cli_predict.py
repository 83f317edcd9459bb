"""`bff predict` and the CLiFF-map export it reads: files, tables and the errors users hit."""

import csv
import json
import shlex
import warnings

import numpy as np
import pytest

from bff_jax import pretrained, testing
from bff_jax.cli import main as cli
from bff_jax.cliff_maps import cliff_to_grid
from bff_jax.io.cliff import read_cliff
from bff_jax.io.model_file import load_model

PRIORS = pretrained.load("sim-mall").checkpoint(1.0)


def bff(command: str) -> int:
    return cli.main(shlex.split(command))


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    data = testing.write_tiny_layout(tmp_path_factory.mktemp("predict"), people=30)
    kth = data / "KTH_track"
    prior = data / "prior_free.npz"
    assert bff(f"prior --map {kth}/map.yaml --checkpoint {PRIORS} --resolution 1.0 --cells free --out {prior}") == 0
    post = data / "posterior.npz"
    assert bff(f"update --prior {prior} --tracks {kth}/kth_trajectory_data.csv --out {post}") == 0
    return kth / "map.yaml", kth / "kth_trajectory_data.csv", prior, post


def test_predict_writes_futures_tables_and_a_figure(layout, tmp_path, capsys):
    occupancy, tracks, prior, _ = layout
    out = tmp_path / "bff"
    args = f"--tracks {tracks} --observe 4 --horizon 3 --samples 5 --dt 0.5"
    assert bff(f"predict --model {prior} --map {occupancy} {args} --out {out}") == 0
    text = capsys.readouterr().out
    assert "people to predict" in text and "| 1 s | 2.5 s | 3 s |" in text
    with open(out / "predictions.csv") as f:
        rows = list(csv.reader(f))
    record = json.loads((out / "table.json").read_text())
    people = record["people"]
    assert rows[0] == ["person_id", "sample", "step", "time", "x", "y"] and len(rows) == 1 + people * 5 * 6
    assert {int(r[1]) for r in rows[1:]} == set(range(5)) and {int(r[2]) for r in rows[1:]} == set(range(1, 7))
    row = record["table"][f"map {prior.name}"]["3"]
    assert row["pairs"] <= people and 0 < row["ade_best"] <= row["ade_mean"] and row["fde_best"] <= row["fde_mean"]
    assert (out / "futures.png").stat().st_size > 0 and "| map prior_free.npz |" in (out / "table.md").read_text()
    assert bff(f"predict --cvm {args.replace(' --samples 5', '')} --out {tmp_path / 'cvm'}") == 0
    record = json.loads((tmp_path / "cvm" / "table.json").read_text())
    cvm = record["table"]["constant velocity"]["3"]
    assert cvm["ade_mean"] == cvm["ade_best"] and cvm["pairs"] == row["pairs"]  # one future, the same people
    assert record["settings"]["samples"] == 1 and record["settings"]["seed"] is None


def test_predict_reads_a_cliff_map_on_the_maps_grid(layout, tmp_path, capsys):
    occupancy, tracks, prior, _ = layout
    cliff = tmp_path / "m.csv"
    assert bff(f"export {prior} --to cliff-csv --out {cliff}") == 0
    args = f"--tracks {tracks} --observe 4 --horizon 2 --samples 3 --dt 0.5"
    assert bff(f"predict --model {cliff} --map {occupancy} {args} --out {tmp_path / 'c'}") == 0
    assert (tmp_path / "c" / "table.json").is_file()
    capsys.readouterr()
    assert bff(f"predict --model {cliff} {args} --out {tmp_path / 'd'}") == 2
    assert "a CLiFF-map needs --map for its grid" in capsys.readouterr().err
    assert bff(f"predict --model {cliff} --map {occupancy} --confidence-half 5 {args} --out {tmp_path / 'd'}") == 2
    assert "--confidence-half: a CLiFF-map has no concentration" in capsys.readouterr().err
    xml = tmp_path / "m.xml"
    assert bff(f"export {prior} --to cliff-xml --out {xml}") == 0
    capsys.readouterr()
    locations = f"--model {xml} --map {occupancy} --lookup locations {args}"
    assert bff(f"predict {locations} --choose observed --out {tmp_path / 'd'}") == 2
    assert "--choose observed: " in capsys.readouterr().err  # the XML keeps no observation ratios
    assert not (tmp_path / "d").exists()
    assert bff(f"predict {locations} --out {tmp_path / 'x'}") == 0  # left out: the nearest, as the client does


def test_predict_steps_as_the_client_over_locations(layout, tmp_path, capsys):
    occupancy, tracks, _, post = layout
    cliff = tmp_path / "seen.csv"
    assert bff(f"export {post} --to cliff-csv --cells observed --out {cliff}") == 0
    args = f"--tracks {tracks} --observe 4 --horizon 3 --samples 5 --dt 0.5 --lookup locations --unmapped end"
    assert bff(f"predict --model {cliff} {args} --radius 0.75 --out {tmp_path / 'file'}") == 0  # no --map needed
    assert "of the people start within 0.75 m of a location" in capsys.readouterr().out
    assert bff(f"predict --model {post} --map {occupancy} {args} --choose nearest --out {tmp_path / 'model'}") == 0
    for folder in ("file", "model"):
        rows = np.loadtxt(tmp_path / folder / "predictions.csv", delimiter=",", skiprows=1)
        assert rows.shape[1] == 6 and np.isfinite(rows).all()
        record = json.loads((tmp_path / folder / "table.json").read_text())
        assert record["settings"]["lookup"] == "locations" and record["table"]
    assert json.loads((tmp_path / "model" / "table.json").read_text())["settings"]["choose"] == "nearest"
    capsys.readouterr()
    for extra, message in (
        ("--within centre", "--within: only with --lookup cells"),
        ("--confidence-half 4", "--confidence-half: only with --lookup cells"),
        ("--cell 2", "--cell: not with --lookup locations"),
    ):
        assert bff(f"predict --model {cliff} {args} {extra} --out {tmp_path / 'bad'}") == 2
        assert message in capsys.readouterr().err
    cells = f"--tracks {tracks} --observe 4 --horizon 3 --dt 0.5"
    assert bff(f"predict --model {post} {cells} --radius 1 --out {tmp_path / 'bad'}") == 2
    assert "--radius: only with --lookup locations" in capsys.readouterr().err
    assert bff(f"predict --model {cliff} {args} --radius 0.01 --out {tmp_path / 'bad'}") == 2
    assert "no person starts within --radius 0.01 m of a location" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_futures_end_where_the_map_ends_with_unmapped_end(layout, tmp_path, capsys):
    occupancy, tracks, _, post = layout
    cliff = tmp_path / "seen.csv"  # only the cells people were seen in: much of the room has no model
    assert bff(f"export {post} --to cliff-csv --cells observed --out {cliff}") == 0
    args = f"--model {cliff} --map {occupancy} --tracks {tracks} --observe 4 --horizon 3 --samples 5 --dt 0.5"
    assert bff(f"predict {args} --out {tmp_path / 'walk'}") == 0
    assert bff(f"predict {args} --unmapped end --out {tmp_path / 'end'}") == 0
    assert "of the futures left the map's model before 3 s" in capsys.readouterr().out
    walk, end = (np.loadtxt(tmp_path / d / "predictions.csv", delimiter=",", skiprows=1) for d in ("walk", "end"))
    assert len(end) < len(walk) and np.isfinite(end).all()
    ended = json.loads((tmp_path / "end" / "table.json").read_text())["table"][f"map {cliff.name}"]
    walked = json.loads((tmp_path / "walk" / "table.json").read_text())["table"][f"map {cliff.name}"]
    assert ended["3"]["pairs"] <= walked["3"]["pairs"] and ended["1"]["ade_mean"] > 0
    assert bff(f"predict --cvm --tracks {tracks} --unmapped end --out {tmp_path / 'cvm'}") == 2
    assert "--unmapped: constant velocity has no map" in capsys.readouterr().err


def test_predict_refuses_bad_input_and_leaves_nothing(layout, tmp_path, capsys):
    occupancy, tracks, prior, _ = layout
    base = f"predict --model {prior} --map {occupancy} --tracks {tracks}"
    assert bff(f"{base} --observe 500 --out {tmp_path / 'o'}") == 2
    assert "no person passes the filter (observe 500" in capsys.readouterr().err
    assert bff(f"{base} --out {prior}") == 2
    assert "not a folder" in capsys.readouterr().err
    assert bff(f"{base} --horizon 0.1 --dt 0.5 --out {tmp_path / 'o'}") == 2
    assert "--horizon 0.1: shorter than one step of 0.5 s" in capsys.readouterr().err
    far = tmp_path / "far.csv"  # the same people 10 km away: no cell of the map under them
    far.write_text(
        "".join(
            f"{float(t) + 1e4 if i in (2, 3) else t}," if i < 5 else f"{t}\n"
            for line in tracks.read_text().splitlines()[1:]
            for i, t in enumerate(line.split(","))
        )
    )
    assert bff(f"predict --model {prior} --tracks {far} --out {tmp_path / 'o'}") == 2
    assert "no person starts in a cell with a model" in capsys.readouterr().err
    for extra, message in (
        ("--samples 0", "must be a whole number >= 1"),
        ("--dt -1", "must be a positive number of seconds"),
        ("--sharpen 0", "must be a number in (0, 100)"),
        ("--walls bounce", "invalid choice: 'bounce'"),
        ("--seed 99999999999999999999", "must be a whole number from 0 to 2^32 - 1"),
    ):
        with pytest.raises(SystemExit):
            bff(f"{base} {extra} --out {tmp_path / 'o'}")
        assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and load_model(prior).kind == "prior"


def test_a_wild_row_is_warned_about_and_every_output_still_written(layout, tmp_path, capsys):
    occupancy, tracks, prior, _ = layout
    lines = tracks.read_text().splitlines()
    t, pid, *_ = lines[5].split(",")
    wild = tmp_path / "wild.csv"  # one row of a person 1e308 m away: past float64 once cells are computed
    wild.write_text("\n".join([*lines[:5], f"{t},{pid},1e308,-1e308,1.0,0.5", *lines[6:]]) + "\n")
    args = f"--tracks {wild} --observe 4 --horizon 3 --samples 2 --dt 0.5"
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # printed by the command, one line each
        assert bff(f"update --prior {prior} --tracks {wild} --out {tmp_path / 'u.npz'}") == 0
        err = capsys.readouterr().err
        assert bff(f"predict --model {prior} --map {occupancy} {args} --out {tmp_path / 'p'}") == 0
        err += capsys.readouterr().err
    assert err.count("bff: warning: ") == 2 and err.count("positions span 1e+308 m") == 2, err  # and no overflow
    assert (tmp_path / "p" / "futures.png").stat().st_size > 0


def test_options_that_would_do_nothing_are_refused_and_empty_tables_warned(layout, tmp_path, capsys):
    occupancy, tracks, prior, _ = layout
    args = f"--tracks {tracks} --observe 4 --horizon 3 --dt 0.5"
    for extra, message in (
        ("--cvm --lookup locations --radius 2", "--lookup, --radius: not with --cvm"),
        ("--cvm --beta 2 --walls stop", "--beta, --walls: not with --cvm"),
        ("--cvm --samples 50 --seed 3", "--samples, --seed: not with --cvm (constant velocity has one future)"),
        ("--cvm --unknown 0", "--unknown: not with --cvm"),
        (f"--model {prior} --walls stop", "--walls: only with --map"),
        (f"--model {prior} --unknown 0", "--unknown: only with --map"),
        (f"--model {prior} --map {occupancy} --walls none --unknown 0", "--unknown: not with --walls none"),
        (f"--model {prior} --map {occupancy} --unknown 0.3", "--unknown: 0 or 1 for the walls a future meets"),
    ):
        assert bff(f"predict {extra} {args} --out {tmp_path / 'o'}") == 2, extra
        assert message in capsys.readouterr().err, extra
    far = tmp_path / "far.yaml"  # the room's map 10 km away: no person starts on it
    far.write_text(f"image: {occupancy.parent / 'map.pgm'}\nresolution: 0.05\norigin: [1.0e4, 1.0e4, 0.0]\n")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"predict --model {prior} --map {far} {args} --out {tmp_path / 'far'}") == 0
    assert "no person starts on it" in capsys.readouterr().err
    short = f"--tracks {tracks} --observe 4 --horizon 300 --dt 0.5"  # nobody's track is 300 s long
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"predict --cvm {short} --out {tmp_path / 'empty'}") == 0
    err = capsys.readouterr().err
    assert "no person has a score at any horizon" not in err  # the short horizons have people
    assert "--horizon 300: no person's truth reaches past " in err  # said before the work
    record = json.loads((tmp_path / "empty" / "table.json").read_text(), parse_constant=lambda c: 1 / 0)
    assert record["table"]["constant velocity"]["300"]["ade_mean"] is None  # null, not NaN: strict JSON


def test_a_horizon_between_steps_says_how_far_it_predicts(layout, tmp_path, capsys):
    _, tracks, _, _ = layout
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"predict --cvm --tracks {tracks} --observe 4 --horizon 1.3 --dt 0.4 --out {tmp_path / 'o'}") == 0
    captured = capsys.readouterr()
    assert "--horizon 1.3 s is 3.25 steps of 0.4 s: predicting 3 (1.2 s)" in captured.err
    assert (
        "3 steps of 0.4 s" in captured.out
        and "1.2" in json.loads((tmp_path / "o" / "table.json").read_text())["table"]["constant velocity"]
    )
    assert bff(f"predict --cvm --tracks {tracks} --observe 4 --horizon 1.2 --dt 0.4 --out {tmp_path / 'w'}") == 0
    assert "steps of 0.4 s: predicting" not in capsys.readouterr().err


def test_times_in_milliseconds_are_warned_about(layout, tmp_path, capsys):
    import dataclasses

    from bff_jax.io.tracks import read_curated_csv, write_curated_csv

    _, tracks, _, _ = layout
    rows = read_curated_csv(tracks, "m")
    ms = write_curated_csv(dataclasses.replace(rows, time=rows.time * 1000), tmp_path / "ms.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert bff(f"predict --cvm --tracks {ms} --observe 4 --horizon 6000 --out {tmp_path / 'o'}") == 0
    assert f"--tracks {ms}: a person's rows are a median of " in capsys.readouterr().err


def test_outputs_that_are_not_regular_files_are_refused_and_large_ids_kept(layout, tmp_path, capsys):
    import os

    _, tracks, _, post = layout
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "elsewhere.csv")
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    for out, kind in ((link, "a link"), (fifo, r"a pipe (FIFO)")):
        assert bff(f"export {post} --out {out}") == 2
        assert f"--out {out}: is {kind}" in capsys.readouterr().err
    assert fifo.is_fifo() and link.is_symlink()
    assert bff(f"curve --prior {post} --tracks {tracks} --out {tmp_path / 'c.png'}") == 2
    assert "a posterior: the curves build BFF from a prior" in capsys.readouterr().err
    lines = tracks.read_text().splitlines()
    big = tmp_path / "big_ids.csv"  # ids past 2^53, where float64 would merge neighbours
    rows = [line.split(",") for line in lines[1:]]
    big.write_text(lines[0] + "\n" + "".join(f"{r[0]},{2**53 + int(r[1])},{','.join(r[2:])}\n" for r in rows))
    assert bff(f"predict --cvm --tracks {big} --observe 4 --horizon 1 --dt 0.5 --out {tmp_path / 'p'}") == 0
    written = {line.split(",")[0] for line in (tmp_path / "p" / "predictions.csv").read_text().splitlines()[1:]}
    assert written <= {str(2**53 + int(r[1])) for r in rows} and len(written) > 1


def test_export_writes_computed_cells_with_their_evidence(layout, tmp_path, capsys):
    occupancy, _, prior, post = layout
    model = load_model(prior)
    computed = np.asarray(model.cells["computed"])
    assert 0 < computed.sum() < computed.size  # `--cells free` left the walls uncomputed
    assert bff(f"export {prior} --to cliff-csv --out {tmp_path / 'p.csv'}") == 0
    assert read_cliff(tmp_path / "p.csv").n_locations == computed.sum()
    assert bff(f"export {prior} --to cliff-csv --cells all --out {tmp_path / 'a.csv'}") == 0
    assert read_cliff(tmp_path / "a.csv").n_locations == computed.size
    assert bff(f"export {prior} --to cliff-csv --cells all --map {occupancy} --out {tmp_path / 'm.csv'}") == 0
    assert "on occupied pixels of --map" in capsys.readouterr().out
    assert read_cliff(tmp_path / "m.csv").n_locations == computed.sum()  # the computed cells are the free ones
    assert bff(f"export {prior} --to cliff-csv --map {occupancy} --out {tmp_path / 'n.csv'}") == 0
    n = int(computed.sum())
    assert (
        f"the {n:,} of {computed.size:,} computed or observed, less the 0 of them on occupied"
        in capsys.readouterr().out
    )
    assert bff(f"export {post} --to cliff-csv --out {tmp_path / 'q.csv'}") == 0
    posterior, written = load_model(post), read_cliff(tmp_path / "q.csv")
    evidence = np.asarray(posterior.dirichlet.n_observations() + posterior.dirichlet.alpha)[computed]
    cx, cy = posterior.grid.cell_centres()
    order = np.lexsort((cx[computed], cy[computed]))
    got = written.observation_ratio[np.lexsort((written.xy[:, 0], written.xy[:, 1]))]
    np.testing.assert_allclose(got, evidence[order] / evidence.sum(), rtol=1e-5)
    assert got.std() > 0  # observed cells stand out
    assert bff(f"export {post} --to cliff-csv --cells observed --out {tmp_path / 'o.csv'}") == 0
    seen = np.asarray(posterior.dirichlet.n_observations()) > 0
    assert 0 < read_cliff(tmp_path / "o.csv").n_locations == seen.sum() < computed.sum()
    assert bff(f"export {prior} --to cliff-csv --cells observed --out {tmp_path / 'n.csv'}") == 2
    assert "holds no observations" in capsys.readouterr().err
    assert bff(f"export {prior} --cells all --out {tmp_path / 'x.csv'}") == 2
    assert "--cells: only with --to cliff-xml or --to cliff-csv" in capsys.readouterr().err


def test_export_writes_the_posterior_with_the_spread_asked_for(layout, tmp_path):
    _, _, prior, post = layout
    sigma = 0.05  # narrow: every bin keeps its mass when read back, so the written map is the posterior's
    assert bff(f"export {post} --to cliff-csv --angle-sigma {sigma} --out {tmp_path / 'q.csv'}") == 0
    written = read_cliff(tmp_path / "q.csv")
    np.testing.assert_allclose(written.cov[..., 0, 0][written.weight > 0], sigma**2, rtol=1e-6)
    posterior, before = load_model(post), load_model(prior)
    grid = posterior.grid
    back = cliff_to_grid(written, grid, radius=grid.resolution / 2)
    computed = np.asarray(posterior.cells["computed"])
    p = np.asarray(posterior.probabilities)
    np.testing.assert_allclose(back[computed], p[computed], atol=1e-4)
    moved = np.abs(p - np.asarray(before.probabilities)).max(-1)[computed]
    assert moved.max() > 0.05  # the update moved some cells: writing the prior would fail the check above
    assert bff(f"export {post} --to cliff-xml --angle-sigma {sigma} --out {tmp_path / 'q.xml'}") == 0
    np.testing.assert_allclose(
        cliff_to_grid(read_cliff(tmp_path / "q.xml"), grid, radius=grid.resolution / 2)[computed], back[computed]
    )


def test_grid_options_are_only_for_a_cliff_map(layout, tmp_path, capsys):
    _, tracks, prior, _ = layout
    assert bff(f"predict --model {prior} --tracks {tracks} --origin=0,0 --cell 2 --out {tmp_path / 'o'}") == 2
    assert "--origin, --cell: only for a CLiFF-map --model" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_track_problems_name_the_tracks_and_the_reason(layout, tmp_path, capsys):
    import dataclasses

    from bff_jax.io.tracks import read_curated_csv, write_curated_csv

    _, tracks, prior, _ = layout
    rows = read_curated_csv(tracks, "m", min_speed=0.0)
    fast = write_curated_csv(dataclasses.replace(rows, velocity=np.full(len(rows), 1e6)), tmp_path / "fast.csv")
    unknown = write_curated_csv(dataclasses.replace(rows, velocity=np.full(len(rows), np.nan)), tmp_path / "nan.csv")
    still = write_curated_csv(dataclasses.replace(rows, time=np.ones(len(rows))), tmp_path / "still.csv")
    for path, message in (
        (fast, f"--tracks {fast}: tracks: {len(rows):,} rows have a velocity of 1000 m/s or more"),
        (unknown, "for an unknown (NaN) velocity in their observed rows"),
        (still, f"--tracks {still}: tracks: no person has two rows at different times; give the step with --dt"),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert bff(f"predict --model {prior} --tracks {path} --out {tmp_path / 'p'}") == 2
        err = capsys.readouterr().err
        assert message in err.splitlines()[-1], err  # the error is the last line (a warning may come first)
    assert not (tmp_path / "p").exists()
