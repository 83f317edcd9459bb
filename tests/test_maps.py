import numpy as np
import pytest
import yaml
from PIL import Image

from bff_jax import OccupancyMap, read_ros_map, write_ros_map
from bff_jax.io.maps import FREE, OCCUPIED, UNKNOWN


def write_yaml(path, **meta):
    path.write_text(yaml.safe_dump(meta))
    return path


@pytest.fixture
def image_map(tmp_path):
    """A 3x4 PGM: top row black (occupied), middle grey 205 (unknown), bottom white."""
    pixels = np.array([[0, 0, 0, 0], [205, 205, 205, 205], [254, 254, 254, 10]], np.uint8)
    Image.fromarray(pixels, "L").save(tmp_path / "m.pgm")
    return write_yaml(
        tmp_path / "m.yaml",
        image="m.pgm",
        resolution=0.5,
        origin=[-1.0, 2.0, 0.0],
        negate=0,
        occupied_thresh=0.65,
        free_thresh=0.196,
    )


def test_read_binarises_like_map_server(image_map):
    m = read_ros_map(image_map)
    assert m.values.shape == (3, 4) and m.values.dtype == np.int8
    # Row 0 is the image's bottom row.
    np.testing.assert_array_equal(m.values[0], [FREE, FREE, FREE, OCCUPIED])
    np.testing.assert_array_equal(m.values[1], [UNKNOWN] * 4)
    np.testing.assert_array_equal(m.values[2], [OCCUPIED] * 4)
    assert m.origin == (-1.0, 2.0) and m.resolution == 0.5


def test_negate_and_scale_and_raw(tmp_path):
    pixels = np.array([[0, 128, 255, 50, 100, 101, 146]], np.uint8)
    Image.fromarray(pixels, "L").save(tmp_path / "m.png")
    neg = read_ros_map(write_yaml(tmp_path / "a.yaml", image="m.png", resolution=1, origin=[0, 0, 0], negate=1))
    np.testing.assert_array_equal(neg.values[0, :3], [FREE, UNKNOWN, OCCUPIED])
    scale = read_ros_map(write_yaml(tmp_path / "b.yaml", image="m.png", resolution=1, origin=[0, 0, 0], mode="scale"))
    occ = (255 - 128) / 255
    assert scale.values[0, 1] == int(1 + 98 * (occ - 0.196) / (0.65 - 0.196))
    assert scale.values[0, 6] == 50  # 1 + 98 ratio is 50.6: map_server truncates (51 would count as occupied)
    raw = read_ros_map(write_yaml(tmp_path / "c.yaml", image="m.png", resolution=1, origin=[0, 0, 0], mode="raw"))
    # Raw values outside 0..100 are unknown, as ROS map servers read them (not clipped to 127, "occupied").
    np.testing.assert_array_equal(raw.values[0], [0, UNKNOWN, UNKNOWN, 50, 100, UNKNOWN, UNKNOWN])


def test_rgb_image_is_averaged(tmp_path):
    pixels = np.zeros((1, 2, 3), np.uint8)
    pixels[0, 1] = 255
    Image.fromarray(pixels, "RGB").save(tmp_path / "m.png")
    m = read_ros_map(write_yaml(tmp_path / "m.yaml", image="m.png", resolution=1, origin=[0, 0, 0]))
    np.testing.assert_array_equal(m.values[0], [OCCUPIED, FREE])


def test_round_trip(tmp_path, rng):
    values = rng.choice(np.array([FREE, OCCUPIED, UNKNOWN], np.int8), size=(7, 9))
    from bff_jax import Grid

    m = OccupancyMap(values, Grid((3.25, -1.5), 0.05, (7, 9)))
    path = write_ros_map(m, tmp_path / "out" / "map.yaml")
    assert (tmp_path / "out" / "map.pgm").read_bytes()[:2] == b"P5"
    back = read_ros_map(path)
    np.testing.assert_array_equal(back.values, m.values)
    assert back.grid == m.grid
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["map.pgm", "map.yaml"]
    graded = OccupancyMap(np.array([[0, 1, 30, 50], [51, 99, 100, -1]], np.int8), Grid((3.25, -1.5), 0.05, (2, 4)))
    back = read_ros_map(write_ros_map(graded, tmp_path / "graded.yaml"))  # a scale map's values between
    np.testing.assert_array_equal(back.values, graded.values)
    np.testing.assert_array_equal(back.unknown, graded.unknown)


def test_pixel_conversions_and_crop():
    occ = np.zeros((4, 6), bool)
    occ[0, 5] = True  # lowest row, rightmost column
    m = OccupancyMap.from_occupied(occ, origin=(10.0, 20.0), resolution=0.5)
    x, y = 10.0 + 5.5 * 0.5, 20.0 + 0.25
    r, c = m.image_pixel(x, y)
    assert (int(r), int(c)) == (3, 5)
    px, py = m.pixel_centre(3, 5)
    assert (float(px), float(py)) == (x, y)
    crop = m.crop(12.0, 20.0, 13.0, 21.0)
    assert crop.grid.shape == (2, 2) and crop.origin == (12.0, 20.0)
    assert crop.occupied[0, 1]
    with pytest.raises(ValueError, match="does not overlap"):
        m.crop(100, 100, 101, 101)


@pytest.mark.parametrize("origin", [0.0, -1.1])
def test_a_crop_on_pixel_edges_keeps_the_pixels_of_the_box(origin):
    m = OccupancyMap.from_occupied(np.zeros((10, 20), bool), origin=(origin, 0.0), resolution=0.1)
    for i in range(18):
        for width in (1, 3):
            x_min = origin + i / 10  # decimal edges: rarely exact in binary (0.3 / 0.1 is 2.9999999999999996)
            crop = m.crop(x_min, 0.0, x_min + width / 10, 1.0)
            assert crop.grid.shape[1] == width and crop.origin[0] == pytest.approx(x_min, abs=1e-12)


@pytest.mark.parametrize(
    "meta, message",
    [
        ({"resolution": 1, "origin": [0, 0, 0]}, "missing key 'image'"),
        ({"image": "m.pgm", "origin": [0, 0, 0]}, "missing key 'resolution'"),
        ({"image": "m.pgm", "resolution": 1}, "missing key 'origin'"),
        ({"image": "m.pgm", "resolution": -1, "origin": [0, 0, 0]}, "resolution must be positive"),
        ({"image": "m.pgm", "resolution": "x", "origin": [0, 0, 0]}, "finite number"),
        ({"image": "m.pgm", "resolution": 1, "origin": [0]}, "origin"),
        ({"image": "m.pgm", "resolution": 1, "origin": [0, 0, 0.5]}, "yaw"),
        ({"image": "m.pgm", "resolution": 1, "origin": [0, 0, 0], "mode": "fancy"}, "mode"),
        ({"image": "m.pgm", "resolution": 1, "origin": [0, 0, 0], "negate": 3}, "negate"),
        ({"image": "m.pgm", "resolution": 1, "origin": [0, 0, 0], "free_thresh": 0.9}, "free_thresh"),
        ({"image": "gone.pgm", "resolution": 1, "origin": [0, 0, 0]}, "no such file"),
    ],
)
def test_bad_yaml(tmp_path, meta, message):
    Image.fromarray(np.zeros((2, 2), np.uint8), "L").save(tmp_path / "m.pgm")
    path = write_yaml(tmp_path / "bad.yaml", **meta)
    with pytest.raises(ValueError, match=message) as err:
        read_ros_map(path)
    assert "bad.yaml" in str(err.value)


def test_unreadable_image_and_yaml(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P5 not really")
    path = write_yaml(tmp_path / "m.yaml", image="m.pgm", resolution=1, origin=[0, 0, 0])
    with pytest.raises(ValueError, match=r"m\.pgm"):
        read_ros_map(path)
    (tmp_path / "broken.yaml").write_text("image: [unclosed")
    with pytest.raises(ValueError, match="invalid YAML"):
        read_ros_map(tmp_path / "broken.yaml")
    with pytest.raises(ValueError, match=r"none\.yaml: no such file"):
        read_ros_map(tmp_path / "none.yaml")


def test_sixteen_bit_image_rejected(tmp_path):
    Image.fromarray(np.zeros((2, 2), np.uint16)).save(tmp_path / "m.png")
    path = write_yaml(tmp_path / "m.yaml", image="m.png", resolution=1, origin=[0, 0, 0])
    with pytest.raises(ValueError, match="unsupported image mode"):
        read_ros_map(path)


def test_yaml_with_a_non_utf8_byte_names_the_file(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes(b"image: m\xe4p.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match=r"latin\.yaml: the map YAML is not UTF-8"):
        read_ros_map(path)


def test_a_map_too_large_is_refused_before_it_is_decoded(tmp_path, monkeypatch):
    # A PGM header claiming 15000 x 15000 pixels, with no pixel data behind it.
    (tmp_path / "huge.pgm").write_bytes(b"P5\n15000 15000\n255\n" + b"\x00" * 16)
    path = write_yaml(tmp_path / "huge.yaml", image="huge.pgm", resolution=0.05, origin=[0, 0, 0])
    with pytest.raises(ValueError, match=r"huge\.pgm: cannot read map image: more than the 100,000,000 pixels"):
        read_ros_map(path)
    # Below Pillow's own limit our limit names the size.
    monkeypatch.setattr("bff_jax.io.maps.MAX_MAP_PIXELS", 1000)
    (tmp_path / "big.pgm").write_bytes(b"P5\n40 30\n255\n" + b"\xfe" * 1200)
    path = write_yaml(tmp_path / "big.yaml", image="big.pgm", resolution=0.05, origin=[0, 0, 0])
    with pytest.raises(ValueError, match="40 x 30 pixels is more than the 1,000 pixels"):
        read_ros_map(path)


def test_cmyk_and_other_modes_read_as_their_grey_map(tmp_path):
    """A CMYK image's four channels are not colour plus alpha: it reads as the same map as its grey version."""
    pixels = np.array([[0, 254, 205], [254, 0, 254]], np.uint8)
    grey = Image.fromarray(pixels, "L")
    grey.save(tmp_path / "grey.png")
    want = read_ros_map(write_yaml(tmp_path / "grey.yaml", image="grey.png", resolution=1, origin=[0, 0, 0])).values
    for mode, suffix in (("CMYK", "tif"), ("YCbCr", "jpg"), ("P", "png")):
        name = f"m_{mode}.{suffix}"
        grey.convert(mode).save(tmp_path / name, **({"quality": 100} if suffix == "jpg" else {}))
        got = read_ros_map(write_yaml(tmp_path / f"{mode}.yaml", image=name, resolution=1, origin=[0, 0, 0])).values
        np.testing.assert_array_equal(got, want, err_msg=mode)


def test_invalid_yaml_is_one_line_naming_where(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1\n- origin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match=r"m\.yaml: invalid YAML at line 3, column 1: ") as err:
        read_ros_map(tmp_path / "m.yaml")
    assert "\n" not in str(err.value)


def test_jpeg_and_rgba_maps_at_a_centimetre_give_bounded_windows(tmp_path):
    """THOR's kind of map: RGBA PNG at 0.01 m/px; ATC's: grey JPEG. 64 px windows at 0.4 m/px cover 2,560 pixels."""
    from bff_jax import Grid
    from bff_jax.prior.windows import window_scale, windows_at

    pixels = np.full((600, 500, 4), 255, np.uint8)
    pixels[:100, :, :3] = 0  # the lowest metre (image bottom rows are low y) is a wall
    pixels = np.flipud(pixels).copy()
    Image.fromarray(pixels, "RGBA").save(tmp_path / "room.png")
    room = read_ros_map(write_yaml(tmp_path / "room.yaml", image="room.png", resolution=0.01, origin=[0, 0, 0]))
    assert (
        room.values.shape == (600, 500) and (room.values[:100] == OCCUPIED).all() and (room.values[100:] == FREE).all()
    )
    Image.fromarray(pixels[..., 0], "L").save(tmp_path / "room.jpg", quality=95)
    jpeg = read_ros_map(write_yaml(tmp_path / "jpeg.yaml", image="room.jpg", resolution=0.01, origin=[0, 0, 0]))
    assert (jpeg.values == room.values).mean() > 0.99  # JPEG blurs only the edge
    scale = window_scale(0.4, room.resolution)
    assert scale == 40
    grid = Grid((0.0, 0.0), 1.0, (6, 5))
    cx, cy = grid.cell_centres()
    windows = windows_at(room, cx.ravel(), cy.ravel(), scale, 64, 1.0)
    assert windows.shape == (30, 64, 64, 1) and windows.dtype == np.float32
    assert windows.min() >= 0 and windows.max() <= 1 and 0 < windows.mean() < 1
    # The same room at 0.1 m/px (each pixel a 10 x 10 block) gives the same windows: the box filter is exact.
    coarse = OccupancyMap(room.values[::10, ::10].copy(), Grid((0.0, 0.0), 0.1, (60, 50)))
    np.testing.assert_array_equal(windows_at(coarse, cx.ravel(), cy.ravel(), 4, 64, 1.0), windows)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("image: m.pgm\nresolution: 0.5\nresolution: 0.1\norigin: [0, 0, 0]\n", "key 'resolution' appears twice"),
        (
            "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
            "image: m.pgm\nresolution: *b\norigin: [0, 0, 0]\n",
            r"an alias \(\*a\) at line 2",
        ),
        ("image: m.pgm\nresolution: 0.5\norigin: [" + "9" * 400 + ", 0, 0]\n", "origin entries must be finite numbers"),
        ("image: m.pgm\nresolution: " + "9" * 400 + "\norigin: [0, 0, 0]\n", "key 'resolution' must be a finite"),
        ("image: m.pgm\nresolution: '" + "x" * 10_000 + "'\norigin: [0, 0, 0]\n", "must be a finite number, got 'xxx"),
        ("image: m.pgm\nresolution: 0x10\norigin: [0, 0, 0]\n", "key 'resolution' must be a finite number, got '0x10'"),
        (
            "image: m.pgm\nresolution: 0.5\norigin: [1:30, 0, 0]\n",
            r"origin entries must be finite numbers, got \['1:30'",
        ),
        (
            "image: m.pgm\nresolution: 0.5\norigin: [1_000, 0, 0]\n",
            r"origin entries must be finite numbers, got \['1_000'",
        ),
        ("image: m.pgm\nresolution: 1e-300\norigin: [0, 0, 0]\n", "resolution must be positive metres per pixel, from"),
        ("image: m.pgm\nresolution: 0.5\norigin: [2e9, 0, 0]\n", "bad.yaml: Grid: its far corner lies 2000000002 m"),
        ("image: m.pgm\nresolution: 0.001\norigin: [1e8, 0, 0]\n", "too small for float64 to place their edges"),
    ],
)
def test_tiny_yamls_that_would_mislead_or_exhaust_are_refused_in_one_bounded_line(image_map, text, message):
    path = image_map.parent / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        read_ros_map(path)
    assert str(err.value).startswith(str(path)) and len(str(err.value)) < 300


def test_numbers_read_as_ros_reads_them(image_map):
    path = image_map.parent / "exp.yaml"
    path.write_text("image: m.pgm\nresolution: 5e-1\norigin: [-1E0, 2, 0]\n")
    m = read_ros_map(path)
    assert m.resolution == 0.5 and m.origin == (-1.0, 2.0)
    path.write_text("image: m.pgm\nresolution: 1\norigin: [010, -07, 0]\n")  # decimal, not YAML 1.1's octal
    assert read_ros_map(path).origin == (10.0, -7.0)


def test_pipes_are_refused_not_waited_on(image_map):
    import os

    fifo = image_map.parent / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"fifo\.yaml: is a pipe \(FIFO\), not a map YAML"):
        read_ros_map(fifo)
    os.mkfifo(image_map.parent / "pipe.pgm")
    named = image_map.parent / "pipe.yaml"
    named.write_text("image: pipe.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match=r"pipe.pgm: is a pipe \(FIFO\), not a map image .*named by .*pipe.yaml"):
        read_ros_map(named)


def test_every_reader_refuses_a_pipe_instead_of_waiting_on_it(tmp_path):
    import os

    from bff_jax import read_curated_csv
    from bff_jax.io.cliff import read_cliff
    from bff_jax.io.model_file import load_model

    for name, read in (
        ("t.csv", lambda p: read_curated_csv(p, "m")),
        ("m.npz", load_model),
        ("c.csv", read_cliff),
        ("c.xml", read_cliff),
    ):
        fifo = tmp_path / name
        os.mkfifo(fifo)
        with pytest.raises(ValueError, match=rf"{name}: is a pipe \(FIFO\), not a"):
            read(fifo)


def test_occupancy_values_and_ros_map_paths_are_checked(tmp_path):
    from bff_jax import Grid

    grid = Grid((0.0, 0.0), 0.5, (2, 2))
    for values, first in (
        (np.full((2, 2), 200), "200"),
        (np.full((2, 2), np.nan), "nan"),
        (np.full((2, 2), 50.7), "50.7"),
    ):
        with pytest.raises(ValueError, match=f"values must be whole numbers from -1 .* 4 are not, the first {first}"):
            OccupancyMap(values, grid)
    assert OccupancyMap(np.full((2, 2), 51.0), grid).occupied.all()
    occupancy = OccupancyMap(np.zeros((2, 2), np.int8), grid)
    with pytest.raises(ValueError, match="the YAML needs a file name of its own"):
        write_ros_map(occupancy, tmp_path / "same.pgm")
    with pytest.raises(ValueError, match="occupancy must be an OccupancyMap"):
        write_ros_map(None, tmp_path / "x.yaml")
    assert not list(tmp_path.iterdir())
