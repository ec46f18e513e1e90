"""The layers: the law, the runner, the plants and the outputs name no vehicle; the vehicles never
import the law; each vehicle's law is compiled from its own forces, with no switch over vehicles."""

import ast
import re
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from mjtrack.support import specialise
from mjtrack import vehicles

from conftest import ROOT

PKG = ROOT / "mjtrack"
GENERIC = [*(f for room in ("control", "plants", "sim", "verdict", "outputs", "envs") for f in sorted((PKG / room).glob("*.py"))),
           PKG / "support" / "specialise.py",
           *(PKG / "vehicles" / f for f in ("base.py", "dynamics.py", "equations.py", "slot.py"))]
# The modules that define a vehicle's model (the vehicles package also holds generic ones: base, mjcf, ...).
VEHICLE_MODULES = sorted({c.__module__.rpartition(".")[2] for c in
                          [*vehicles.VEHICLES.values(), *(v for d in vehicles.VARIANTS.values() for v in d.values())]})
NAMES = sorted(set(vehicles.VEHICLES) | set(VEHICLE_MODULES))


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
    # a name as a word of its own, snake_case included ("ship_circle"), not inside another ("shipped")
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
        found += [w for w in words for name in NAMES if re.search(rf"(?<![a-z]){name}(?![a-z])", w.lower())]
    found += [m for m in _imports(tree) for v in VEHICLE_MODULES if m.endswith(f"vehicles.{v}") or m.endswith(f".{v}")]
    assert not found, f"{path.name} names a vehicle: {sorted(set(found))}"


@pytest.mark.parametrize("path", sorted((PKG / "vehicles").glob("*.py")), ids=lambda p: p.name)
def test_the_vehicles_never_import_the_law_the_runner_or_the_plants(path):
    bad = [m for m in _imports(ast.parse(path.read_text()))
           if m.lstrip(".").split(".")[0] in ("control", "sim", "plants", "outputs", "inputs", "verdict", "studies")
           or m.startswith("mjtrack.control")]
    assert not bad, f"{path.name} imports {bad}"


#: The floors of the house, from the ground up: a room imports only from its own floor or below it, at
#: the top of a module or inside a function alike. ``mjtrack/__init__.py`` (the face) stands above all.
FLOORS = [("errors", "support"), ("vehicles",), ("control",), ("plants",), ("verdict",), ("inputs",), ("sim",),
          ("outputs",), ("api",), ("studies", "envs"), ("cli",), ("__main__",)]


def _room(dotted: str) -> str:
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _floor(room: str) -> int:
    return len(FLOORS) if room == "__init__" else next(i for i, rooms in enumerate(FLOORS) if room in rooms)


def upward_imports(package) -> list[str]:
    """Every import in ``package`` (an mjtrack tree) that reaches a room on a higher floor than its own."""
    found = []
    for f in sorted(package.rglob("*.py")):
        parts = list(f.relative_to(package.parent).with_suffix("").parts)
        here = parts[:-1]  # the package a relative import starts from
        me = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                mod = ".".join(here[:len(here) - node.level + 1] + [node.module or ""]).strip(".") if node.level \
                    else node.module or ""
                targets = [f"{mod}.{a.name}" for a in node.names] if mod == package.name else [mod]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t.split(".")[0] == package.name and _room(t) != "__version__" \
                        and _floor(_room(t)) > _floor(_room(me)):
                    found.append(f"{f.relative_to(package)}:{node.lineno} imports {t}")
    return found


def test_no_import_runs_back_up_a_floor():
    # every entry at the top is a room on a floor, and the top holds no more than these
    assert {f.name.removesuffix(".py") for f in PKG.iterdir() if f.name != "__pycache__"} - {"__init__"} == \
        {r for rooms in FLOORS for r in rooms}
    assert upward_imports(PKG) == []


def test_an_import_back_up_a_floor_is_found(tmp_path):
    # the check above can fail: the plants reaching for the runner, at a function's start, is named
    import shutil

    pkg = shutil.copytree(PKG, tmp_path / "mjtrack", ignore=shutil.ignore_patterns("__pycache__"))
    flow = pkg / "plants" / "flow.py"
    flow.write_text(flow.read_text() + "\n\ndef late():\n    from ..sim import runner  # noqa: F401\n")
    assert upward_imports(pkg) == [f"plants/flow.py:{len(flow.read_text().splitlines())} imports mjtrack.sim"]


def test_a_template_binds_to_one_vehicle_and_no_other():
    hover = specialise.specialise(specialise.HOTLOOP, "mjtrack.vehicles.hovercraft")
    auv = specialise.specialise(specialise.HOTLOOP, "mjtrack.vehicles.auv")
    assert hover is not auv and hover is specialise.specialise(specialise.HOTLOOP, "mjtrack.vehicles.hovercraft")
    kernel = sys.modules[specialise.specialised_name(specialise.KERNEL, "mjtrack.vehicles.hovercraft")]
    assert kernel.forces_v_to is vehicles.hovercraft.forces_v_to
    assert kernel.damping_to is vehicles.hovercraft.damping_to
    text = open(kernel.__file__).read()
    assert "mjtrack.vehicles.slot" not in text and "auv" not in text
    # The kernel's (2a)-(2b) are the hovercraft's specialised copy, not the unbound template.
    equations = sys.modules[specialise.specialised_name(specialise.EQUATIONS, "mjtrack.vehicles.hovercraft")]
    assert kernel.v_dot_to is equations.v_dot_to and kernel.torque_drift_to is equations.torque_drift_to


def test_the_unspecialised_template_says_what_to_do():
    from mjtrack.vehicles import equations

    with pytest.raises(RuntimeError, match="for_vehicle"):
        equations.forces_v_to(None, None, None, None, None)


def test_a_forces_module_without_the_four_functions_is_refused():
    with pytest.raises(ImportError, match="lacks forces_v_to, forces_w_to, damping_to, angular_damping_to"):
        specialise.specialise(specialise.KERNEL, "mjtrack.support.geometry")


@pytest.mark.parametrize("dims", [None, "(2, 1, 1)[:2]", "(2, 1.0, 1)", "(2, 1, 2)", "(0, 1, 1)", "(2, 1, -1)",
                                  "(2, 1, 1)"])
def test_a_forces_module_without_valid_dims_is_refused(tmp_path, monkeypatch, dims):
    # DIMS are the law's compile-time sizes: a module without them, or with sizes no vehicle has (n_a > n_w,
    # a float), must not reach the compiler. The last case, the hovercraft's own, is accepted.
    line = "" if dims is None else f"DIMS = {dims}\n"
    (tmp_path / "mjtrack_test_dims.py").write_text(
        "from mjtrack.vehicles.hovercraft import angular_damping_to, damping_to, forces_v_to, forces_w_to\n" + line)
    monkeypatch.syspath_prepend(str(tmp_path))  # (which invalidates the import caches)
    monkeypatch.delitem(sys.modules, "mjtrack_test_dims", raising=False)  # the last case's module
    if dims == "(2, 1, 1)":  # its copies go to this test's directory, not to the cache
        monkeypatch.setattr(specialise._jit, "cache_dir", lambda: tmp_path)
        monkeypatch.setattr(specialise, "_DONE", {})
        assert specialise.specialise(specialise.KERNEL, "mjtrack_test_dims").DIMS == (2, 1, 1)
        return
    with pytest.raises(ImportError, match=r"mjtrack_test_dims lacks DIMS = \(n, n_w, n_a\)"):
        specialise.specialise(specialise.KERNEL, "mjtrack_test_dims")


@pytest.mark.physics
def test_a_vehicles_specialised_law_is_cached_across_processes(tmp_path):
    # numba never caches a closure over a compiled function (its cache key pickles the cells, which
    # differ per process); the specialised law is a real module, so a second process loads it.
    code = ("from mjtrack import vehicles; from mjtrack.support import specialise; import numpy as np; "
            "m = vehicles.load('hovercraft').model; "
            "e = specialise.for_vehicle(specialise.EQUATIONS, m); "
            "e.v_dot(m.prm, m.M, m.inverse('M'), m.g1, np.ones(2), np.ones(1), np.eye(2), 1.0); "
            "print(sum(e.v_dot.stats.cache_hits.values()), sum(e.v_dot.stats.cache_misses.values()))")
    env = {"XDG_CACHE_HOME": str(tmp_path), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert first.stdout.split() == ["0", "1"] and second.stdout.split() == ["1", "0"], (first, second)
    generated = list(tmp_path.rglob("specialised/*.py"))
    assert {p.name for p in generated} == {"mjtrack.vehicles.equations__mjtrack_vehicles_hovercraft.py"}


def test_the_cache_is_named_by_the_compiled_codes_sources_only(tmp_path):
    # Every source file named the cache, so an edit to the CLI or a figure recompiled every law (minutes).
    # Now only what compiled code can reach does; the full hash still names a campaign's inputs.
    import shutil

    from mjtrack.support import _jit

    pkg = shutil.copytree(PKG, tmp_path / "mjtrack", ignore=shutil.ignore_patterns("__pycache__"))
    names = {str(f.relative_to(pkg)) for f in _jit.compiled_sources(pkg)}
    # the seeds (they define compiled functions), and what they import without defining any
    assert {"control/kernel.py", "sim/loop.py", "vehicles/hovercraft.py", "support/specialise.py"} <= names
    assert {"control/gains.py", "errors.py", "vehicles/base.py"} <= names
    assert not names & {"cli.py", "sim/runner.py", "outputs/figures.py", "studies/campaign/execute.py"}
    before = _jit.source_hash(pkg, compiled=True), _jit.source_hash(pkg)

    def edited(rel):
        f = pkg / rel
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        try:
            return _jit.source_hash(pkg, compiled=True), _jit.source_hash(pkg)
        finally:
            f.write_text(text)

    cached, full = edited("cli.py")
    assert cached == before[0] and full != before[1]
    for rel in ("control/kernel.py", "control/gains.py", "vehicles/base.py"):
        cached, full = edited(rel)
        assert cached != before[0] and full != before[1], rel


def test_the_sources_list_kept_between_processes_follows_every_edit(tmp_path, monkeypatch):
    # compiled_sources keeps its list beside the caches, by each file's size and modification time: an
    # import that brings a file into the compiled code's reach must show at once, and its removal too.
    import shutil

    from mjtrack.support import _jit

    monkeypatch.setattr(_jit, "_CACHE_ROOT", tmp_path / "cache")
    pkg = shutil.copytree(PKG, tmp_path / "mjtrack", ignore=shutil.ignore_patterns("__pycache__"))
    kernel = pkg / "control" / "kernel.py"
    text = kernel.read_text()

    def names():
        return {str(f.relative_to(pkg)) for f in _jit.compiled_sources(pkg)}

    first = names()
    assert "cli.py" not in first and names() == first and list((tmp_path / "cache").glob("compiled-sources-*.json"))
    kernel.write_text(text + "from .. import cli  # noqa: F401\n")
    assert "cli.py" in names() and first < names()  # with everything the CLI imports
    kernel.write_text(text)
    assert names() == first

def test_pack_and_unpack_agree_on_every_field():
    from mjtrack.control import kernel

    rng = np.random.default_rng(0)
    n, nw, na, m2 = 3, 3, 2, 2
    shapes = {"prm": (7,), "M": (n, n), "Minv": (n, n), "keMinv": (n, n), "Ce": (n, n), "MKphi": (n, n),
              "Smd": (n, nw), "delta": (n,), "ke": (), "g1": (n,), "J": (nw, nw), "Jinv": (nw, nw), "Ja": (na, na),
              "Jainv": (na, na), "b": (), "c": (), "Kz2": (na, na), "Pinv": (m2, na), "rank_tol": ()}
    fields = {k: rng.standard_normal(s) if s else float(rng.standard_normal()) for k, s in shapes.items()}
    fields.update(act=np.array([1, 2]), unact=np.array([0]), gamma_kin=True, split=False)
    out = dict(zip(kernel.FIELDS, specialise.specialise(specialise.KERNEL, "mjtrack.vehicles.auv")
                   .unpack(*kernel.pack(fields))))
    assert set(out) == set(kernel.FIELDS) == set(fields)
    for k in kernel.FIELDS:
        assert_array_equal(np.asarray(out[k]), np.asarray(fields[k]), err_msg=k)


def test_a_copy_replaces_only_a_file_mjtrack_wrote(tmp_path):
    from mjtrack.errors import MjtrackError

    path = tmp_path / "copy.py"
    specialise._write(path, f"{specialise.HEADER} v1\n")
    specialise._write(path, f"{specialise.HEADER} v2\n")  # its own earlier copy: replaced
    assert path.read_text() == f"{specialise.HEADER} v2\n"
    mine = tmp_path / "mine.py"
    mine.write_text("a user's file\n")
    with pytest.raises(MjtrackError, match="refusing to replace .*mine.py: mjtrack did not write it"):
        specialise._write(mine, f"{specialise.HEADER} v1\n")
    assert mine.read_text() == "a user's file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.py", "mine.py"]  # no temporaries left


def test_a_vehicle_module_is_all_the_registration_there_is():
    # Every model class with from_mujoco is found by its name; a subclass that only swaps forces
    # (the AUV's diagonal model, read through the AUV) is not an MJCF type of its own.
    assert set(vehicles.VEHICLES) == {"auv", "hovercraft", "quadrotor", "ship"}
    assert all(cls.__module__ == f"mjtrack.vehicles.{name}" for name, cls in vehicles.VEHICLES.items())
