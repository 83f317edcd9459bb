"""CLiFF-maps: the readers, the bin integration, the map onto a grid, the export round trip."""

import dataclasses
import itertools
import math
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import ON_CI, loop_bin

from bff_jax import cliff_maps as cm
from bff_jax.cliff_maps import CliffMap
from bff_jax.grid import Grid
from bff_jax.io import atc_hourly
from bff_jax.io.cliff import read_cliff, read_cliff_csv, read_cliff_xml, write_cliff_csv, write_cliff_xml
from bff_jax.likelihood import likelihood_report

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CLIFF = SHARED / "cliff"
needs_cliff = pytest.mark.skipif(not ON_CI and not CLIFF.is_dir(), reason="../shared/data/cliff is not here")

ROW = "1.5,2.5,0.5,1.1,0.2,0.01,0.01,0.3,{w},1,0.25"
XML_LOCATION = """<location><id>{i}</id><pose><x>{x}</x><y>{y}</y></pose>{dists}</location>"""
XML_DIST = (
    "<distribution><P>{w}</P><M><th>{th}</th><r>1.2</r></M><Cov><e_11>{v}</e_11><e_12>0</e_12>"
    "<e_21>0</e_21><e_22>0.1</e_22></Cov></distribution>"
)


def xml_map(locations: str) -> str:
    return f"<?xml version='1.0'?><map><parameters><step>1</step></parameters><locations>{locations}</locations></map>"


def numeric_bins(mean, variance, k, points=200_001):
    """Bin masses of a wrapped normal by the trapezoid rule over the circle, its density summed over 40 wraps."""
    t = np.linspace(-math.pi / k, 2 * math.pi - math.pi / k, points)
    sigma = math.sqrt(variance)
    density = sum(np.exp(-0.5 * ((t - mean + 2 * math.pi * w) / sigma) ** 2) for w in range(-40, 41)) / (
        sigma * math.sqrt(2 * math.pi)
    )
    edges = np.searchsorted(t, -math.pi / k + np.arange(k + 1) * 2 * math.pi / k)
    return np.array([np.trapezoid(density[a : b + 1], t[a : b + 1]) for a, b in itertools.pairwise(edges)])


@pytest.mark.parametrize(("mean", "variance"), [(0.0, 0.05), (0.3, 0.5), (2.0, 2.0), (-1.0, 9.0), (6.0, 0.001)])
def test_wrapped_normal_bins_match_numerical_integration(mean, variance):
    got = np.asarray(cm.wrapped_normal_bins(np.float32(mean), np.float32(variance), 8))
    assert got.shape == (8,) and got.dtype == np.float32
    np.testing.assert_allclose(got, numeric_bins(mean, variance, 8), atol=2e-5)


def test_wrapped_normal_bins_batch_point_mass_and_huge_variance():
    got = np.asarray(
        cm.wrapped_normal_bins(np.array([[0.1, math.pi], [1.0, 0.0]]), np.array([[0.0, 1e6], [1e-4, 0]]), 4)
    )
    assert got.shape == (2, 2, 4)
    np.testing.assert_allclose(got.sum(-1), 1, atol=1e-6)
    np.testing.assert_allclose(got[0, 0], [1, 0, 0, 0], atol=1e-6)  # a point mass lands in its bin
    edges = np.array([-math.pi / 4, math.pi / 4, 3 * math.pi / 4, -3 * math.pi / 4])  # a point mass on an edge
    points = np.asarray(cm.wrapped_normal_bins(edges, 0.0, 4))
    np.testing.assert_array_equal(points.argmax(-1), [loop_bin(a, 4) for a in edges])  # the bin direction_bins says
    np.testing.assert_array_equal(points.max(-1), 1.0)
    np.testing.assert_allclose(got[0, 1], 0.25, atol=1e-6)  # a huge spread is uniform
    assert np.argmax(got[1, 0]) == loop_bin(1.0, 4)
    jitted = jax.jit(lambda m, v: cm.wrapped_normal_bins(m, v, 4))
    np.testing.assert_allclose(jitted(np.float32(1.0), np.float32(1e-4)), got[1, 0], atol=1e-6)


def test_csv_reader_groups_components_by_location(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text(
        "\ufeff"  # a byte-order mark, as some editors write
        + ROW.format(w=0.5)
        + "\n"
        + ROW.replace("0.5,1.1", "2.0,1.3").format(w=0.25)
        + "\n"
        + "0,0,3.0,0.9,0.1,0,0,0.2,1,0.5,0.75\n"
    )
    c = read_cliff_csv(path)
    assert isinstance(c, CliffMap) and c.n_locations == 2 and c.n_components == 3
    assert c.xy.shape == (2, 2) and c.angle.shape == c.weight.shape == c.speed.shape == (2, 2)
    assert c.cov.shape == (2, 2, 2, 2)
    np.testing.assert_allclose(c.xy, [[1.5, 2.5], [0, 0]])
    np.testing.assert_allclose(c.angle, [[0.5, 2.0], [3.0, 0]])
    np.testing.assert_allclose(c.weight, [[0.5, 0.25], [1, 0]])  # as stored; padding weighs 0
    np.testing.assert_allclose(c.cov[0, 0], [[0.2, 0.01], [0.01, 0.3]])
    np.testing.assert_allclose(c.motion_ratio, [1, 0.5])
    np.testing.assert_allclose(c.observation_ratio, [0.25, 0.75])
    leaves = jax.tree_util.tree_leaves(c)
    assert len(leaves) == 7  # a pytree of its arrays
    assert read_cliff(path).n_components == 3


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,2,3\n", "line 1: 3 columns, expected 11"),
        (ROW.format(w=1) + "\nx,2,3,4,5,6,7,8,9,1,1\n", "line 2: not numbers"),
        (ROW.format(w=-0.5), "location x 1.5, y 2.5): weight -0.5 is negative"),
        (ROW.format(w="nan"), "not a finite number"),
        (ROW.replace("0.2,0.01,0.01", "-0.2,0.01,0.01").format(w=1), "a variance is negative"),
        (ROW.replace("0.01,0.01", "0.01,0.02").format(w=1), "not symmetric"),
        (
            ROW.format(w=1) + "\n" + ROW.format(w=1).replace("1,0.25", "1,0.5"),
            "line 2 (location x 1.5, y 2.5): motion_ratio",
        ),
        ("\n\n", "no components"),
        (ROW.format(w=0), "no component has a weight above 0"),
        (ROW.format(w=1).replace("1,0.25", "1.5,0.25"), "must lie in 0..1"),
        (ROW.replace("0.01,0.01", "0.9,0.9").format(w=1), "not positive semi-definite"),
        ("x,y,motion_angle,speed,a,b,c,d,e,f,g\n" + ROW.format(w=1), "line 1: not numbers (a header?"),
        ("x,y,n,p0,p1,p2,p3,p4,p5,p6,p7\n0,0,1,1,0,0,0,0,0,0,0\n", "export's table of probabilities (x, y, n, p0"),
        (ROW.format(w="1_0"), "line 1: not numbers"),
        (ROW.replace("2.5,0.5,1.1", "2.5,270,1.1").format(w=1), "mean angle 270 is beyond +-2 pi"),
        (ROW.replace("2.5,0.5,1.1", "2.5,1e300,1.1").format(w=1), "mean angle 1e+300 is beyond +-2 pi"),
        (b"\xff\xfe" + ROW.format(w=1).encode("utf-16-le"), "not UTF-8 text"),
    ],
)
def test_csv_reader_rejects_malformed_files(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    with pytest.raises(ValueError, match=r"bad\.csv") as err:
        read_cliff_csv(path)
    assert message in str(err.value)


def test_xml_reader_keeps_locations_without_distributions(tmp_path):
    dists = XML_DIST.format(w=0.6, th=0.5, v=0.2) + XML_DIST.format(w=0.2, th=2.0, v=0.1)
    path = tmp_path / "m.xml"
    path.write_text(
        xml_map(XML_LOCATION.format(i=7, x=1, y=2, dists=dists) + XML_LOCATION.format(i=8, x=2, y=2, dists=""))
    )
    c = read_cliff_xml(path)
    assert c.n_locations == 2 and c.n_components == 2
    np.testing.assert_allclose(c.weight, [[0.6, 0.2], [0, 0]])
    np.testing.assert_allclose(c.speed[0], [1.2, 1.2])
    np.testing.assert_allclose(c.cov[0, 1], [[0.1, 0], [0, 0.1]])
    assert np.isnan(c.observation_ratio).all() and (c.motion_ratio == 1).all()
    p = cm.location_probabilities(c, 8)
    assert p.shape == (2, 8) and p.dtype == np.float32
    np.testing.assert_allclose(p[0].sum(), 1, atol=1e-6)  # weights 0.6 + 0.2 normalised
    assert p[1].sum() == 0
    huge = dataclasses.replace(
        c, weight=np.array([[1.5e308, 0.5e308], [0, 0]])
    )  # the ratio 0.6 : 0.2, past float64 summed
    np.testing.assert_allclose(cm.location_probabilities(huge, 8), p, rtol=1e-6)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("<map><locations>", "not well-formed XML"),
        ("<other/>", "not a mod_ros CLiFF-map"),
        (xml_map(""), "holds no <location>"),
        (xml_map("<location><id>3</id><pose><x>1</x></pose></location>"), "location 1 (id 3): missing <pose><y>"),
        (
            xml_map(
                XML_LOCATION.format(i=4, x=1, y=2, dists=XML_DIST.format(w=1, th=0, v=0.1))
                + XML_LOCATION.format(i=9, x=1, y=2, dists="")
            ),
            "location 2 (id 9, x 1, y 2): the same position as the location with id 4",
        ),
        (xml_map(XML_LOCATION.format(i=4, x=1, y=2, dists="")), "no component has a weight above 0"),
        (
            xml_map(XML_LOCATION.format(i=4, x=1, y=2, dists=XML_DIST.format(w=1, th="east", v=0.1))),
            "location 1 (id 4, x 1, y 2): distribution 1: <M/th> is not a number",
        ),
        (
            xml_map(
                XML_LOCATION.format(
                    i=4, x=1, y=2, dists=XML_DIST.format(w=1, th=1, v=0.1).replace("<e_22>0.1</e_22>", "")
                )
            ),
            "distribution 1: missing <Cov><e_22>",
        ),
    ],
)
def test_xml_reader_rejects_malformed_files(tmp_path, body, message):
    path = tmp_path / "bad.xml"
    path.write_text(body)
    with pytest.raises(ValueError, match=r"bad\.xml") as err:
        read_cliff(path)
    assert message in str(err.value)


def test_readers_reject_missing_files(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        read_cliff(tmp_path / "none.xml")
    with pytest.raises(ValueError, match="is a folder"):
        read_cliff_csv(tmp_path)


def loop_nearest(cliff, x, y, radius):
    """The nearest location (ties: one with a model, then the first), -1 beyond radius or without a model."""
    d = [math.hypot(lx - x, ly - y) for lx, ly in cliff.xy]
    best = min(d)
    if best > radius:
        return -1
    tied = [i for i, di in enumerate(d) if di <= best + 1e-9]
    modelled = [i for i in tied if cliff.weight[i].sum() > 0]
    return modelled[0] if modelled else -1


def loop_grid(cliff, grid, k, radius):
    """Each cell centre's nearest location, by a plain loop."""
    p = cm.location_probabilities(cliff, k)
    out = np.zeros((*grid.shape, k))
    cx, cy = grid.cell_centres()
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            i = loop_nearest(cliff, cx[r, c], cy[r, c], radius)
            if i >= 0:
                out[r, c] = p[i]
    return out


def test_nearest_location_ties_and_locations_without_components():
    one = [(0.0, 1.0, np.eye(2) * 0.1, 1.0)]
    # Four locations at the corners of a unit square; the first has no components, the rest one each.
    cliff = CliffMap.from_components([[], one, one, one], [[0, 0], [1, 0], [0, 1], [1, 1]])
    assert cm.nearest_locations(cliff, [0.5], [0.5], 1.0).tolist() == [1]  # tie: the first with a model
    assert cm.nearest_locations(cliff, [0.1], [0.1], 1.0).tolist() == [-1]  # nearest has no model
    assert cm.nearest_locations(cliff, [0.9], [0.1], 1.0).tolist() == [1]
    assert cm.nearest_locations(cliff, [3.0], [3.0], 1.0).tolist() == [-1]  # beyond the radius
    assert cm.default_radius(cliff) == 0.75 and cm.default_radius(cliff, 2.0) == pytest.approx(math.sqrt(2))


def random_cliff(rng, n, m):
    components = [
        [
            (rng.uniform(-4, 8), rng.uniform(0, 2), np.diag(rng.uniform(0, 3, 2)), rng.uniform(0, 1))
            for _ in range(rng.integers(0, m + 1))
        ]
        for _ in range(n)
    ]
    return CliffMap.from_components(components, rng.uniform(0, 5, (n, 2)))


def test_cliff_to_grid_matches_a_plain_loop():
    rng = np.random.default_rng(0)
    cliff = random_cliff(rng, 25, 3)
    grid = Grid((0.2, -0.3), 0.7, (7, 8))
    for radius in (0.3, 1.0, 10.0):
        got = cm.cliff_to_grid(cliff, grid, 8, radius)
        assert got.shape == (7, 8, 8) and got.dtype == np.float32
        np.testing.assert_allclose(got, loop_grid(cliff, grid, 8, radius), atol=1e-6)
    assert cm.default_radius(CliffMap.from_components([[(0, 1, np.eye(2), 1)]] * 3, [[0, 0], [0, 1], [0, 2]])) == 0.75


def test_cliff_prior_serves_bff_curves():
    from bff_jax.likelihood import likelihood_curves, likelihood_report

    rng = np.random.default_rng(5)
    cliff = random_cliff(rng, 12, 2)
    grid = Grid((0.0, 0.0), 1.0, (5, 5))
    prior = cm.cliff_prior(cliff, grid, 8, 0.6)
    assert prior.shape == (5, 5, 8) and prior.dtype == np.float32 and prior.min() > 0
    np.testing.assert_allclose(prior.sum(-1), 1, atol=1e-6)
    x, y, a = rng.uniform(0, 5, 300), rng.uniform(0, 5, 300), rng.uniform(0, 7, 300)
    curves = likelihood_curves(grid, (x, y, a), (x, y, a), [0, 100, 300], {"cliff": prior}, alpha="fit")
    fixed = likelihood_report(cm.cliff_to_grid(cliff, grid, 8, 0.6), grid, x, y, a).value
    assert curves.values["BFF(cliff)"][0] == pytest.approx(fixed, abs=2e-3)  # n = 0: the map (mixed at 1e-3)
    assert curves.values["BFF(cliff)"][-1] > curves.values["BFF(cliff)"][0]
    with pytest.raises(ValueError, match="uniform_weight"):
        cm.cliff_prior(cliff, grid, uniform_weight=2)


def test_observation_likelihood_matches_a_plain_loop():
    rng = np.random.default_rng(1)
    cliff = random_cliff(rng, 10, 2)
    x, y, a = rng.uniform(-1, 6, 50), rng.uniform(-1, 6, 50), rng.uniform(0, 7, 50)
    p = cm.location_probabilities(cliff, 8)
    index = cm.nearest_locations(cliff, x, y, 0.8)
    expected = np.mean([p[i, loop_bin(ai, 8)] if i >= 0 else 1 / 8 for i, ai in zip(index, a)])
    report = cm.observation_likelihood(cliff, x, y, a, 8, 0.8)
    assert report.n_no_model == int((index < 0).sum()) and report.n_observations == 50
    assert [loop_nearest(cliff, xi, yi, 0.8) for xi, yi in zip(x, y)] == index.tolist()
    np.testing.assert_allclose(report.value, expected, rtol=1e-6)
    with pytest.raises(ValueError, match="radius"):
        cm.observation_likelihood(cliff, x, y, a, 8, -1.0)


@pytest.mark.parametrize("write", ["csv", "xml"])
def test_export_round_trip_within_the_bin_leak(tmp_path, write):
    rng = np.random.default_rng(2)
    grid = Grid((-3.0, 4.0), 0.5, (4, 6))
    p = rng.dirichlet(np.full(8, 0.5), grid.shape).astype(np.float32)
    p[1, 2] = 0  # a cell without a model
    cliff = cm.cliff_from_probabilities(p, grid, speed=1.3)
    path = tmp_path / f"m.{write}"
    (write_cliff_csv(cliff, path) if write == "csv" else write_cliff_xml(cliff, path, grid.resolution))
    back = cm.cliff_to_grid(read_cliff(path), grid, 8, radius=grid.resolution / 2)
    leak = cm.bin_leak(cm.DEFAULT_ANGLE_SIGMA)
    assert 0.04 < leak < 0.05  # sigma pi/16: about 95 % of the mass stays in its bin
    assert np.abs(back - p).max() <= leak + 1e-5
    assert back[1, 2].sum() == 0
    sharp = cm.cliff_from_probabilities(p, grid, angle_sigma=0.05)
    write_cliff_csv(sharp, tmp_path / "sharp.csv")
    back = cm.cliff_to_grid(read_cliff(tmp_path / "sharp.csv"), grid, 8, radius=grid.resolution / 2)
    np.testing.assert_allclose(back, p, atol=1e-5)  # a narrow spread keeps the probabilities


@pytest.mark.parametrize("write", ["csv", "xml"])
def test_export_round_trip_at_utm_coordinates(tmp_path, write):
    grid = Grid.covering(500_000.0, 5_000_000.0, 500_002.0, 5_000_001.0, 0.1)  # 0.05 m steps at a UTM northing
    p = np.random.default_rng(4).dirichlet(np.ones(8), grid.shape).astype(np.float32)
    path = tmp_path / f"utm.{write}"
    cliff = cm.cliff_from_probabilities(p, grid, angle_sigma=0.05)
    (write_cliff_csv(cliff, path) if write == "csv" else write_cliff_xml(cliff, path, grid.resolution))
    back = read_cliff(path)
    assert back.n_locations == grid.n_cells  # no two positions written as one
    np.testing.assert_array_equal(back.xy, cliff.xy)
    np.testing.assert_allclose(cm.cliff_to_grid(back, grid), p, atol=1e-5)


def test_ties_hold_at_utm_coordinates():
    one = [(0.0, 1.0, np.eye(2) * 0.1, 1.0)]
    ox, oy = 500_000.3, 5_000_000.7
    corners = [[ox, oy], [ox + 0.4, oy], [ox, oy + 0.4], [ox + 0.4, oy + 0.4]]
    cliff = CliffMap.from_components([[], [], [], one], corners)
    centre = cm.nearest_locations(cliff, [ox + 0.2], [oy + 0.2], 1.0)
    assert centre.tolist() == [3]  # equally near all four: the one with a model, despite the rounding


def test_csv_locations_must_be_consecutive(tmp_path):
    other = ROW.replace("1.5,2.5", "3.5,2.5")
    path = tmp_path / "split.csv"
    path.write_text("\n".join([ROW.format(w=1), other.format(w=1), ROW.format(w=1)]) + "\n")
    with pytest.raises(ValueError, match=r"line 3 .*began on line 1 and another came between"):
        read_cliff_csv(path)


def test_cliff_from_probabilities_shapes_and_errors():
    grid = Grid((0, 0), 1.0, (2, 3))
    p = np.full((2, 3, 8), 1 / 8, np.float32)
    c = cm.cliff_from_probabilities(p, grid, speed=np.full((2, 3, 8), 0.8), evidence=np.arange(6).reshape(2, 3))
    assert c.xy.shape == (6, 2) and c.angle.shape == (6, 8) and c.cov.shape == (6, 8, 2, 2)
    np.testing.assert_allclose(c.observation_ratio, np.arange(6) / 15)
    np.testing.assert_allclose(c.speed, 0.8)
    some = np.array([[True, False, True], [False, False, True]])
    c = cm.cliff_from_probabilities(p, grid, evidence=np.arange(6).reshape(2, 3) + 5.0, cells=some)
    np.testing.assert_allclose(c.observation_ratio, np.where(some.ravel(), np.arange(6) + 5.0, 0) / 22)
    np.testing.assert_array_equal(c.weight.sum(1) > 0, some.ravel())
    np.testing.assert_allclose(cm.cliff_from_probabilities(p, grid, cells=some).observation_ratio, some.ravel() / 3)
    with pytest.raises(ValueError, match="cells: expected a"):
        cm.cliff_from_probabilities(p, grid, cells=some[0])
    with pytest.raises(ValueError, match="evidence: expected finite"):
        cm.cliff_from_probabilities(p, grid, evidence=-np.ones((2, 3)))
    with pytest.raises(ValueError, match="probabilities: expected shape"):
        cm.cliff_from_probabilities(p[0], grid)
    with pytest.raises(ValueError, match="angle_sigma"):
        cm.cliff_from_probabilities(p, grid, angle_sigma=0)
    with pytest.raises(ValueError, match="speed"):
        cm.cliff_from_probabilities(p, grid, speed=-1)


@needs_cliff
def test_shared_cliff_files_read_with_the_readme_counts():
    atc = read_cliff(CLIFF / "atc-20121024-cliff.csv")
    assert (atc.n_locations, atc.n_components) == (1368, 2423)
    off = np.abs(atc.weight.sum(-1) - 1) > 1e-3
    assert int(off.sum()) == 105
    thor = read_cliff(CLIFF / "thor3_cliff.csv")
    assert (thor.n_locations, thor.n_components) == (308, 474)
    assert cm.location_spacing(thor) == pytest.approx(0.5)
    xml = read_cliff(CLIFF / "shopping_center_20121024_1s.xml")
    assert xml.n_locations == 1599 and int((xml.weight.sum(-1) > 0).sum()) == 909
    assert xml.xy[:, 0].min() == -33 and xml.xy[:, 0].max() == 5


@needs_cliff
def test_shared_atc_cliff_map_gives_the_readme_reference_point():
    cliff = read_cliff(CLIFF / "atc-20121024-cliff.csv")
    tracks = atc_hourly.load_hours(SHARED / "atc-20121024", range(15, 21), min_speed=0).tracks
    assert len(tracks) == 346_703
    per_observation = cm.observation_likelihood(cliff, tracks.x, tracks.y, tracks.motion_angle, radius=0.75)
    assert per_observation.value == pytest.approx(0.2275, abs=5e-4)
    grid = Grid((-42, -40), 1.0, (60, 122))
    model = cm.cliff_to_grid(cliff, grid)
    assert likelihood_report(model, grid, tracks.x, tracks.y, tracks.motion_angle).value == pytest.approx(
        0.2313, abs=1e-3
    )


def test_curves_figure_draws_fixed_maps_as_lines():
    from bff_jax import plots
    from bff_jax.likelihood import Curves

    n = np.array([0, 10, 20])
    curves = Curves(
        n,
        {"FF": np.array([0.125, 0.2, 0.3]), "BFF(uniform)": np.array([0.125, 0.2, 0.3])},
        0.35,
        5.0,
        "uniform",
        9,
        0,
        20,
        0,
    )
    fig = plots.curves_figure({"ATC": curves}, fixed={"ATC": {"CLiFF-map m.csv (given)": 0.27}})
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    assert set(lines) == {"FF", "BFF(uniform)", "upper bound", "CLiFF-map m.csv"}
    np.testing.assert_allclose(lines["CLiFF-map m.csv"].get_ydata(), 0.27)


@pytest.mark.parametrize("write", ["csv", "xml"])
def test_every_field_reads_back_as_written(tmp_path, write):
    rng = np.random.default_rng(8)
    xy = np.array([[512_345.678_9, 6_123_456.789_01], [512_346.178_9, 6_123_456.789_01], [-0.000_123_456_789, 3.25]])
    components = []
    for n in (2, 1, 3):  # mixtures of different sizes, every value distinct
        a = np.array([[0.02, 0.003], [0.003, 0.05]]) * rng.uniform(1, 2)
        components.append([(rng.uniform(0, 6.28), rng.uniform(0.2, 2), a, rng.uniform(0.1, 0.9)) for _ in range(n)])
    cliff = CliffMap.from_components(components, xy)
    cliff = dataclasses.replace(
        cliff, motion_ratio=np.array([0.9, 0.4, 0.7]), observation_ratio=np.array([0.2, 0.5, 0.3])
    )
    path = tmp_path / f"m.{write}"
    (write_cliff_csv(cliff, path) if write == "csv" else write_cliff_xml(cliff, path, 0.5))
    back = read_cliff(path)
    np.testing.assert_array_equal(back.xy, xy)  # positions to the last digit: UTM needs 10 or more
    for field in ("angle", "speed", "cov", "weight"):
        np.testing.assert_allclose(getattr(back, field), getattr(cliff, field), rtol=1e-8, err_msg=field)
    if write == "csv":
        np.testing.assert_allclose(back.motion_ratio, cliff.motion_ratio, rtol=1e-8)
        np.testing.assert_allclose(back.observation_ratio, cliff.observation_ratio, rtol=1e-8)
    else:  # the XML has no ratios
        np.testing.assert_array_equal(back.motion_ratio, 1.0)
        assert np.isnan(back.observation_ratio).all()


def test_mean_speeds_match_a_loop_with_empty_bins_and_an_empty_cell():
    grid = Grid((0.0, 0.0), 1.0, (2, 2))
    # cell (0, 0): bins 0 and 2; cell (0, 1): bin 4 only; cell (1, 0): nobody; cell (1, 1): bin 0, one NaN speed
    x = np.array([0.5, 0.2, 0.7, 1.5, 1.6, 1.5, 1.5, 9.0])
    y = np.array([0.5, 0.4, 0.5, 0.5, 0.3, 1.5, 1.5, 0.5])
    angles = np.array([0.0, 0.0, math.pi / 2, math.pi, math.pi, 0.0, 0.0, 0.0])
    speed = np.array([1.0, 2.0, 0.5, 1.2, 1.6, 0.9, np.nan, 5.0])
    got = cm.mean_speeds(grid, x, y, angles, speed)
    assert got.shape == (2, 2, 8) and got.dtype == np.float64
    on_grid = [(0, 0, 0, 1.0), (0, 0, 0, 2.0), (0, 0, 2, 0.5), (0, 1, 4, 1.2), (0, 1, 4, 1.6), (1, 1, 0, 0.9)]
    overall = np.mean([s for *_, s in on_grid])
    for r in range(2):
        for c in range(2):
            cell = [s for rr, cc, _, s in on_grid if (rr, cc) == (r, c)]
            for b in range(8):
                here = [s for rr, cc, bb, s in on_grid if (rr, cc, bb) == (r, c, b)]
                want = np.mean(here) if here else np.mean(cell) if cell else overall
                assert got[r, c, b] == pytest.approx(want), (r, c, b)
    with pytest.raises(ValueError, match="none of the 1 observations lies on the grid"):
        cm.mean_speeds(grid, x[-1:], y[-1:], angles[-1:], speed[-1:])
    with pytest.raises(ValueError, match="no observation on the grid has a finite speed"):
        cm.mean_speeds(grid, x[:1], y[:1], angles[:1], np.full(1, np.nan))


def test_maps_the_readers_would_refuse_are_not_built_or_written(tmp_path):
    from bff_jax.io.cliff import read_cliff, write_cliff_csv, write_cliff_xml

    one = [[(0.5, 1.0, np.diag([0.1, 0.1]), 1.0)]]
    for components, xy, kwargs, match in (
        ([[(0.5, 1.0, np.diag([-0.1, 0.1]), 1.0)]], [[0, 0]], {}, "cov11 holds negative values"),
        ([[(np.nan, 1.0, np.eye(2), 1.0)]], [[0, 0]], {}, r"components\[0\]\[0\]: a finite number, got nan"),
        ([[(0.5, 1.0, np.eye(2), np.inf)]], [[0, 0]], {}, r"components\[0\]\[0\]: a finite number, got inf"),
        (one, [[np.nan, 0]], {}, "xy: must be finite numbers"),
        (one, [[0, 0]], {"observation_ratio": [0.5, 0.5]}, r"observation_ratio: must be finite with shape \(1,\)"),
        (one, [[0, 0]], {"observation_ratio": [2.0]}, "observation_ratio must lie in 0..1"),
        ([[(0.5, 1.0, np.eye(2))]], [[0, 0]], {}, r"components\[0\]\[0\]: expected \(angle, speed, 2x2 cov, weight\)"),
        ([[(0.5, 1.0, 0.5, 1.0)]], [[0, 0]], {}, r"cov: must be finite with shape \(2, 2\)"),
    ):
        with pytest.raises(ValueError, match=match):
            CliffMap.from_components(components, xy, **kwargs)
    degrees = CliffMap.from_components([[(10.0, 1.0, np.eye(2), 1.0)]], [[0, 0]])  # a library map may wrap
    for write in (write_cliff_csv, lambda c, p: write_cliff_xml(c, p, 1.0)):
        with pytest.raises(ValueError, match=r"a mean angle of 10 is beyond \+-2 pi"):
            write(degrees, tmp_path / "m.csv")
        with pytest.raises(ValueError, match=r"expected a bff_jax\.cliff_maps\.CliffMap"):
            write(None, tmp_path / "m.csv")
    assert not list(tmp_path.iterdir())
    good = CliffMap.from_components(one, [[0, 0]])
    with pytest.raises(ValueError, match="step: the locations' spacing"):
        write_cliff_xml(good, tmp_path / "m.xml", float("nan"))
    with pytest.raises(ValueError, match="path: a CLiFF-map file's path"):
        read_cliff(5)
    with pytest.raises(ValueError, match="x: must be finite numbers"):
        cm.nearest_locations(good, [np.nan], [0.0])
    with pytest.raises(ValueError, match="x, y: must have one shape"):
        cm.nearest_locations(good, [0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match=r"grid: expected a bff_jax\.Grid"):
        cm.mean_speeds("g", [0.0], [0.0], [0.0], [1.0])


def test_one_far_location_leaves_every_other_lookup_as_it_was():
    rng = np.random.default_rng(11)
    near = rng.uniform(0, 10, (30, 2))
    components = [[(rng.uniform(0, 6), 1.0, np.eye(2) * 0.1, 1.0)] for _ in range(31)]
    cliff = CliffMap.from_components(components[:30], near)
    stray = CliffMap.from_components(components, np.concatenate([near, [[1e13, 0.0]]]))
    x, y = rng.uniform(0, 10, 200), rng.uniform(0, 10, 200)
    np.testing.assert_array_equal(cm.nearest_locations(stray, x, y, 3.0), cm.nearest_locations(cliff, x, y, 3.0))


def test_writers_refuse_what_read_cliff_would_read_otherwise(tmp_path):
    """Two locations at one position (the CSV would merge them, the XML reader refuses them) and a suffix
    that read_cliff takes for the other format."""
    cov = np.eye(2) * 0.01
    components = [[(0.0, 1.0, cov, 1.0)], [(np.pi, 1.0, cov, 1.0)]]
    duplicate = r"1 positions hold more than one location \(e.g. location 0 at 0, 0\)"
    with pytest.raises(ValueError, match=duplicate):
        CliffMap.from_components(components, [[0.0, 0.0], [0.0, 0.0]])
    once = CliffMap.from_components(components, [[0.0, 0.0], [1.0, 0.0]])
    twice = dataclasses.replace(once, xy=np.zeros((2, 2)))
    for write in (
        lambda: write_cliff_csv(twice, tmp_path / "m.csv"),
        lambda: write_cliff_xml(twice, tmp_path / "m.xml", 1),
    ):
        with pytest.raises(ValueError, match=duplicate):
            write()
    with pytest.raises(ValueError, match=r"m.xml: read_cliff reads a .xml file as XML"):
        write_cliff_csv(once, tmp_path / "m.xml")
    with pytest.raises(ValueError, match=r"m.csv: read_cliff reads only a .xml file as XML"):
        write_cliff_xml(once, tmp_path / "m.csv", 1.0)
    assert not list(tmp_path.iterdir())
    assert read_cliff(write_cliff_csv(once, tmp_path / "m.txt")).n_locations == 2
