"""The bff command's persistent compilation cache: where it goes, how it is turned off, and that a second
call reuses the first call's traced and compiled network, with the same numbers."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bff_jax.cli import cache
from bff_jax.cli.main import build_parser
from bff_jax.io import datasets


def test_the_folder_from_the_options_the_environment_and_the_default(tmp_path):
    assert cache.folder(None, True, {"BFF_COMPILE_CACHE": str(tmp_path)}) is None  # --no-compile-cache wins
    assert cache.folder("here", False, {"BFF_COMPILE_CACHE": "there"}) == Path("here")
    assert cache.folder(None, False, {"BFF_COMPILE_CACHE": "there"}) == Path("there")
    for off in ("off", "0", "", "None", "false"):
        assert cache.folder(None, False, {"BFF_COMPILE_CACHE": off}) is None, off
    assert cache.folder(None, False, {}) == cache.default_folder()
    assert cache.default_folder().parts[-2:] == ("bff_jax", "xla")


def test_a_cache_that_is_a_file_or_empty_is_refused_by_name(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    with pytest.raises(ValueError, match=f"--compile-cache {afile}: is a file, not a folder"):
        cache.folder(str(afile), False, {})
    with pytest.raises(ValueError, match=f"BFF_COMPILE_CACHE {afile}: is a file"):
        cache.folder(None, False, {"BFF_COMPILE_CACHE": str(afile)})
    with pytest.raises(ValueError, match="--compile-cache: an empty value"):
        cache.folder(" ", False, {})
    assert afile.read_text() == "not a folder"


def test_only_the_commands_that_compile_take_the_cache_options():
    parser = build_parser()
    args = parser.parse_args(["prior", "--map", "m.yaml", "--out", "o.npz", "--no-compile-cache"])
    assert args.no_compile_cache and args.compile_cache is None
    with pytest.raises(SystemExit):
        parser.parse_args(["prior", "--map", "m.yaml", "--out", "o.npz", "--compile-cache", "d", "--no-compile-cache"])
    with pytest.raises(SystemExit):
        parser.parse_args(["pretrained", "--no-compile-cache"])


@pytest.mark.slow
def test_a_second_bff_prior_reuses_the_compiled_network(tmp_path):
    map_yaml = datasets.default_data_dir() / "KTH_track" / "map.yaml"
    env = {k: v for k, v in os.environ.items() if k != "BFF_COMPILE_CACHE"} | {"BFF_COMPILE_CACHE": str(tmp_path / "c")}
    outputs = []
    for i in range(2):
        out = tmp_path / f"prior{i}.npz"
        command = [sys.executable, "-m", "bff_jax", "prior", "--map", str(map_yaml), "--out", str(out)]
        subprocess.run([*command, "--checkpoint", "pretrained:sim-mall", "--resolution", "1"], env=env, check=True)
        entries = sorted(p.name for p in (tmp_path / "c").iterdir())
        outputs.append((np.load(out)["prior"], entries))
    (first, after_first), (second, after_second) = outputs
    assert any(name.endswith(".jaxexport") for name in after_first)  # the traced network was kept
    assert any(name.startswith("jit_") for name in after_first)  # and its compiled program
    assert after_second == after_first  # and found again, not compiled anew
    np.testing.assert_array_equal(first, second)
