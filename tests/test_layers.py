"""Layering: the model never depends on I/O, the core never on the outer layer.

Two checks: a static one (no module of the model or the core names
``rangeloc.io`` in an import, at any depth of the module, lazy imports
included) and a dynamic one (importing the model in a fresh interpreter loads
no I/O module).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import rangeloc

PACKAGE = Path(rangeloc.__file__).resolve().parent
#: The outer layer: modules allowed to import rangeloc.io.
OUTER = ("io", "cli", "viewer", "plot.py", "__init__.py", "__main__.py")


def _model_modules() -> list[Path]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in OUTER:
            continue
        out.append(path)
    return out


def _imports_of(path: Path, package: str) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names.add(mod)
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


def test_the_model_is_found():
    names = {p.relative_to(PACKAGE).as_posix() for p in _model_modules()}
    assert {"workspace.py", "rig.py", "solver.py", "loci.py"} <= names


@pytest.mark.parametrize("path", _model_modules(), ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_model_module_does_not_import_io(path):
    rel = path.relative_to(PACKAGE).with_suffix("")
    package = ".".join(("rangeloc", *rel.parts[:-1]))
    bad = sorted(n for n in _imports_of(path, package) if n == "rangeloc.io" or n.startswith("rangeloc.io."))
    assert not bad, f"{rel}: imports {bad}; I/O depends on the model, never the reverse"


def test_model_classes_have_no_file_loaders():
    assert not hasattr(rangeloc.Workspace, "load")
    assert not hasattr(rangeloc.Rig, "load")
    assert rangeloc.load_workspace is rangeloc.io.load_workspace
    assert rangeloc.load_rig is rangeloc.io.load_rig


def test_importing_the_model_loads_no_io_module():
    code = (
        "import sys\n"
        "import rangeloc, rangeloc.workspace, rangeloc.rig, rangeloc.solver, rangeloc.loci\n"
        "from rangeloc import Workspace, Rig, locate, simulate\n"
        "bad = sorted(m for m in sys.modules if m == 'rangeloc.io' or m.startswith('rangeloc.io.'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # ... and the loaders still come on first use.
    code = "import sys, rangeloc; rangeloc.load_workspace; sys.exit(0 if 'rangeloc.io.maps' in sys.modules else 1)"
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
