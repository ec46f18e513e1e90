"""Every path a user gives, to every command and in every file, that the filesystem cannot look up is one line.

A name past NAME_MAX, a path past PATH_MAX, a NUL byte, a loop of symbolic links, a component that is a file
and (for a user other than root) a directory that cannot be searched: each, given as any path-taking argument
of the command line or as any path-valued key of a scenario or a campaign file, is exit code 2, one stderr
line naming the argument or key, no traceback, and nothing written. And the Python API's doors refuse what
the TOML reader would (a value nested past its depth, a list holding itself) as a ``ConfigError``.
"""

import functools
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings, strategies as st

import mjtrack
from mjtrack.errors import ConfigError
from mjtrack.support.shipped import scenarios_dir

from conftest import run_cli

SCENARIO = "hovercraft_unicycle"


def _variant(w: Path, kind: str, n: int, suffix: str) -> str:
    """A path under the workspace ``w`` that no look-up can take, of the kind ``kind``."""
    if kind == "long name":
        return str(w / ("x" * n + suffix))
    if kind == "long path":  # over PATH_MAX (4096), every component short
        return str(w) + "/d" * (2048 + n) + suffix
    if kind == "nul":
        return str(w / f"a\0b{suffix}")
    if kind == "loop":
        os.symlink(w / "loop2", w / "loop")
        os.symlink(w / "loop", w / "loop2")
        return str(w / "loop" / f"x{suffix}")
    if kind == "file component":
        (w / "afile").write_text("")
        return str(w / "afile" / f"x{suffix}")
    assert kind == "unreadable"
    (w / "shut").mkdir()
    os.chmod(w / "shut", 0)
    return str(w / "shut" / f"x{suffix}")


def _toml_string(value: str) -> str:
    return json.dumps(value)  # a TOML basic string: \u0000 and every escape JSON writes are TOML's too


def _campaign(w: Path, **top) -> str:
    table = {"name": "p", "scenario": SCENARIO, "samples": 1, "set": {"duration": 0.05}, **top}
    (w / "c.toml").write_text(tomli_w.dumps(table))
    return str(w / "c.toml")


def _scenario_file(w: Path, vehicle: str) -> str:
    text = (scenarios_dir() / f"{SCENARIO}.toml").read_text()
    lines = [f"vehicle = {_toml_string(vehicle)}" if line.startswith("vehicle =") else line
             for line in text.splitlines()]
    (w / "s.toml").write_text("\n".join(lines) + "\n")
    return str(w / "s.toml")


def _with_set(w: Path, table: dict, set_vehicle=None, grid_vehicle=None) -> str:
    extra = {}
    if set_vehicle is not None:
        extra["set"] = {"duration": 0.05, "vehicle": set_vehicle}
    if grid_vehicle is not None:
        extra["grid"] = {"vehicle": [grid_vehicle]}
    return _campaign(w, **table, **extra)


OUT = ["--out", "{w}/o"]
SHORT = ["--set", "duration=0.05"]
#: (what, suffix the path needs to be taken as one, key its error names, argv of a path p in workspace w)
ARGUMENTS = [
    ("run SCENARIO", ".toml", "scenario", lambda p, w: ["run", p, *OUT]),
    ("run SCENARIO (a name)", "", "scenario", lambda p, w: ["run", p, *OUT]),
    ("compare SCENARIO", ".toml", "scenario", lambda p, w: ["compare", p, "--controllers", "lookahead", *OUT]),
    ("campaign FILE", "", "campaign", lambda p, w: ["campaign", p, *OUT]),
    ("falsify FILE", "", "falsify", lambda p, w: ["falsify", p, *OUT]),
    ("margins FILE", "", "margins", lambda p, w: ["margins", p, *OUT]),
    ("compile SCENARIO", "", "scenario", lambda p, w: ["compile", p]),
    ("report DIR", "", "dir", lambda p, w: ["report", p]),
    ("plot DIR", "", "dir", lambda p, w: ["plot", p]),
    ("render DIR", "", "dir", lambda p, w: ["render", p, "--video", f"{w}/v.gif"]),
    ("identify VEHICLE", ".xml", "vehicle", lambda p, w: ["identify", p, *OUT]),
    ("identify VEHICLE (a name)", "", "vehicle", lambda p, w: ["identify", p, *OUT]),
    ("run --out", "", "--out", lambda p, w: ["run", SCENARIO, *SHORT, "--out", p]),
    ("compare --out", "", "--out", lambda p, w: ["compare", SCENARIO, "--controllers", "lookahead", *SHORT,
                                                 "--out", p]),
    ("run --video", ".gif", "--video", lambda p, w: ["run", SCENARIO, *SHORT, *OUT, "--video", p]),
    ("campaign --out", "", "--out", lambda p, w: ["campaign", _campaign(w), "--out", p]),
    ("--set vehicle", ".xml", "vehicle", lambda p, w: ["run", SCENARIO, *SHORT, "--set",
                                                        f"vehicle={_toml_string(p)}", *OUT]),
    ("--set vehicle (a name)", "", "vehicle", lambda p, w: ["run", SCENARIO, *SHORT, "--set",
                                                             f"vehicle={_toml_string(p)}", *OUT]),
    ("scenario file's vehicle", ".xml", "vehicle", lambda p, w: ["run", _scenario_file(w, p), *SHORT, *OUT]),
    ("campaign's scenario", ".toml", "scenario", lambda p, w: ["campaign", _campaign(w, scenario=p), *OUT]),
    ("campaign's [set] vehicle", ".xml", "vehicle", lambda p, w: ["campaign", _with_set(w, {}, set_vehicle=p), *OUT]),
    ("campaign's [grid] vehicle", ".xml", 'grid."vehicle"[0]',
     lambda p, w: ["campaign", _with_set(w, {}, grid_vehicle=p), *OUT]),
]
KINDS = ["long name", "long path", "nul", "loop", "file component", "unreadable"]


def _listing(w: Path) -> list[str]:
    return sorted(str(p.relative_to(w)) for p in w.rglob("*") if not p.is_relative_to(w / "shut"))


@pytest.mark.parametrize("what, suffix, key, argv", ARGUMENTS, ids=[a[0] for a in ARGUMENTS])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(KINDS), n=st.integers(256, 700))
def test_a_path_the_filesystem_cannot_look_up_is_one_line(what, suffix, key, argv, kind, n, capsys):
    if kind == "unreadable" and os.geteuid() == 0:
        return  # root searches any directory: there is no EACCES to give
    w = Path(tempfile.mkdtemp(prefix="p11paths"))
    cwd = os.getcwd()
    try:
        os.chdir(w)
        path = _variant(w, kind, n, suffix)
        args = [a.format(w=w) for a in argv(path, w)]
        before = _listing(w)
        code, _, err = run_cli(args, capsys)
        lines = err.strip().splitlines()
        assert code == 2, (what, kind, err)
        assert len(lines) == 1 and "Traceback" not in err, (what, kind, err)
        assert f"{key}:" in lines[0] or f"{key} " in lines[0], (what, kind, key, lines[0])
        assert _listing(w) == before, (what, kind)  # nothing written, not even a temporary
    finally:
        os.chdir(cwd)
        if (w / "shut").exists():
            os.chmod(w / "shut", 0o700)
        shutil.rmtree(w)


# --- the Python API ----------------------------------------------------------------------------------------

def _nested_list(depth: int):
    return functools.reduce(lambda a, _: [a], range(depth), [1.0])


def _nested_dict(depth: int):
    return functools.reduce(lambda a, _: {"a": a}, range(depth), {})


#: A dotted key 3002 keys deep (the twelfth pass: a RecursionError from the tables set_path made for it).
DEEP_KEY = "controller.params" + ".a" * 3000


def _holds_itself():
    x = []
    x.append(x)
    return x


@pytest.mark.parametrize("call, key", [
    (lambda: mjtrack.Scenario.from_file(SCENARIO, set={"initial.position": _nested_list(5000)}), "initial.position"),
    (lambda: mjtrack.Scenario.from_file(SCENARIO, set={"controller.params": _nested_dict(5000)}), "controller.params"),
    (lambda: mjtrack.Scenario({"name": "x", "reference": _nested_dict(5000)}), "reference"),
    (lambda: mjtrack.Scenario({"name": "x", "reference": _nested_dict(40)}), "reference"),
    (lambda: mjtrack.Scenario.from_file(SCENARIO, set={"initial.position": _holds_itself()}), "initial.position"),
    (lambda: mjtrack.Scenario({"name": "x", "initial": {"position": _holds_itself()}}), "initial"),
    (lambda: mjtrack.Scenario.from_file(SCENARIO, set={DEEP_KEY: 1}), DEEP_KEY[:60] + "..."),
    (lambda: mjtrack.run(SCENARIO, set={DEEP_KEY: 1}), DEEP_KEY[:60] + "..."),
    (lambda: mjtrack.load_scenario(SCENARIO, set=[("duration", 1)]), "set"),
    (lambda: mjtrack.Scenario.from_file(SCENARIO, set=[("duration", 1)]), "set"),
], ids=["set list 5000 deep", "set dict 5000 deep", "table 5000 deep", "table 40 deep", "set holds itself",
        "table holds itself", "set key path 3000 deep", "run set key path 3000 deep", "load_scenario set a list", "from_file set a list"])
def test_the_apis_doors_refuse_what_a_toml_file_could_not_hold(call, key):
    with pytest.raises(ConfigError) as exc:
        call()
    assert exc.value.key == key and "\n" not in str(exc.value)


def test_a_value_as_deep_as_a_toml_file_may_be_is_taken():
    from mjtrack.support.nesting import MAX_DEPTH

    deep = _nested_dict(MAX_DEPTH - 1)  # the reference table and MAX_DEPTH - 1 below it: a file's limit
    with pytest.raises(ConfigError) as exc:  # refused for what it is (no reference type), not for its depth
        mjtrack.Scenario({"name": "x", "vehicle": "hovercraft", "duration": 1.0, "reference": deep,
                          "controller": {"type": "lookahead"}, "initial": {"position": [0.0, 0.0]}})
    assert "deep" not in str(exc.value)


@pytest.mark.physics
@pytest.mark.parametrize("directory", ["a\0b", "x" * 300, "/tmp/" + "d/" * 2100])
def test_saving_a_result_under_a_path_no_filesystem_takes_is_a_config_error(tmp_path, directory):
    result = mjtrack.run(SCENARIO, set={"duration": 0.05})
    before = sorted(tmp_path.iterdir())
    with pytest.raises(ConfigError) as exc:
        result.save(tmp_path / directory if not directory.startswith("/") else directory)
    assert exc.value.key == "directory" and "\n" not in str(exc.value)
    assert sorted(tmp_path.iterdir()) == before
