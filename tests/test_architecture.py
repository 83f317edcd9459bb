"""The layering of the package: imports go from the application down to the core, never back."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "bff_jax"
# What each layer may import (besides itself).
ALLOWED = {
    "core": {"core"},
    "io": {"core", "io"},
    "prior": {"core", "io", "prior"},
    "scenes": {"core", "io", "scenes"},
    "testing": {"core", "io", "testing"},
    "app": {"core", "io", "prior", "scenes", "app"},
}


def layer_of(module: str) -> str:
    """bff_jax.io.tracks -> io; bff_jax.grid -> core."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in ALLOWED:
        return parts[1]
    return "core"


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def package_modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        yield module, path


@pytest.mark.parametrize("module, path", list(package_modules()), ids=lambda v: str(v) if isinstance(v, str) else "")
def test_imports_go_down_the_layers(module, path):
    if module in ("bff_jax", "bff_jax.__main__"):
        return  # the package re-exports the core and io's readers; `python -m bff_jax` runs the bff command
    allowed = ALLOWED[layer_of(module)]
    for name in imports_of(path):
        if name.startswith("bff_jax."):
            assert layer_of(name) in allowed, f"{module} imports {name}"


def test_experiments_import_no_other_experiment():
    for path in sorted((ROOT / "experiments").glob("*.py")):
        for name in imports_of(path):
            assert not name.startswith("experiments"), f"{path.name} imports {name}"


def test_import_bff_jax_loads_no_network_or_plotting_library():
    code = "import sys, json, bff_jax; print(json.dumps(sorted(sys.modules)))"
    loaded = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    heavy = [m for m in loaded if m.split(".")[0] in ("flax", "optax", "orbax", "matplotlib")]
    assert heavy == []
