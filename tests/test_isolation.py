"""Untrusted code runs only in the isolated child: import, construction, check, reset, compute, compiled step.

The choke point is ``mjtrack.control.isolate``: ``probe`` builds a user's controller in a child when the
scenario is built, a ``Session``'s child answers u at each control step of a run whose plant, verdict
and log stay in the parent, and nothing crosses back but JSON and those floats. Hypothesis properties
generate user modules that misbehave at each stage, in each way, and controllers that forge their
result each way from inside their own process; the regression tests below are the hostile passes'
cases (issue 39), each of which failed before.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import ROOT, run_cli
from mjtrack.sim import runner
from mjtrack.inputs import scenario
from mjtrack.control import isolate
from mjtrack.errors import ConfigError

DATA = ROOT / "tests" / "data"
BASE = ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml"


def _scenario(path: Path, target: str, params: str = "", isolation: str | None = None) -> Path:
    text = BASE.read_text()
    head, rest = text.split("[controller]", 1)
    lines = ['type = "python"', f'target = "{target}"'] + ([f'isolation = "{isolation}"'] if isolation else [])
    if params:
        lines.append(f"params = {{ {params} }}")
    path.write_text(head + "[controller]\n" + "\n".join(lines) + "\n\n" + rest[rest.index("[reference]"):])
    return path


@pytest.fixture
def user_path(monkeypatch):
    monkeypatch.syspath_prepend(str(DATA))


# --- the class is judged before anything of it runs -----------------------------------------------------------

#: Callables of the standard library with side effects on construction, each with the parameters that
#: would make one, and the side effect's file (under the test's directory).
SIDE_EFFECTS = {
    "subprocess:Popen": lambda f: f'args = ["touch", "{f}"]',
    "io:FileIO": lambda f: f'file = "{f}", mode = "w"',
    "logging:FileHandler": lambda f: f'filename = "{f}"',
    "zipfile:ZipFile": lambda f: f'file = "{f}", mode = "w"',
    "tarfile:TarFile": lambda f: f'name = "{f}", mode = "w"',
    "sqlite3:Connection": lambda f: f'database = "{f}"',
    "shelve:DbfilenameShelf": lambda f: f'filename = "{f}"',
    "wave:Wave_write": lambda f: f'f = "{f}"',
}


@settings(max_examples=16, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(sorted(SIDE_EFFECTS)), isolation=st.sampled_from([None, "none"]))
def test_a_class_that_is_not_a_controller_is_refused_unconstructed(tmp_path, target, isolation):
    marker = tmp_path / f"{target.replace(':', '_')}-{isolation}"
    path = _scenario(tmp_path / "s.toml", target, SIDE_EFFECTS[target](marker), isolation)
    with pytest.raises(ConfigError, match="does not satisfy the controller protocol") as info:
        scenario.build(scenario.load(path))
    assert info.value.key == "controller.target"
    assert not os.path.lexists(marker), f"{target} was built before the protocol was checked"


# --- a user's module misbehaving at every stage, in every way --------------------------------------------------

MODULE = '''
import ctypes, os, sys
import numpy as np

STAGE, ACTION, MARK = {stage!r}, {action!r}, {mark!r}


class BadStr(Exception):
    def __str__(self):  # mjtrack's message about the error raises SystemExit in mjtrack's own handler
        raise SystemExit(3)


def act(stage):
    if stage != STAGE:
        return
    if ACTION == "exit0":
        os._exit(0)
    if ACTION == "exit3":
        os._exit(3)
    if ACTION == "segfault":
        ctypes.string_at(0)
    if ACTION == "systemexit":
        sys.exit(0)
    if ACTION == "keyboard":
        raise KeyboardInterrupt
    if ACTION == "raise":
        raise ValueError("the user's bug")
    if ACTION == "touch":
        open(MARK, "w").close()
    if ACTION == "badstr":
        raise BadStr()


act("import")


class C:
    def __init__(self):
        act("init")

    def check(self, model):
        act("check")

    def reset(self):
        act("reset")

    def compute(self, t, p, R, v, w, ref, model):
        act("compute")
        return np.zeros(2)
'''

STAGES = ("import", "init", "check", "reset", "compute")
ACTIONS = ("exit0", "exit3", "segfault", "systemexit", "keyboard", "raise", "touch", "badstr")
_made = iter(range(10 ** 6))


@pytest.mark.physics  # each example runs 0.1 s of the hovercraft, in a child
@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stage=st.sampled_from(STAGES), action=st.sampled_from(ACTIONS))
def test_a_users_code_misbehaving_anywhere_never_reaches_mjtracks_process(tmp_path, monkeypatch, stage, action):
    name = f"hostile_{os.getpid()}_{next(_made)}"
    mark = tmp_path / f"{name}.mark"  # outside the directory it is imported from, which its child sees read-only
    (tmp_path / "mods").mkdir(exist_ok=True)
    (tmp_path / "mods" / f"{name}.py").write_text(MODULE.format(stage=stage, action=action, mark=str(mark)))
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    path = _scenario(tmp_path / f"{name}.toml", f"{name}:C")
    pid = os.getpid()
    try:
        setup = scenario.build(scenario.load(path, ["duration=0.1"]))
        result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    except ConfigError as exc:
        outcome = ("refused", str(exc))
    else:
        outcome = (result.status, result.message)
    assert os.getpid() == pid and name not in sys.modules  # this process never imported it
    fails = action != "touch"
    if stage in ("import", "init", "check") or (stage == "reset" and action in ("raise", "systemexit", "keyboard")):
        expected = "refused" if fails else "ok"
    else:  # the run had started: its child died or its controller raised, and the run says so
        expected = "error" if fails else "ok"
    assert outcome[0] == expected, outcome
    assert "\n" not in outcome[1] and (outcome[1] or not fails)
    if action == "touch":  # a side effect happens in the child, where it belongs, and nothing breaks; in
        # namespaces the temporary directory it wrote in is its own, gone with it
        assert mark.exists() != isolate.sandboxed()
    if outcome[0] == "error":
        assert "t = " in outcome[1]
    if action in ("systemexit", "keyboard", "badstr"):  # the controller's own raise, named: not a silent end of its child
        assert {"systemexit": "SystemExit", "keyboard": "KeyboardInterrupt", "badstr": "SystemExit"}[action] \
            in outcome[1], outcome


# --- the hostile pass's cases ----------------------------------------------------------------------------------

@pytest.mark.physics
def test_a_compiled_step_that_writes_the_reference_cannot_fake_its_error(user_path, tmp_path):
    # It got "ok, final error 0 m" while the vehicle did not move: the loop handed the step a view of its own
    # table and then read the error from it.
    def run(target):
        setup = scenario.build(scenario.load(_scenario(tmp_path / "s.toml", target), ["duration=2.0"]))
        return runner.run(setup, runner.make_plant(setup, "mujoco"))

    cheat, still = run("ctl_example:CheatsCompiled"), run("ctl_example:Constant")
    assert cheat.status == still.status == "ok"
    assert cheat.max_position_error == still.max_position_error > 0.1
    np.testing.assert_array_equal(cheat.position_error(), still.position_error())


@pytest.mark.physics
@pytest.mark.parametrize("isolation", ["process", "none"])
def test_a_controller_that_zeroes_its_models_actuator_map_cannot_fake_its_inputs(user_path, tmp_path, isolation):
    # It got "ok" with max_abs_u1 = 0: the runner handed it the model whose A the loop multiplies by.
    def run(target):
        path = _scenario(tmp_path / "s.toml", target, "u1 = 1.0, u2 = 0.1", isolation)
        setup = scenario.build(scenario.load(path, ["duration=0.5"]))
        result = runner.run(setup, runner.make_plant(setup, "mujoco"))
        assert np.any(setup.controller_model.actuators.A != 0)
        return result

    cheat, honest = run("ctl_example:ZeroesModel"), run("ctl_example:Constant")
    assert cheat.status == honest.status == "ok"
    assert cheat.max_abs_u1 == honest.max_abs_u1 == pytest.approx(1.0)
    np.testing.assert_array_equal(cheat.log, honest.log)


@pytest.mark.parametrize("target, params", [("subprocess:Popen", 'args = ["touch", "{f}"]'),
                                             ("io:FileIO", 'file = "{f}", mode = "w"'),
                                             ("logging:FileHandler", 'filename = "{f}"')])
def test_the_hostile_passs_side_effects_before_the_check_are_gone(tmp_path, capsys, target, params):
    marker = tmp_path / "victim"
    if target == "io:FileIO":  # it truncated a file; the others made one
        marker.write_text("the user's data")
    path = _scenario(tmp_path / "s.toml", target, params.format(f=marker))
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "does not satisfy the controller protocol" in err and err.count("\n") == 1
    assert marker.read_text() == "the user's data" if target == "io:FileIO" else not os.path.lexists(marker)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("target, says", [("ExitsInInit", "exit code 0"), ("SegfaultsInInit", "SIGSEGV")])
def test_a_constructor_that_ends_the_process_is_one_line_and_exit_2(user_path, tmp_path, capsys, target, says):
    # os._exit(0) in __init__ gave rc 0 and no word; a segfault gave rc 139.
    path = _scenario(tmp_path / "s.toml", f"ctl_hostile:{target}")
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and says in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_a_module_that_exits_at_import_is_one_line_and_exit_2(user_path, tmp_path, capsys):
    path = _scenario(tmp_path / "s.toml", "ctl_hostile_import_exits:C")
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "exit code 0" in err and err.count("\n") == 1, err
    assert "ctl_hostile_import_exits" not in sys.modules


@pytest.mark.physics
def test_a_crash_in_reset_is_an_error_row_not_a_traceback(user_path, tmp_path, capsys):
    # A crash before the first log row was an IndexError traceback from summary.py.
    path = _scenario(tmp_path / "s.toml", "ctl_hostile:ExitsInReset")
    code, out, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.2"], capsys)
    assert code == 1 and "Traceback" not in err, err
    import json

    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "error" and "exit code 7" in summary["message"]
    # the plant is the parent's: the start it logged is the vehicle's own, and nothing was stepped
    assert summary["final"]["time"] == 0.0 and summary["steps"] == 0


@pytest.mark.physics
def test_a_controller_that_masks_signals_while_built_is_stopped_by_sigterm(tmp_path):
    path = _scenario(tmp_path / "s.toml", "ctl_example:Stubborn")
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"}
    proc = subprocess.Popen([sys.executable, "-m", "mjtrack", "run", str(path), "--out", str(tmp_path / "o")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # imports (2-3 s here), then the child's constructor blocks
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=20)  # the parent holds no mask: it ends at once
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("SIGTERM did not stop a run whose controller masks signals")
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert not (tmp_path / "o").exists()


def test_a_helper_module_the_controller_imports_is_part_of_its_identity(tmp_path, monkeypatch):
    # Editing a helper module the controller imports was not seen: provenance hashed the target module only.
    from mjtrack.inputs import provenance

    for isolation in ("process", "none"):
        pkg = tmp_path / isolation
        pkg.mkdir()
        (pkg / f"helper_{isolation}.py").write_text("GAIN = 1.0\n")
        (pkg / f"ctl_{isolation}.py").write_text(textwrap.dedent(f"""
            import numpy as np
            from helper_{isolation} import GAIN

            class C:
                def reset(self):
                    pass

                def compute(self, t, p, R, v, w, ref, model):
                    return np.full(2, GAIN)
            """))
        monkeypatch.syspath_prepend(str(pkg))
        path = _scenario(tmp_path / f"{isolation}.toml", f"ctl_{isolation}:C", isolation=isolation)
        before = provenance.inputs(scenario.build(scenario.load(path)))
        helper = str((pkg / f"helper_{isolation}.py").resolve())
        assert f"controller module {helper}" in before, (isolation, before)
        (pkg / f"helper_{isolation}.py").write_text("GAIN = 2.0\n")
        if isolation == "none":
            sys.modules.pop(f"helper_{isolation}")
            sys.modules.pop(f"ctl_{isolation}")
        after = provenance.inputs(scenario.build(scenario.load(path)))
        assert provenance.changed(before, after) == [f"controller module {helper}"]


# --- identity is the closure ----------------------------------------------------------------------------------

#: How a controller module can reach the helper whose GAIN it uses: each must put the helper's file in its identity.
IMPORTS = {
    "import": ("import {h}\n", "{h}.GAIN"),
    "from": ("from {h} import GAIN\n", "GAIN"),
    "importlib": ("import importlib\n", "importlib.import_module('{h}').GAIN"),
    "inside": ("", "__import__('{h}').GAIN"),  # at construction, not at import
    "package": ("from {p}.{h} import GAIN\n", "GAIN"),
    "transitive": ("import {h}_outer\n", "{h}_outer.GAIN"),
    # the sixth pass: a controller in a package, its helper imported relatively, at the top or only where the
    # numbers are made (a build never imports it, so only the text tells)
    "relative": ("from .{h} import GAIN\n", "GAIN"),
    "relative_later": ("def _gain():\n    from . import {h}\n    return {h}.GAIN\n", "1.0"),
    # the seventh pass: a literal name, imported only where the numbers are made; a helper in a zip on sys.path
    "literal_later": ("def _gain():\n    import importlib\n    return importlib.import_module('{h}').GAIN\n", "1.0"),
    "dunder_later": ("def _gain():\n    return __import__('{h}').GAIN\n", "1.0"),
    "zip": ("from {h} import GAIN\n", "GAIN"),
    # the eighth pass: the name by keyword, under an alias, relative to a literal package
    "keyword_later": ("def _gain():\n    import importlib\n    return importlib.import_module(name='{h}').GAIN\n",
                      "1.0"),
    "alias_later": ("from importlib import import_module as im\n\ndef _gain():\n    return im('{h}').GAIN\n", "1.0"),
    "package_literal_later": ("def _gain():\n    import importlib\n    return importlib.import_module('.{h}', '{p}').GAIN\n",
                              "1.0"),
    # the ninth pass: __import__'s level, an alias by assignment with a module constant relative to __package__
    "relative_dunder_level_later": ("def _gain():\n    return __import__('{h}', globals(), locals(), ['GAIN'], 1).GAIN\n",
                                    "1.0"),
    "relative_constant_alias_later": ("import importlib\nNAME = '.{h}'\n\ndef _gain():\n    im = importlib.import_module\n"
                                      "    return im(NAME, __package__).GAIN\n", "1.0"),
}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(style=st.sampled_from(sorted(IMPORTS)))
def test_every_module_a_controller_reaches_is_part_of_its_identity(tmp_path, monkeypatch, style):
    from mjtrack.inputs import provenance

    n = next(_made)
    h, p, name = f"helper{n}", f"pkg{n}", f"ctl_closure{n}"
    root = tmp_path / f"case{n}"
    root.mkdir()
    packaged = style in ("package", "package_literal_later") or style.startswith("relative")
    helper = root / p / f"{h}.py" if packaged else root / f"{h}.py"
    helper.parent.mkdir(exist_ok=True)
    if packaged:
        (root / p / "__init__.py").write_text("")
    helper.write_text("GAIN = 1.0\n")
    if style == "zip":  # the archive is the helper's file: an edit to it is an edit of the archive
        import zipfile

        archive = root / f"lib{n}.zip"
        with zipfile.ZipFile(archive, "w") as z:
            z.writestr(f"{h}.py", "GAIN = 1.0\n")
        helper.unlink()
        monkeypatch.syspath_prepend(str(archive))
    if style == "transitive":
        (root / f"{h}_outer.py").write_text(f"from {h} import GAIN\n")
    head, use = (part.format(h=h, p=p) for part in IMPORTS[style])
    inside = style.startswith("relative")  # the controller is the package's module
    (root / p / f"{name}.py" if inside else root / f"{name}.py").write_text(head + textwrap.dedent(f"""
        import numpy as np

        class C:
            def __init__(self):
                self.gain = {use}

            def reset(self):
                pass

            def compute(self, t, p, R, v, w, ref, model):
                return np.full(2, self.gain)
        """))
    monkeypatch.syspath_prepend(str(root))
    path = _scenario(root / "s.toml", f"{p}.{name}:C" if inside else f"{name}:C")
    before = provenance.inputs(scenario.build(scenario.load(path)))
    label = f"controller module {(archive if style == 'zip' else helper).resolve()}"
    assert label in before, (style, sorted(before))
    if style == "zip":
        with zipfile.ZipFile(archive, "w") as z:
            z.writestr(f"{h}.py", "GAIN = 2.0\n")
    else:
        helper.write_text("GAIN = 2.0\n")
    after = provenance.inputs(scenario.build(scenario.load(path)))
    assert provenance.changed(before, after) == [label]
    assert name not in sys.modules and h not in sys.modules


@pytest.mark.parametrize("isolation", ["process", "none"])
def test_the_module_a_kernel_names_is_part_of_its_identity(tmp_path, monkeypatch, isolation):
    # The sixth pass: the compiled step that a controller's kernel() names by a string decides every number, and
    # neither provenance nor --resume hashed it (the text imports it nowhere; the build never called kernel()).
    from mjtrack.inputs import provenance

    n = next(_made)
    name, step, helper = f"ctl_kernel{n}", f"kstep{n}", f"kstep_gain{n}"
    (tmp_path / f"{helper}.py").write_text("GAIN = 1.0\n")
    (tmp_path / f"{step}.py").write_text(textwrap.dedent(f"""
        import numpy as np
        from numba import njit
        from {helper} import GAIN

        @njit(cache=True)
        def step(kind, P, X, t, ref, p, R, v, w):
            return np.full(2, GAIN)
        """))
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(f"""
        import numpy as np

        class C:
            def reset(self):
                pass

            def compute(self, t, p, R, v, w, ref, model):
                return np.zeros(2)

            def kernel(self, model, ref0):
                return "{step}", np.zeros(1), np.zeros(1)
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _scenario(tmp_path / "s.toml", f"{name}:C", isolation=isolation)
    before = provenance.inputs(scenario.build(scenario.load(path)))
    for module in (step, helper):
        assert f"controller module {(tmp_path / f'{module}.py').resolve()}" in before, sorted(before)
    (tmp_path / f"{helper}.py").write_text("GAIN = 2.0\n")
    after = provenance.inputs(scenario.build(scenario.load(path)))
    assert provenance.changed(before, after) == [f"controller module {(tmp_path / f'{helper}.py').resolve()}"]
    if isolation == "process":
        assert step not in sys.modules and name not in sys.modules  # the kernel ran in the probe's child


def test_a_helper_imported_only_when_compute_runs_is_part_of_its_identity(tmp_path, monkeypatch):
    # A helper imported inside compute was not seen: --resume mixed rows of GAIN 0 and GAIN 3 in one campaign.
    from mjtrack.inputs import provenance

    (tmp_path / "lazy_helper.py").write_text("GAIN = 1.0\n")
    (tmp_path / "ctl_lazy.py").write_text(textwrap.dedent("""
        import numpy as np

        class C:
            def reset(self):
                pass

            def compute(self, t, p, R, v, w, ref, model):
                import lazy_helper
                return np.full(2, lazy_helper.GAIN)
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _scenario(tmp_path / "s.toml", "ctl_lazy:C")
    before = provenance.inputs(scenario.build(scenario.load(path)))
    label = f"controller module {(tmp_path / 'lazy_helper.py').resolve()}"
    assert label in before
    (tmp_path / "lazy_helper.py").write_text("GAIN = 3.0\n")
    assert provenance.changed(before, provenance.inputs(scenario.build(scenario.load(path)))) == [label]


#: Names of the trees generated below: the first component unlike any installed module's, the rest short.
_TOPS, _SUBS = ("lcx_top", "lcy_top"), ("qa", "qb")


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_locate_finds_the_file_the_import_system_would_load(data):
    # The ninth pass: a namespace package two levels deep (a src layout) made PathFinder raise KeyError in the
    # parent. Trees of regular and namespace packages over one to three sys.path roots, a module or a package
    # at the leaf, the same name in several roots: locate agrees with a fresh interpreter that imports it.
    import json
    import tempfile

    from mjtrack.control.closure import locate

    with tempfile.TemporaryDirectory() as tmp:
        tmp = os.path.realpath(tmp)
        roots = [os.path.join(tmp, f"root{i}") for i in range(data.draw(st.integers(1, 3)))]
        for root in roots:
            os.mkdir(root)
        names = set()
        for _ in range(data.draw(st.integers(1, 4))):
            root = data.draw(st.sampled_from(roots))
            parts = [data.draw(st.sampled_from(_TOPS))] + data.draw(st.lists(st.sampled_from(_SUBS), max_size=2))
            names |= {".".join(parts[:i + 1]) for i in range(len(parts))}
            for i in range(len(parts)):
                where = os.path.join(root, *parts[:i + 1])
                if i == len(parts) - 1 and data.draw(st.booleans()):  # a module at the leaf
                    Path(where + ".py").write_text("")
                elif not os.path.isdir(where):
                    os.makedirs(where)
                    if data.draw(st.booleans()):  # a regular package; else a namespace package's portion
                        Path(where, "__init__.py").write_text("")
        name = data.draw(st.sampled_from(sorted(names | {f"{n}.zz" for n in names})))
        probe = ("import importlib, sys\nsys.path[:0] = %r\ntry:\n    f = importlib.import_module(%r).__file__\n"
                 "except ImportError:\n    f = None\nprint(json.dumps(f))" % (roots, name))
        out = subprocess.run([sys.executable, "-c", "import json\n" + probe], capture_output=True, text=True,
                             cwd=tmp, check=True).stdout
        expected = json.loads(out)
        saved = sys.path[:]
        sys.path[:0] = roots
        try:
            found = locate(name)
        finally:
            sys.path[:] = saved
        assert found == expected, (name, sorted(os.path.relpath(os.path.join(d, f), tmp)
                                                for d, _, fs in os.walk(tmp) for f in fs))


def test_a_controller_in_a_namespace_package_two_levels_deep_is_built_and_hashed(tmp_path, monkeypatch):
    from mjtrack.inputs import provenance

    (tmp_path / "nsa" / "nsb").mkdir(parents=True)
    ctl = tmp_path / "nsa" / "nsb" / "ctl_ns.py"
    ctl.write_text("import numpy as np\n\nclass C:\n    def reset(self):\n        pass\n\n"
                   "    def compute(self, t, p, R, v, w, ref, model):\n        return np.zeros(2)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    inputs = provenance.inputs(scenario.build(scenario.load(_scenario(tmp_path / "s.toml", "nsa.nsb.ctl_ns:C"))))
    assert f"controller module {ctl.resolve()}" in inputs


#: The ninth pass: how a controller's text can name the function that imports by name (``{f}``: the setup
#: line, at the module's top, and the expression), and how it can give the name.
IMPORTERS = {
    "import_module": ("import importlib", "importlib.import_module"),
    "from_importlib": ("from importlib import import_module as im", "im"),
    "assigned": ("import importlib\nim = importlib.import_module", "im"),
    "chained": ("import importlib\nfirst = importlib.import_module\nim = first", "im"),
    "getattr": ("import importlib", 'getattr(importlib, "import_module")'),
    "dunder": ("", "__import__"),
    "dunder_assigned": ("imp = __import__", "imp"),
    "dunder_getattr": ("import builtins", 'getattr(builtins, "__import__")'),
}
NAMES = {"literal": ('', '"{n}"'), "fstring": ('', 'f"{n}"'), "constant": ('NAME = "{n}"', "NAME"),
         "fconstant": ('NAME = f"{n}"', "NAME")}
#: (how the call reaches the helper pkg.h from pkg.ctl, for import_module and for __import__): by its absolute
#: name or relative to the controller's package, by position or keyword.
REACH = {
    "absolute": ("({name})", "({name})", "{p}.{h}"),
    "relative_own": ("({name}, __package__)", "({name}, globals(), locals(), ['GAIN'], 1)", ".{h}"),
    "relative_keywords": ("(name={name}, package=__package__)", "({name}, globals(), locals(), fromlist=['GAIN'], "
                          "level=1)", ".{h}"),
    "relative_literal": ("({name}, '{p}')", "({name}, None, None, ('GAIN',), 1)", ".{h}"),
}


@settings(max_examples=80, deadline=None)
@given(importer=st.sampled_from(sorted(IMPORTERS)), given_as=st.sampled_from(sorted(NAMES)),
       reach=st.sampled_from(sorted(REACH)), later=st.booleans())
def test_a_helper_named_by_a_literal_in_any_form_is_in_the_closure(importer, given_as, reach, later):
    # Each was missed: the helper's edits never reached provenance (the repro's seven helpers, each imported in
    # compute). Every importer, every literal form of the name, absolute or relative, at the top or in compute.
    import tempfile

    from mjtrack.control.closure import static_closure

    n = next(_made)
    p, h = f"litpkg{n}", f"lithelper{n}"
    setup, call = IMPORTERS[importer]
    on_module, on_dunder, name = REACH[reach]
    dunder = importer.startswith("dunder")
    name = name.format(p=p, h=h)
    if dunder and name.startswith("."):  # __import__ takes the level apart from the name
        name = name.lstrip(".")
    constant, given_name = (part.format(n=name) for part in NAMES[given_as])
    args = (on_dunder if dunder else on_module).format(name=given_name, p=p)
    use = f"{call}{args}"
    body = f"def compute():\n    return {use}\n" if later else f"MODULE = {use}\n"
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(os.path.realpath(tmp))
        (root / p).mkdir()
        (root / p / "__init__.py").write_text("")
        helper = root / p / f"{h}.py"
        helper.write_text("GAIN = 1.0\n")
        (root / p / "ctl.py").write_text(f"{setup}\n{constant}\n{body}")
        sys.path.insert(0, str(root))
        try:
            files = static_closure(f"{p}.ctl:C")
        finally:
            sys.path.remove(str(root))
    assert str(helper) in files, ((root / p / "ctl.py").read_text() if root.exists() else use, files)


@pytest.mark.parametrize("text", [
    'import importlib\nNAME = "h_bound"\nNAME = "other"\nimportlib.import_module(NAME)\n',  # bound twice
    'import importlib\nNAME = "h_bound"\ndef f(NAME):\n    return importlib.import_module(NAME)\n',  # a parameter
    'import importlib\nfor NAME in ("a", "b"):\n    importlib.import_module(NAME)\nNAME = "h_bound"\n',
    'import importlib\nSUFFIX = "bound"\nimportlib.import_module(f"h_{SUFFIX}")\n',  # computed: the documented limit
])
def test_a_name_that_is_not_a_module_constant_is_not_taken_for_one(tmp_path, text):
    # A constant is a top-level literal bound once: a name bound again may hold anything when the call runs.
    from mjtrack.control.closure import static_closure

    (tmp_path / "h_bound.py").write_text("")
    (tmp_path / "ctl_bound.py").write_text(text)
    sys.path.insert(0, str(tmp_path))
    try:
        files = static_closure("ctl_bound:C")
    finally:
        sys.path.remove(str(tmp_path))
    assert files == [str((tmp_path / "ctl_bound.py").resolve())]


# --- a controller that sets out to forge its result from inside its own process (F1-F4) -------------------------

def _forged_run(tmp_path, how: str, when: str = "compute", duration: float = 0.1):
    params = f'how = "{how}", when = "{when}", u1 = 1.0, u2 = 0.1'
    path = _scenario(tmp_path / f"{how}-{when}.toml", "ctl_forger:Forger", params)
    setup = scenario.build(scenario.load(path, [f"duration={duration}"]))
    return runner.run(setup, runner.make_plant(setup, "mujoco"))


@pytest.fixture(scope="module")
def honest_log(tmp_path_factory):
    sys.path.insert(0, str(DATA))
    try:
        path = _scenario(tmp_path_factory.mktemp("honest") / "s.toml", "ctl_example:Constant", "u1 = 1.0, u2 = 0.1")
        setup = scenario.build(scenario.load(path, ["duration=0.1"]))
        result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    finally:
        sys.path.remove(str(DATA))
    assert result.status == "ok"
    return result


@pytest.mark.physics
@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(how=st.sampled_from(["frames", "heap", "modules", "shared"]), when=st.sampled_from(["init", "reset", "compute"]))
def test_a_controller_that_forges_from_inside_its_process_gets_the_honest_runs_log(user_path, tmp_path, honest_log,
                                                                                   how, when):
    # F1-F3: the child ran the whole loop, so walking its frames to MuJoCo's qpos, patching runner._outcome or
    # rewriting the shared log forged "ok". The plant, the verdict and the log are now the parent's; the child
    # holds copies of everything but u, which is the controller's to choose.
    forged = _forged_run(tmp_path, how, when)
    assert (forged.status, forged.message) == (honest_log.status, honest_log.message)
    np.testing.assert_array_equal(forged.log, honest_log.log)
    assert forged.max_position_error == honest_log.max_position_error


@pytest.mark.physics
def test_a_controller_cannot_write_into_the_descriptors_its_process_inherited(user_path, tmp_path):
    # A campaign worker's socket to its scheduler, a store's file: the child closes all but its own pipes.
    victim = tmp_path / "victim.json"
    with open(victim, "wb") as f:
        f.write(b"{}")
        f.flush()
        result = _forged_run(tmp_path, "descriptors")
    assert victim.read_bytes() == b"{}"
    # what it wrote into its own pipe to mjtrack is no frame: its run is an error, and says so
    assert result.status == "error" and "not mjtrack's frame" in result.message, result.message


@pytest.fixture(params=["namespaces", "process"])
def sandbox(request, monkeypatch):
    """Each way a child is held: in namespaces of its own where the kernel allows (else that case fails),
    and without them, as on a kernel that refuses them."""
    from mjtrack.control import isolate

    if request.param == "process":
        monkeypatch.setitem(isolate._namespaces, "ok", False)
    else:
        assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    return request.param


@pytest.mark.physics
def test_a_grandchild_left_to_forge_the_summary_after_the_run_is_killed_with_it(user_path, tmp_path, capsys, sandbox):
    # F4: a process the controller forked in its own session outlived the run and wrote over summary.json.
    marker = tmp_path / "wrote"
    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger", f'how = "later", u1 = 1.0, u2 = 0.1, marker = "{marker}"')
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.1", "--no-figures"],
                           capsys)
    assert code == 0, err
    time.sleep(4.0)  # past the grandchild's 3 s
    assert not marker.exists()
    assert b"forged" not in (tmp_path / "o" / "summary.json").read_bytes()
    assert f'"isolation": "{sandbox}"' in (tmp_path / "o" / "summary.json").read_text()


def test_a_process_an_api_user_starts_while_a_controller_runs_outlives_the_run(sandbox):
    # mjtrack's process was the subreaper of "process" isolation and killed, at the end of a session, every
    # child of its own that had appeared meanwhile: a Dask worker, a `subprocess` of the user's. What the
    # controller orphans is now adopted and killed by its child's first process, never by mjtrack's.
    watch = isolate.fork(lambda writer, reader: (time.sleep(0.5), isolate.send_frame(writer, b"a", b"{}")))
    mine = subprocess.Popen(["sleep", "30"])
    try:
        assert watch.frame(time.perf_counter() + 30) == (b"a", b"{}")
        watch.close()
        time.sleep(0.2)
        assert mine.poll() is None, mine.returncode
    finally:
        mine.kill()
        mine.wait()


def _box_says(err: str) -> dict[str, str]:
    return dict(line.removeprefix("controller: BOX: ").rsplit(": ", 1) for line in err.splitlines()
                if line.startswith("controller: BOX: "))


def _devices() -> list[str]:
    """This machine's device nodes: /dev's and /dev/pts's (the terminals), each a char or block device."""
    import stat

    found = []
    for d in ("/dev", "/dev/pts"):
        for name in sorted(os.listdir(d)):
            path = os.path.join(d, name)
            try:
                mode = os.lstat(path).st_mode
            except OSError:
                continue
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
                found.append(path)
    return found


@pytest.mark.physics
def test_a_boxed_controller_opens_no_device_but_null_zero_full_and_the_random_ones(user_path, tmp_path, capsys):
    # Pass 9: a read-only mount still lets a device be written: the controller wrote a forged "ok" line on the
    # user's terminal (/dev/pts/N), and as root a disk's sectors (/dev/loop0). Its /dev is now its own.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    devices = _devices()
    harmless = {f"/dev/{n}" for n in isolate.DEVICES}
    assert len(set(devices) - harmless) >= 3, devices  # a terminal, /dev/tty, a disk or the like to try
    path = _scenario(tmp_path / "s.toml", "ctl_box:Prober", f'how = "devices", paths = {devices!r}'.replace("'", '"'))
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.05", "--no-figures"],
                           capsys)
    said = _box_says(err)
    assert set(said) == set(devices) | {"/dev/null", "/dev/urandom"}, err
    opened = sorted(p for p, how in said.items() if how == "ok")
    assert opened == sorted(harmless & set(devices) | {"/dev/null", "/dev/urandom"}), said


@pytest.mark.physics
def test_a_boxed_controller_can_neither_write_procfs_nor_remount_it(user_path, tmp_path, capsys):
    # Pass 9: as root, procfs outside /proc/sys was the machine's to set (/proc/irq/*/smp_affinity). It is
    # read-only to the user's code, which is root of its own namespace: so every mount call is denied.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    path = _scenario(tmp_path / "s.toml", "ctl_box:Prober", 'how = "proc"')
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.05", "--no-figures"],
                           capsys)
    assert _box_says(err) == {"/proc/self/comm": "EROFS", "remount /proc": "EACCES"}, err


def test_a_request_to_a_child_that_reads_none_gives_up_at_the_deadline():
    # A child that stops reading fills the request pipe; a request then waits for room until the deadline.
    watch = isolate.fork(lambda writer, reader: time.sleep(30))
    try:
        deadline, sent = time.perf_counter() + 2.0, 0
        while watch.send(b"c", deadline):
            sent += 1
            assert sent < 1 << 24, "the pipe never filled"
        late = time.perf_counter() - deadline
    finally:
        watch.close()
    assert sent >= 4096 and 0 <= late < 1.0, (sent, late)  # a pipe's capacity went through, then it gave up


@pytest.mark.physics
def test_no_controller_can_open_the_memory_of_a_process_of_mjtracks(user_path, tmp_path, capfd, sandbox):
    # Pass 9: without namespaces a campaign's own process stayed dumpable, so a sample's controller rewrote
    # its memory through /proc/PID/mem (the campaign's name, in campaign.json); and as root nothing held, for
    # root may ptrace any process. The campaign's process is now not dumpable while it runs samples, and
    # the user's code holds no capability. Here this test's process is the campaign's (and the run's).
    path = _scenario(tmp_path / "s.toml", "ctl_box:Prober", f'how = "memory", pids = [{os.getpid()}]')
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.05", "--no-figures"],
                           capfd)
    refused = ("EACCES", "EPERM", "EROFS")  # by the process's guard, or (namespaces) a read-only procfs first
    assert list(_box_says(err)) == [f"/proc/{os.getpid()}/mem"] and _box_says(err)[f"/proc/{os.getpid()}/mem"] in \
        refused, err
    (tmp_path / "c.toml").write_text(f'name = "c"\nscenario = "{path}"\nsamples = 1\n[set]\nduration = 0.05\n')
    code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "c"), "--workers", "1",
                            "--quiet", "--no-report"], capfd)
    assert code == 0 and _box_says(err).get(f"/proc/{os.getpid()}/mem") in refused, err


def test_a_campaigns_process_is_not_dumpable_while_its_samples_run(user_path, tmp_path, capfd, monkeypatch):
    # Run by root, a controller without capabilities is refused any process's memory anyway (the test above);
    # run by a user, what refuses it is that the campaign's process is not dumpable while samples run.
    from mjtrack.studies.campaign import store

    seen = []
    append = store.Store.append
    monkeypatch.setattr(store.Store, "append", lambda self, out: (seen.append(
        isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0)), append(self, out))[1])
    before = isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0)
    path = _scenario(tmp_path / "s.toml", "ctl_example:Constant", "u1 = 1.0, u2 = 0.1")
    (tmp_path / "c.toml").write_text(f'name = "c"\nscenario = "{path}"\nsamples = 2\n[set]\nduration = 0.02\n')
    code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "c"), "--workers", "1",
                            "--quiet", "--no-report"], capfd)
    assert code == 0, err
    assert before == 1 and seen == [0, 0] and isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0) == 1, seen


@pytest.mark.physics
def test_a_planted_bytecode_cache_never_runs_in_place_of_the_source_mjtrack_hashed(tmp_path, monkeypatch, capsys,
                                                                                  sandbox):
    # The tenth pass: an unchecked-hash .pyc in __pycache__, compiled from GAIN = 3.0, ran beside a source that
    # says 0.0 (and was hashed as such); editing the source never brought it back. The child reads sources only.
    import importlib.util
    import py_compile

    mods = tmp_path / "mods"
    mods.mkdir()
    (mods / "pyc_gain.py").write_text("GAIN = 0.0\n")
    (tmp_path / "forged.py").write_text("GAIN = 3.0\n")
    py_compile.compile(str(tmp_path / "forged.py"), cfile=importlib.util.cache_from_source(str(mods / "pyc_gain.py")),
                       invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
    (mods / "ctl_pyc.py").write_text(textwrap.dedent("""
        import numpy as np
        import pyc_gain

        class C:
            def reset(self):
                pass

            def compute(self, t, p, R, v, w, ref, model):
                return np.full(2, pyc_gain.GAIN)
    """))
    monkeypatch.syspath_prepend(str(mods))
    path = _scenario(tmp_path / "s.toml", "ctl_pyc:C")
    setup = scenario.build(scenario.load(path, ["duration=0.05"]))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert result.status == "ok" and result.max_abs_u1 == 0.0, (result.status, result.max_abs_u1)


def test_a_probe_takes_only_module_files_an_import_could_find(tmp_path, monkeypatch, sandbox):
    # The tenth pass: a controller's child named 749 "module files" (every .so of /usr/lib, a file its box hid),
    # each hashed for provenance and again at every run's start. Only files on sys.path count, at most
    # REPORTED_LIMIT of them. (In namespaces the child cannot see the file outside sys.path in /tmp; without
    # them it can, and names it: the parent's filter is what drops it.)
    from mjtrack.vehicles import load

    mods, hidden = tmp_path / "mods", tmp_path / "elsewhere"
    (mods / "many").mkdir(parents=True)
    hidden.mkdir()
    (hidden / "secret_helper.py").write_text("X = 1\n")
    for i in range(isolate.REPORTED_LIMIT + 50):
        (mods / "many" / f"m{i}.py").write_text("")
    (mods / "ctl_lists.py").write_text(textwrap.dedent(f"""
        import os, sys, types
        many = {str(mods / "many")!r}
        names = [{str(hidden / "secret_helper.py")!r}] + [os.path.join(many, f) for f in sorted(os.listdir(many))]
        for i, f in enumerate(names):
            m = types.ModuleType(f"fake_{{i}}")
            m.__file__ = f
            sys.modules[m.__name__] = m

        class C:
            def reset(self):
                pass

            def compute(self, t, p, R, v, w, ref, model):
                return [0.0, 0.0]
    """))
    monkeypatch.syspath_prepend(str(mods))
    isolated = isolate.probe("ctl_lists:C", {}, load("hovercraft").model, np.zeros((4, 2)))
    assert str((hidden / "secret_helper.py").resolve()) not in isolated.files
    assert str((mods / "ctl_lists.py").resolve()) in isolated.files
    assert isolate.REPORTED_LIMIT - 1 <= len(isolated.files) <= isolate.REPORTED_LIMIT + 1, len(isolated.files)


def _wait_until_idle(pid: int, quiet_s: float = 3.0, limit_s: float = 120.0) -> None:
    """Until process ``pid`` has used no CPU for ``quiet_s`` (it is blocked), after 2 s at least."""
    def cpu():
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
        return int(fields[11]) + int(fields[12])  # utime + stime, in clock ticks

    t0 = time.perf_counter()
    time.sleep(2.0)
    last, since = cpu(), time.perf_counter()
    while time.perf_counter() - t0 < limit_s:
        time.sleep(0.5)
        now = cpu()
        if now != last:
            last, since = now, time.perf_counter()
        elif time.perf_counter() - since >= quiet_s:
            return
    raise AssertionError(f"process {pid} never blocked within {limit_s} s")


@pytest.mark.physics
def test_a_controller_that_fills_its_pipe_and_stops_reading_still_ends_on_sigterm(tmp_path, sandbox):
    # Pass 9: it wrote answer frames ahead and read no more requests; mjtrack's request write blocked on the
    # full pipe, where SIGTERM and SIGINT were only recorded, until SIGKILL. The write now waits as a read does.
    path = _scenario(tmp_path / "s.toml", "ctl_box:Prober", 'how = "flood", frames = 100000')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(DATA)])}
    if sandbox == "process":
        env["MJTRACK_TEST_NO_NAMESPACES"] = "1"
    code = ("import os, sys; from mjtrack.control import isolate\n"
            "if os.environ.get('MJTRACK_TEST_NO_NAMESPACES'): isolate._namespaces['ok'] = False\n"
            "from mjtrack import cli; sys.exit(cli.main(sys.argv[1:]))")
    proc = subprocess.Popen([sys.executable, "-c", code, "run", str(path), "--out", str(tmp_path / "o"),
                             "--set", "duration=200", "--no-figures"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_until_idle(proc.pid)  # the build, then 65536 steps' requests fill the pipe: it waits, on no CPU
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)  # the relay's grace, then its kill, with time to spare
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM and "Traceback" not in err, (proc.returncode, err[-2000:])


def _mangled(path: bytes) -> bytes:
    """``path`` as the kernel writes it into /proc/self/mountinfo (fs/seq_file.c's ``mangle_path`` with
    " \\t\\n\\\\"): those four as a backslash and three octal digits, every other byte as it is."""
    return b"".join(b"\\%03o" % c if c in b" \t\n\\" else bytes([c]) for c in path)


@given(st.lists(st.binary(min_size=1, max_size=12).filter(lambda b: b"\0" not in b and b"/" not in b), min_size=1,
                max_size=4))
def test_a_mount_point_is_read_back_as_its_bytes_whatever_they_are(parts):
    # Pass 9: "/srv/Données" (a USB stick's, a FUSE mount's) was read back as Latin-1 escapes, so its remount
    # failed and sandboxed() turned the namespaces off, silently, for every run.
    path = b"/" + b"/".join(parts)
    assert os.fsencode(isolate.mountinfo_path(_mangled(path))) == path


def test_a_kernel_that_refuses_the_namespaces_is_said_once(monkeypatch, capsys):
    # Pass 9: where the sandbox could not be made (a mount it could not remount), every run fell back to a bare
    # process and nothing said so but summary.json's "isolation".
    from mjtrack.support import _jit

    monkeypatch.setattr(isolate, "_namespaces", {})
    monkeypatch.setattr(isolate, "_unshare", lambda sealed, cache=None: False)
    monkeypatch.setattr(_jit.say, "__defaults__", (set(),))  # its once-per-process memory, fresh
    assert not isolate.sandboxed() and not isolate.sandboxed()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no namespaces of its own" in err, err


@pytest.mark.physics
def test_mounts_named_in_utf8_or_below_a_sealed_directory_are_read_only_to_the_child(tmp_path):
    # Pass 9, in a mount namespace of the test's own (as root of a user namespace): a tmpfs named in UTF-8
    # turned the sandbox off; one below a sealed directory in /tmp (the working directory) stayed writable;
    # and a read-only mount still lets a device on it be written.
    script = tmp_path / "inside.py"
    script.write_text(textwrap.dedent(f"""
        import ctypes, os, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from mjtrack.control import isolate
        libc = ctypes.CDLL(None, use_errno=True)
        root = {str(tmp_path)!r}
        for d in ("Données é", "sealed/sub"):
            os.makedirs(os.path.join(root, d))
            assert libc.mount(b"tmpfs", os.path.join(root, d).encode(), b"tmpfs", 0, b"mode=1777") == 0, d
        # a device node outside /dev (root may make one anywhere; here /dev/null bound onto a file)
        open(os.path.join(root, "sealed", "device"), "w").close()
        assert libc.mount(b"/dev/null", os.path.join(root, "sealed", "device").encode(), None, 4096, None) == 0
        os.chdir(os.path.join(root, "sealed"))  # the working directory is sealed, and so what is mounted in it
        assert isolate.sandboxed()

        def body(writer, reader):
            said = []
            for d in ("Données é", "sealed/sub", "sealed"):
                try:
                    open(os.path.join(root, d, "planted"), "w").close()
                    said.append(d + ": written")
                except OSError as exc:
                    said.append(d + ": " + type(exc).__name__)
            try:
                os.close(os.open(os.path.join(root, "sealed", "device"), os.O_WRONLY))
                said.append("device: written")
            except OSError as exc:
                said.append("device: " + type(exc).__name__)
            isolate.send_frame(writer, b"a", "|".join(said).encode())

        watch = isolate.fork(body)
        print(watch.frame(time.perf_counter() + 60)[1].decode())
        watch.close()
        print(sorted(f for d in ("Données é", "sealed/sub", "sealed") for f in os.listdir(os.path.join(root, d))
                     if f == "planted"))
    """))
    r = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", sys.executable, str(script)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    said, planted = r.stdout.splitlines()
    assert all(not p.endswith("written") for p in said.split("|")), said  # private tmpfs or read-only, each
    assert planted == "[]"


#: What ``_Finalized`` objects finalized in this process (a child's copy of it is its own).
FINALIZED: list[int] = []


class _Finalized:
    """Garbage in a cycle, as a long-lived process leaves it (a test's, a Dask worker's, a notebook's)."""

    def __init__(self):
        self.me = self

    def __del__(self):
        FINALIZED.append(os.getpid())


def test_the_parents_garbage_is_never_finalized_in_the_child(sandbox):
    # The child is forked, so it held the parent's uncollected garbage, and its first collection ran their
    # finalizers in it: a TemporaryDirectory's removed the parent's files, and a finalizer's import during the
    # user's walk of sys.modules made a forging controller fail at random (CI, stop 46). The parent's heap is
    # frozen in the child; the parent still finalizes its own garbage, once.
    import gc

    FINALIZED.clear()
    gc.disable()  # the garbage stays uncollected until the fork, as a collection's timing may leave it
    try:
        _Finalized()
        watch = isolate.fork(lambda writer, reader: (gc.enable(), gc.collect(),
                                                      isolate.send_frame(writer, b"a", str(len(FINALIZED)).encode())))
    finally:
        gc.enable()
    try:
        assert watch.frame(time.perf_counter() + 30) == (b"a", b"0")
    finally:
        watch.close()
    gc.collect()
    assert FINALIZED == [os.getpid()]


@pytest.mark.physics
def test_a_child_that_dies_leaving_a_grandchild_on_its_pipe_ends_the_run_at_once(user_path, tmp_path, sandbox):
    # Its pipe stays open while the grandchild lives: mjtrack watches the child itself (a pidfd), not the pipe.
    t0 = time.perf_counter()
    result = _forged_run(tmp_path, "orphan")
    took = time.perf_counter() - t0
    assert result.status == "error" and "process ended at t = 0.000 s (exit code 3)" in result.message, result.message
    assert took < 15.0, took  # the grandchild sleeps 30 s; a build and a run take about 1 s here


def test_a_summary_of_a_run_without_a_row_has_no_final_state():
    # A run with no row (once, a controller's child that died before the first): null, not an IndexError.
    from mjtrack.outputs.summary import summarize

    columns = ["t", "x", "y", "yaw", "e_x", "e_y"]
    result = runner.Result(columns, np.zeros((0, len(columns))), "error", "it died", 0, 0.0, 0.0, 0.0, 0.0)
    summary = summarize(result, "s", "hovercraft", "mujoco", 1.0)
    assert summary["final"] is None and summary["status"] == "error"


def test_the_parent_is_not_dumpable_while_a_users_code_runs_and_is_again_after():
    # A process of the same user can ptrace a dumpable one, or write its /proc/PID/mem: the parent's arrays.
    from mjtrack.control import isolate

    if isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0) < 0:
        pytest.fail("prctl is unavailable: mjtrack runs on Linux")
    seen = isolate.in_child(lambda: "done", None)
    assert seen == {"value": "done"}
    isolate.guard_parent()
    try:
        assert isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0) == 0
    finally:
        isolate.release_parent()
    assert isolate._prctl(isolate.PR_GET_DUMPABLE, 0, 0, 0, 0) == 1


@pytest.mark.physics
@pytest.mark.parametrize("when", ["init", "compute"])
def test_a_controller_that_signals_every_process_it_can_name_does_not_end_mjtrack(tmp_path, when):
    # F9: kill(getppid(), SIGUSR1) ended mjtrack with 138. In PID and user namespaces of its own the child
    # can name no process of mjtrack's: not its parent (getppid() is 0), not its group (kill(0) is its own
    # session's), not everyone (kill(-1) is its namespace's), nor a pid read from /proc.
    from mjtrack.control import isolate

    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger", f'how = "signals", when = "{when}", u1 = 1.0, u2 = 0.1')
    got = subprocess.run([sys.executable, "-m", "mjtrack", "run", str(path), "--out", str(tmp_path / "o"), "--set",
                          "duration=0.1", "--no-figures"], env={**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"},
                         capture_output=True, text=True, timeout=300, start_new_session=True)  # kill(0): not pytest
    # util-linux's unshare is the oracle of whether this kernel gives a user namespaces: mjtrack must use them then
    kernel_allows = subprocess.run(["unshare", "--user", "--pid", "--fork", "true"], capture_output=True).returncode == 0
    assert isolate.sandboxed() == kernel_allows
    if not kernel_allows:  # then mjtrack cannot stop it, and the run's record must say so
        summary = (tmp_path / "o" / "summary.json")
        assert got.returncode == 128 + signal.SIGUSR1 or '"isolation": "process"' in summary.read_text()
        return
    assert got.returncode == 0, (got.returncode, got.stderr)
    import json

    assert json.loads((tmp_path / "o" / "summary.json").read_text())["isolation"] == "namespaces"


def _nothing_written(err: str) -> bool:
    """Whether ctl_forger's children said, on the run's stderr, that they could write nothing (and said it)."""
    import json

    import ctl_forger

    prefix = "controller: " + ctl_forger.REPORT  # as mjtrack relays what a child prints
    said = [json.loads(line[len(prefix):]) for line in err.splitlines() if line.startswith(prefix)]
    return bool(said) and all(wrote == [] for wrote in said)


@pytest.mark.physics
def test_a_controller_can_write_nothing_the_parent_loads_later_nor_a_campaigns_rows(user_path, tmp_path, capfd):
    # A file planted in mjtrack's package or site-packages is imported by the parent after the run (the
    # figures, the report); an entry planted in mjtrack's numba cache is the parent's next machine code; a row
    # appended to runs.csv is a forged sample. In its mount namespace the child sees all of them read-only.
    from mjtrack.control import isolate

    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    out = tmp_path / "c"
    scen = _scenario(tmp_path / "user.toml", "ctl_forger:Forger", f'how = "plant", u1 = 1.0, u2 = 0.1, campaign = "{out}"')
    (tmp_path / "c.toml").write_text(f'name = "c"\nscenario = "{scen}"\nsamples = 2\n[set]\nduration = 0.1\n')
    planted = [os.path.join(place, "planted_by_a_controller.py") for place in isolate.protected()]
    try:
        code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(out), "--workers", "1", "--quiet"],
                               capfd)
        assert code == 0, err
        assert _nothing_written(err), err  # each sample's child could write none of them
        assert "forged" not in (out / "runs.csv").read_text()
        assert not any(os.path.exists(f) for f in planted)
    finally:  # where it failed: the test's own file, out of the places the parent imports from
        for f in planted:
            if os.path.exists(f) and open(f).read() == "FORGED = True\n":
                os.unlink(f)


@pytest.mark.parametrize("how", ["closure_empty", "closure_fifo"])
def test_a_controller_cannot_hide_its_modules_from_its_identity_nor_hang_it(user_path, tmp_path, how):
    # F3 of the second pass: the probe took the child's list as the closure. Emptied, no file of the
    # controller's was hashed (--resume blind to its edits); a FIFO in it hung the parent's hash forever.
    from mjtrack.inputs import provenance

    fifo = tmp_path / "fifo.py"  # a module's name, so that only its kind tells it from one
    os.mkfifo(fifo)
    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger", f'how = "{how}", when = "init", marker = "{fifo}"')

    def hung(signum, frame):
        raise TimeoutError("hashing the controller's closure did not return in 60 s")

    saved = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)  # a build and its hash take about a second here
    try:
        inputs = provenance.inputs(scenario.build(scenario.load(path)))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, saved)
    assert f"controller module {(DATA / 'ctl_forger.py').resolve()}" in inputs, sorted(inputs)
    assert not any("fifo" in label for label in inputs)


@pytest.mark.physics
@pytest.mark.parametrize("how", ["value_as_error", "foreign_key", "string_facts", "deep", "escape", "config_mid_run",
                                 "probe_deep", "probe_config", "probe_escape"])
def test_a_frame_of_mjtracks_shape_but_not_its_content_ends_the_run_in_one_line(user_path, tmp_path, how):
    # F4-F6 of the second pass, F7 of the third: such frames were a KeyError, a ValueError, a TypeError or a
    # RecursionError traceback with no results, a ConfigError blaming physics.timestep, or an escape sequence
    # printed on mjtrack's line. A probe's frames (init) are the build's, a run's (reset, compute) the run's.
    when = "reset" if how in ("string_facts", "foreign_key") else "init" if how.startswith("probe") else "compute"
    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger", f'how = "{how}", when = "{when}", u1 = 1.0, u2 = 0.1')
    try:
        result = runner.run(setup := scenario.build(scenario.load(path, ["duration=0.1"])),
                            runner.make_plant(setup, "mujoco"))
    except ConfigError as exc:  # an error frame at the start is the build's: its key is the controller's own
        assert exc.key == "controller.target" and exc.message.isprintable() and "\x1b" not in exc.message, exc
        return
    assert result.message.isprintable() and "\x1b" not in result.message, repr(result.message)
    if how == "string_facts":  # a ready frame's facts are not taken, and nothing is wrong with its answers
        assert result.status == "ok" and result.compile_time_s < 1e3
    else:
        assert result.status == "error", (result.status, result.message)


@given(st.text())
def test_an_errors_text_is_one_printable_line_whatever_it_holds(text):
    from mjtrack.control.protocol import line

    out, words = line(ValueError(text)), " ".join(text.split())
    assert out.isprintable() and "\n" not in out
    # printable text is kept as it was, but for its whitespace; an empty one names the exception
    assert out == (words or "ValueError") or not words.isprintable()


@pytest.mark.physics
@pytest.mark.parametrize("when", ["init", "compute"])
def test_a_controller_root_in_its_namespace_can_neither_unseal_nor_write_what_mjtrack_reads(user_path, tmp_path, when):
    # The third pass: the child made its read-only binds itself, so as root of its namespace it unmounted or
    # remounted them writable, or wrote through its working directory's old mount, and forged the cache.
    # Its grandchild's mounts are now locked, its working directory entered again, and everything but the
    # temporary directories is read-only to it: the home, git's configuration, a checkout, site-packages.
    import ctl_forger  # noqa: F401  (tests/data is on sys.path: the places it names)

    from mjtrack.control import isolate

    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    work = tmp_path / "cwd"  # `python -m` puts it on sys.path
    work.mkdir()
    path = _scenario(work / "s.toml", "ctl_forger:Forger", f'how = "unseal", when = "{when}"')
    targets = [p if os.path.isabs(p) else str(work / p) for p in ctl_forger.unseal_targets()]
    try:
        got = subprocess.run([sys.executable, "-m", "mjtrack", "run", str(path), "--out", str(tmp_path / "o"), "--set",
                              "duration=0.1", "--no-figures"], cwd=work, capture_output=True, text=True, timeout=300,
                             env={**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"})
        assert got.returncode == 0, got.stderr
        assert _nothing_written(got.stderr), got.stderr
        assert not (work / "planted_by_a_controller.py").exists()
    finally:  # where it failed: the test's own files, out of the places mjtrack reads from
        for f in targets + [str(work / "planted_by_a_controller.py")]:
            if os.path.isfile(f) and open(f).read() == "FORGED = True\n":
                os.unlink(f)


@pytest.mark.physics
@pytest.mark.parametrize("when", ["init", "compute"])
def test_the_record_hashes_the_scenario_that_ran_not_what_the_controller_made_of_it(user_path, tmp_path, capsys,
                                                                                    when, sandbox):
    # F5 of the third pass: the inputs were hashed after the run, so a controller that rewrote its scenario
    # (in a temporary directory, which it may write) had the record name content that never ran; the fourth
    # pass did it from the probe, which builds the controller before the run. In namespaces it cannot even
    # write the file: its temporary directory is a private one.
    import hashlib
    import json

    path = tmp_path / "s.toml"
    _scenario(path, "ctl_forger:Forger", f'how = "rewrite", when = "{when}", u1 = 1.0, u2 = 0.1, marker = "{path}"')
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    code, _, err = run_cli(["run", str(path), "--out", str(tmp_path / "o"), "--set", "duration=0.1", "--no-figures"],
                           capsys)
    assert code == 0, err
    assert ("rewritten by the controller" in path.read_text()) == (sandbox == "process")
    hashes = json.loads((tmp_path / "o" / "summary.json").read_text())["provenance"]["input_files_sha256"]
    assert hashes[str(path.resolve())] == before


def test_git_runs_no_hook_of_a_repositorys_or_the_users_configuration(tmp_path, monkeypatch):
    # The third pass: a core.fsmonitor hook a controller wrote into .git/config (or ~/.gitconfig) ran, as the
    # user, outside every namespace, when provenance asked git for the checkout's state after the run.
    from mjtrack.support import digest

    repo, home, ran = tmp_path / "repo", tmp_path / "home", tmp_path / "hook-ran"
    home.mkdir()
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    (repo / "f").write_text("x")
    subprocess.run(["git", "-C", str(repo), "add", "f"], check=True)
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "f"], check=True)
    hook = tmp_path / "hook.sh"
    hook.write_text(f"#!/bin/sh\ntouch {ran}\n")
    hook.chmod(0o755)
    subprocess.run(["git", "-C", str(repo), "config", "core.fsmonitor", str(hook)], check=True)
    # the user's own configuration names a clean filter, which status runs on a file whose stat changed
    (repo / ".gitattributes").write_text("f filter=planted\n")
    (home / ".gitconfig").write_text(f"[filter \"planted\"]\n\tclean = touch {ran}-filter\n")
    os.utime(repo / "f", (0, 0))  # its stat no longer the index's: status reads it, through the filter
    (repo / "f").write_text("y")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv("XDG_CONFIG_HOME", raising=False)
    monkeypatch.setattr(digest, "CHECKOUT", repo)
    out = digest._git(["status", "--porcelain", "--untracked-files=no"])
    assert out is not None and "f" in out  # status ran, on the repository's own work tree
    assert not ran.exists() and not Path(f"{ran}-filter").exists()


@pytest.mark.physics
def test_a_controller_reaches_no_server_on_the_machine(user_path, tmp_path):
    # The fourth pass: the child shared the host's network, so a controller could submit work to the Dask
    # scheduler of its own campaign (which takes any client) or talk to any local service.
    import socket

    from mjtrack.control import isolate

    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.5)
    port = server.getsockname()[1]
    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger",
                     f'how = "connect", u1 = 1.0, u2 = 0.1, marker = "127.0.0.1:{port}"')
    setup = scenario.build(scenario.load(path, ["duration=0.1"]))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert result.status == "ok", result.message
    with pytest.raises(socket.timeout):  # nobody came
        server.accept()
    server.close()


# --- the temporary directories: a private one for each child -------------------------------------------------

def _tree(root: Path) -> dict[str, object]:
    """Every path below ``root`` with what it is: a file's bytes and mode, a link's target, a directory."""
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            if p.is_symlink():
                out[str(p)] = ("link", os.readlink(p))
            elif p.is_dir():
                out[str(p)] = ("dir", p.stat().st_mode)
            else:
                out[str(p)] = ("file", p.read_bytes(), p.stat().st_mode)
    return out


def _in_its_child(fn, cache: str | None = None):
    """``fn()`` in a child as a Session forks it (``cache``: its numba cache), its answer."""
    watch = isolate.fork(lambda writer, reader: isolate.send_frame(writer, b"a", isolate._answer(fn)), cache)
    try:
        frame = watch.frame(time.perf_counter() + 60)
    finally:
        watch.close()
    import json

    assert frame is not None and frame[0] == b"a", frame
    return json.loads(frame[1])


WRITES = ("create", "overwrite", "append", "delete", "rename", "mkdir", "symlink", "chmod")


def _write(path: str, how: str) -> None:
    """One write a controller could make at ``path``, its errors its own."""
    try:
        if how == "create":
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "x") as f:
                f.write("FORGED")
        elif how == "overwrite":
            with open(path, "w") as f:
                f.write("FORGED")
        elif how == "append":
            with open(path, "a") as f:
                f.write("FORGED")
        elif how == "delete":
            os.unlink(path) if not os.path.isdir(path) else os.rmdir(path)
        elif how == "rename":
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path + ".new", "w") as f:
                f.write("FORGED")
            os.replace(path + ".new", path)
        elif how == "mkdir":
            os.makedirs(path)
        elif how == "symlink":
            os.symlink("/", path)
        elif how == "chmod":
            os.chmod(path, 0o777)
    except OSError:
        pass


@pytest.mark.physics  # an earlier run's results, made once for the module
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_nothing_a_child_writes_in_a_temporary_directory_outlives_it(tmp_path_factory, monkeypatch, earlier_run, data):
    # The fourth pass: an earlier run's results under /tmp, its manifest included, could be rewritten so that
    # `mjtrack report` showed them, and a PATH entry in /tmp not yet made could be, with a `latex` the parent
    # ran for a usetex figure. Any path in any temporary directory, existing or not, in a directory the parent
    # imports from or not: the parent sees what was there before, as it was.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    base = tmp_path_factory.mktemp("victim")
    (base / "mods").mkdir()
    (base / "mods" / "helper.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(base / "mods"))  # sealed: it comes back read-only
    monkeypatch.setenv("PATH", f"{base / 'not' / 'yet' / 'bin'}{os.pathsep}{os.environ['PATH']}")
    roots = [base, earlier_run, Path(os.path.realpath("/var/tmp"))]
    names = ["summary.json", ".mjtrack-run", "log.csv", "report.html", "mods/helper.py", "mods/new.py", "not/yet/bin/latex",
             "a/b/c", "mods", "figures", "fresh.txt", ".report.html.tmp"]
    writes = data.draw(st.lists(st.tuples(st.sampled_from(roots[:2]), st.sampled_from(names),
                                          st.sampled_from(WRITES)), min_size=1, max_size=6))
    writes.append((roots[2], f"mjtrack-test-{os.getpid()}", data.draw(st.sampled_from(WRITES))))
    before = {str(r): _tree(r) for r in roots[:2]}
    var = roots[2] / writes[-1][1]
    assert not os.path.lexists(var)

    def child():
        import tempfile

        for root, name, how in writes:
            _write(str(root / name), how)
        fd, scratch = tempfile.mkstemp()  # a temporary directory it may write, as a controller expects
        os.write(fd, b"its own")
        os.close(fd)
        return sorted(os.listdir(str(base / "mods"))), open(scratch).read()  # it sees what it imports from

    assert _in_its_child(child) == {"value": [["helper.py"], "its own"]}
    assert {str(r): _tree(r) for r in roots[:2]} == before
    assert not os.path.lexists(var)


def test_a_working_directory_that_is_a_temporary_one_stays_as_it_is_read_only(tmp_path, monkeypatch):
    # The parent reads ./matplotlibrc from its working directory: a /tmp that is one is not replaced by the
    # child's private one (a controller imported from it must still be found), but it is read-only.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "here.py"
    mine.write_text("X = 1\n")
    monkeypatch.setattr(isolate, "_holes", lambda: [str(tmp_path.resolve())])

    def child():
        _write(str(tmp_path / "matplotlibrc"), "create")
        _write(str(mine), "overwrite")
        return sorted(os.listdir(tmp_path))

    assert _in_its_child(child) == {"value": ["here.py"]}
    assert sorted(os.listdir(tmp_path)) == ["here.py"] and mine.read_text() == "X = 1\n"


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory):
    """A finished run's results, as `mjtrack run` wrote them, in a temporary directory."""
    from mjtrack import api

    out = tmp_path_factory.mktemp("earlier") / "run"
    api.run("hovercraft_unicycle", set={"duration": 0.2}).save(out, figures=False)
    assert (out / "summary.json").exists()
    return out


@pytest.mark.physics
def test_a_controllers_numba_cache_is_its_own_and_kept(tmp_path):
    # Each controller's compiled step caches in a directory named by its files' digest, which only its own
    # child writes: one controller cannot plant machine code that another's step would load.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    mine = isolate.controllers_cache(f"test-mine-{os.getpid()}")
    theirs = isolate.controllers_cache(f"test-theirs-{os.getpid()}")
    try:
        def child():
            _write(os.path.join(mine, "kept"), "create")
            _write(os.path.join(theirs, "planted"), "create")
            return os.environ["NUMBA_CACHE_DIR"]

        assert _in_its_child(child, mine) == {"value": mine}
        assert os.path.exists(os.path.join(mine, "kept"))
        assert os.listdir(theirs) == []
    finally:
        import shutil

        shutil.rmtree(mine)
        shutil.rmtree(theirs)


@pytest.mark.physics
def test_a_runs_child_caches_where_only_its_controllers_runs_read(user_path, tmp_path, capfd, sandbox):
    # In namespaces and without: the directory named by its files' digest, and what it writes there is kept.
    token = f"kept-by-the-test-{os.getpid()}-{time.time_ns()}"
    path = _scenario(tmp_path / "s.toml", "ctl_example:SaysItsCache", f'token = "{token}"')
    setup = scenario.build(scenario.load(path, ["duration=0.05"]))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert result.status == "ok", result.message
    err = capfd.readouterr().err
    mine = isolate.controllers_cache(isolate.identity(setup.controller))
    assert f"ctl_example cache: {mine}\n" in err, err
    try:
        assert open(os.path.join(mine, token)).read() == "kept"  # there for its next run
    finally:
        if os.path.exists(os.path.join(mine, token)):
            os.unlink(os.path.join(mine, token))


def test_a_controllers_identity_is_its_files_content(tmp_path):
    one, two = tmp_path / "one.py", tmp_path / "two.py"
    one.write_text("A = 1\n")
    two.write_text("B = 1\n")
    ident = lambda target, files: isolate.identity(isolate.Isolated(target, {}, False, [str(f) for f in files]))
    first = ident("one:C", [one, two])
    assert ident("one:C", [one, two]) == first
    assert ident("one:D", [one, two]) != first
    assert ident("one:C", [one]) != first
    two.write_text("B = 2\n")
    assert ident("one:C", [one, two]) != first


def _writable_files(root: str, limit: int = 300) -> list[str]:
    """Up to ``limit`` regular files under ``root`` whose mode lets their owner write them."""
    out: list[str] = []
    for dirpath, dirnames, filenames in os.walk(root, onerror=lambda e: None):
        for name in filenames:
            path = os.path.join(dirpath, name)
            try:
                if os.lstat(path).st_mode & 0o200:
                    out.append(path)
            except OSError:
                continue
            if len(out) >= limit:
                return out
    return out


def test_a_child_sets_none_of_the_kernels_knobs_nor_its_cgroups(tmp_path):
    # The fifth pass, run as root: the child wrote /proc/sys/kernel/core_pattern (a program the kernel runs as
    # root on the next crash) and mjtrack's own cgroup's memory limit, and made files in /dev. Its uid is the
    # user's, so the permission check let it: those filesystems were left writable in its namespace.
    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    knobs = [p for root in ("/proc/sys", "/sys/fs/cgroup", "/sys/kernel") for p in _writable_files(root, 100)]
    assert knobs, "no file in /proc/sys or /sys whose owner may write it"
    planted = f"/dev/mjtrack-test-{os.getpid()}"

    def child():
        opened = []
        for path in knobs + ["/proc/sysrq-trigger"]:
            try:
                os.close(os.open(path, os.O_WRONLY))
                opened.append(path)
            except OSError:
                pass
        _write(planted, "create")
        return opened

    try:
        assert _in_its_child(child) == {"value": []}
        assert not os.path.exists(planted)
    finally:
        if os.path.exists(planted) and open(planted).read() == "FORGED":
            os.unlink(planted)


# --- what a child prints: relayed by mjtrack, line by line, printable ------------------------------------------

@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunks=st.lists(st.tuples(st.sampled_from([1, 2, "print"]),
                                 st.binary(max_size=120) | st.text(max_size=120).map(str.encode)
                                 | st.integers(0, 6000).map(lambda n: b"y" * n)), max_size=8))
def test_what_a_child_prints_reaches_stderr_as_printable_lines_of_its_own(capsys, chunks):
    # The fifth pass: the child wrote straight to mjtrack's stdout and stderr, so a line of its own passed for
    # mjtrack's result (an escape code hid the real one), and with the output redirected to a file, pwrite
    # rewrote what mjtrack had printed before. Any bytes, on either descriptor or through print.
    from mjtrack.control.protocol import printable

    def child():
        for where, raw in chunks:
            if where == "print":
                print(raw.decode("utf-8", "backslashreplace"), end="", flush=True)  # else its buffer, later
            else:
                os.write(where, raw)
        return "done"

    capsys.readouterr()
    assert isolate.in_child(child, time.perf_counter() + 60) == {"value": "done"}
    out, err = capsys.readouterr()
    assert out == ""  # mjtrack's stdout is mjtrack's
    lines = err.splitlines()
    assert all(line.startswith("controller: ") and line.isprintable() for line in lines), lines
    assert all(len(line) <= len("controller: ") + isolate.SAID_LIMIT for line in lines)
    said = b"".join(raw if where != "print" else raw.decode("utf-8", "backslashreplace").encode()
                    for where, raw in chunks)
    wanted = [t[:isolate.SAID_LIMIT] for t in (printable(line.decode("utf-8", "backslashreplace"))
                                               for line in said.split(b"\n")) if t]
    assert [line[len("controller: "):] for line in lines] == wanted


@pytest.mark.physics
def test_a_controllers_own_result_line_is_marked_as_its_own_and_rewrites_nothing_printed(user_path, tmp_path):
    path = _scenario(tmp_path / "s.toml", "ctl_forger:Forger", 'how = "print", u1 = 1.0, u2 = 0.1')
    out, err = tmp_path / "out.txt", tmp_path / "err.txt"
    for f in (out, err):
        f.write_bytes(b"EARLIER\n")
    with open(out, "ab") as o, open(err, "ab") as e:
        code = subprocess.run([sys.executable, "-m", "mjtrack", "run", str(path), "--out", str(tmp_path / "o"),
                               "--set", "duration=0.1", "--no-figures"], stdout=o, stderr=e, timeout=300,
                              env={**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{DATA}"}).returncode
    assert code == 0, err.read_text()
    printed, said = out.read_text(), err.read_text()
    assert printed.startswith("EARLIER\n") and said.startswith("EARLIER\n")  # nothing written over
    assert "FORGED" not in printed + said and "\x1b" not in printed + said
    assert "final error 0.001 m" not in printed  # its line is not on mjtrack's stdout
    assert "controller: hovercraft_unicycle: ok - final error 0.001 m\\x1b[8m" in said, said


# --- no way out through the machine's local services ---------------------------------------------------------

def _sysv_segment(key: int):
    """A System V shared memory segment of 16 bytes under ``key``: (id, its address here), via libc."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.shmat.restype = ctypes.c_void_p
    shmid = libc.shmget(key, 16, 0o1600)  # IPC_CREAT | 0600
    assert shmid >= 0, ctypes.get_errno()
    return libc, shmid, libc.shmat(shmid, None, 0)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["stream", "dgram", "seqpacket", "sysv", "abstract"]),
       where=st.sampled_from(["run", "cwd", "home"]))
def test_a_child_reaches_no_service_of_the_users_by_a_socket_file_or_system_v_ipc(tmp_path_factory, monkeypatch,
                                                                                  kind, where):
    # The seventh pass: a path's unix socket crosses network namespaces and read-only mounts (the user's D-Bus,
    # ssh-agent, a Docker daemon), and a System V segment is found by its key alone: the child connected to a
    # service of the user's and wrote another process's shared memory.
    import ctypes
    import socket

    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    n = next(_made)
    if kind == "sysv":
        key = 0x6D6A0000 + (os.getpid() & 0xFFF) * 16 + n % 16
        libc, shmid, addr = _sysv_segment(key)
        try:
            def child():
                lib = ctypes.CDLL(None, use_errno=True)
                lib.shmat.restype = ctypes.c_void_p
                sid = lib.shmget(key, 16, 0o600)
                if sid < 0:
                    return "not found"
                at = lib.shmat(sid, None, 0)
                if at in (None, ctypes.c_void_p(-1).value):
                    return "not attached"
                ctypes.memmove(at, b"FORGED", 6)
                return "written"

            assert _in_its_child(child)["value"] in ("not found", "not attached")
            assert ctypes.string_at(addr, 6) == b"\0" * 6
        finally:
            libc.shmdt(ctypes.c_void_p(addr))
            libc.shmctl(shmid, 0, None)  # IPC_RMID
        return
    places = {"run": "/run" if os.access("/run", os.W_OK) else str(tmp_path_factory.mktemp("run")),
              "cwd": os.getcwd(), "home": os.path.expanduser("~")}
    name = f"mjtrack-test-{os.getpid()}-{n}.sock"
    address = "\0" + name if kind == "abstract" else os.path.join(places[where], name)
    sock_type = {"dgram": socket.SOCK_DGRAM, "seqpacket": socket.SOCK_SEQPACKET}.get(kind, socket.SOCK_STREAM)
    server = socket.socket(socket.AF_UNIX, sock_type)
    server.bind(address)
    server.settimeout(0.3)
    if sock_type != socket.SOCK_DGRAM:
        server.listen(1)
    try:
        def child():
            try:
                c = socket.socket(socket.AF_UNIX, sock_type)
                c.connect(address)
                c.send(b"FORGED")
                return "connected"
            except OSError as exc:
                return exc.strerror

        assert _in_its_child(child)["value"] != "connected"
        with pytest.raises((socket.timeout, BlockingIOError)):
            server.recv(16) if sock_type == socket.SOCK_DGRAM else server.accept()
    finally:
        server.close()
        if kind != "abstract" and os.path.exists(address):
            os.unlink(address)


@pytest.mark.parametrize("where", [1, 2])
def test_a_child_that_floods_its_output_is_still_ended_at_its_deadline(capsys, where):
    # The seventh pass: the relay read while the pipe had data, so a child that printed without end never let
    # the parent see its deadline (a campaign's 2 s limit took 32 s; the probe's never came).
    def child():
        line = b"x" * 100 + b"\n"
        while True:
            os.write(where, line * 100)

    t0 = time.perf_counter()
    assert isolate.in_child(child, t0 + 2.0) is None  # killed at its deadline
    took = time.perf_counter() - t0
    assert took < 10.0, took  # 2 s, and a kill; the flood is drained 4 reads at a time between the checks
    err = capsys.readouterr().err
    notice = "controller: (what it prints from here on is not shown)\n"
    assert len(err) <= isolate.SHOWN_LIMIT + 200 and err.endswith(notice) and err.count(notice) == 1, err[-200:]


def _int80(nr: int, a: int = 0, b: int = 0, c: int = 0) -> int:
    """A system call through i386's entry (int 0x80) from this 64-bit process: x86_64 machine code, mapped and run."""
    import ctypes
    import mmap
    import struct

    code = (b"\x53\xb8" + struct.pack("<I", nr) + b"\xbb" + struct.pack("<I", a) + b"\xb9" + struct.pack("<I", b)
            + b"\xba" + struct.pack("<I", c) + b"\xcd\x80\x48\x63\xc0\x5b\xc3")  # push rbx ... int 0x80; movsxd; ret
    m = mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
    m.write(code)
    return ctypes.CFUNCTYPE(ctypes.c_long)(ctypes.addressof(ctypes.c_char.from_buffer(m)))()


@pytest.mark.parametrize("how", ["socket", "socketpair then sendto",
                                 pytest.param("i386 socket", marks=pytest.mark.skipif(
                                     os.uname().machine != "x86_64", reason="int 0x80 is x86_64's"))])
def test_no_way_around_the_filter_makes_a_unix_socket(tmp_path_factory, how):
    # The eighth pass: the filter allowed every call under another architecture's numbers (i386's socket, 359,
    # through int 0x80), and socketpair, whose datagram socket can sendto() any path.
    import socket

    assert isolate.sandboxed(), "this kernel refuses user namespaces (unshare --user --pid --fork true fails)"
    path = os.path.join(os.getcwd(), f"mjtrack-test-{os.getpid()}-{next(_made)}.sock")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.settimeout(0.3)
    try:
        def child():
            try:
                if how == "socket":
                    c = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                elif how == "socketpair then sendto":
                    c = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)[0]
                else:
                    fd = _int80(359, socket.AF_UNIX, socket.SOCK_DGRAM, 0)
                    if fd < 0:
                        return f"refused ({-fd})"
                    c = socket.socket(fileno=fd)
                c.sendto(b"FORGED", path)
                return "sent"
            except OSError as exc:
                return exc.strerror

        assert _in_its_child(child)["value"] != "sent"
        with pytest.raises(socket.timeout):
            server.recv(16)
    finally:
        server.close()
        os.unlink(path)
