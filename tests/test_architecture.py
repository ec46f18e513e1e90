"""The layers: the law, the runner, the plants and the outputs name no vehicle; the vehicles never import the law."""

import ast
from pathlib import Path

import pytest

from mjtrack import vehicles
from mjtrack.vehicles.dynamics import KINDS

from conftest import ROOT

PKG = ROOT / "mjtrack"
GENERIC = [*sorted((PKG / "control").glob("*.py")), PKG / "runner.py", PKG / "hotloop.py",
           *sorted((PKG / "plants").glob("*.py")), *sorted((PKG / "outputs").glob("*.py"))]
NAMES = sorted(set(vehicles.VEHICLES) | set(KINDS))
VEHICLE_MODULES = sorted(p.stem for p in (PKG / "vehicles").glob("*.py") if p.stem not in ("__init__", "base",
                                                                                          "dynamics"))


def _docstrings(tree) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def _imports(tree) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = "." * node.level + (node.module or "")
            out += [base] + [f"{base}.{a.name}" for a in node.names]
    return out


@pytest.mark.parametrize("path", GENERIC, ids=lambda p: str(p.relative_to(PKG)))
def test_generic_layers_name_no_vehicle(path):
    tree = ast.parse(path.read_text())
    docs = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        words = []
        if isinstance(node, ast.Name):
            words = [node.id]
        elif isinstance(node, ast.Attribute):
            words = [node.attr]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            words = [node.value]
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.arg)):
            words = [getattr(node, "name", None) or node.arg]
        found += [w for w in words for name in NAMES if name in w.lower()]
    found += [m for m in _imports(tree) for v in VEHICLE_MODULES if m.endswith(f"vehicles.{v}") or m.endswith(f".{v}")]
    assert not found, f"{path.name} names a vehicle: {sorted(set(found))}"


@pytest.mark.parametrize("path", sorted((PKG / "vehicles").glob("*.py")), ids=lambda p: p.name)
def test_the_vehicles_never_import_the_law_the_runner_or_the_plants(path):
    bad = [m for m in _imports(ast.parse(path.read_text()))
           if m.lstrip(".").split(".")[0] in ("control", "runner", "hotloop", "plants", "outputs", "scenario")
           or m.startswith("mjtrack.control")]
    assert not bad, f"{path.name} imports {bad}"
