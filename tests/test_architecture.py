"""The layering of the tree: the library never imports the experiments or benchmarks, its layers go down to the
core, the command line imports only the library, and the command line's help loads no JAX."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "bff_jax"
# What each layer of the library may import (besides itself).
ALLOWED = {
    "core": {"core"},
    "io": {"core", "io"},
    "prior": {"core", "io", "prior"},
    "scenes": {"core", "io", "scenes"},
    "testing": {"core", "io", "testing"},
    "plots": {"core", "io", "plots"},
    "predict": {"core", "io", "predict"},
    "cli": {"core", "io", "prior", "plots", "predict", "cli"},
}
COMMANDS = ("prior", "update", "evaluate", "curve", "plot", "pretrained", "export", "predict")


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


def modules(folder: Path):
    for path in sorted(folder.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        yield module, path


@pytest.mark.parametrize("module, path", list(modules(PACKAGE)), ids=lambda v: str(v) if isinstance(v, str) else "")
def test_the_library_imports_down_its_layers_and_never_the_experiments(module, path):
    allowed = ALLOWED[layer_of(module)]
    for name in imports_of(path):
        assert not name.startswith(("experiments", "benchmarks")), f"{module} imports {name}"
        if name.startswith("bff_jax.") and module not in ("bff_jax", "bff_jax.__main__"):
            assert layer_of(name) in allowed, f"{module} imports {name}"


def test_an_experiment_imports_no_other_experiment_only_the_common_layer():
    for folder in sorted(p for p in (ROOT / "experiments").iterdir() if (p / "run.py").is_file()):
        for _, path in modules(folder):
            for name in imports_of(path):
                if name.startswith("experiments."):
                    assert name.split(".")[1] in (folder.name, "common"), f"{path} imports {name}"


def test_every_experiment_has_the_same_layout():
    folders = sorted(p for p in (ROOT / "experiments").iterdir() if p.is_dir() and p.name not in ("common",))
    folders = [p for p in folders if not p.name.startswith("__")]
    assert len(folders) >= 17
    for folder in [*folders, ROOT / "benchmarks" / "bench"]:
        for name in ("__init__.py", "__main__.py", "main.py", "config.py", "run.py", "README.md"):
            assert (folder / name).is_file(), f"{folder.name}/{name}"
        main = (folder / "main.py").read_text()
        assert "argparse" not in main and len(main.splitlines()) <= 8, f"{folder.name}/main.py is not thin"
        for _, path in modules(folder):
            text = path.read_text()
            assert "argparse" not in text and "except BffError" not in text, f"{path}: its own parser or handler"


def loaded_after(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_import_bff_jax_loads_no_jax_numpy_or_plotting_library():
    loaded = loaded_after("import sys, json, bff_jax; print(json.dumps(sorted(sys.modules)))")
    heavy = [m for m in loaded if m.split(".")[0] in ("jax", "numpy", "flax", "optax", "orbax", "matplotlib")]
    assert heavy == []


@pytest.mark.parametrize("argv", [["--help"], *[[c, "--help"] for c in COMMANDS]])
def test_bff_help_loads_no_jax(argv):
    code = (
        "import sys, json, contextlib, io\n"
        "from bff_jax.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        f"    main.main({argv!r})\n"
        "print(json.dumps(sorted(sys.modules)))"
    )
    heavy = [m for m in loaded_after(code) if m.split(".")[0] in ("jax", "jaxlib", "flax", "optax", "orbax")]
    assert heavy == []


def test_the_lazy_names_are_the_functions_even_after_their_modules_are_imported():
    import bff_jax.floor_field
    import bff_jax.posterior
    from bff_jax import floor_field, posterior

    assert callable(posterior) and callable(floor_field) and bff_jax.posterior is posterior
    for name in bff_jax.__all__:
        assert getattr(bff_jax, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        bff_jax.nothing  # noqa: B018
