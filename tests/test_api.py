"""The Python API (mjtrack.api): the README's example, the same results as the command line, errors by key."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import mjtrack
from hypothesis import assume, given, settings, strategies as st
from mjtrack.api import as_scenario
from conftest import ROOT, SCENARIOS

pytestmark = pytest.mark.physics


def test_the_docs_api_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "api.md").read_text()
    block = re.search(r"## Python API\n.*?```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").symlink_to(SCENARIOS)
    env = {}
    exec(block, env)
    result = env["result"]
    assert result.summary["status"] == "ok"
    assert len(result.log) == len(result.result.log) > 100
    assert json.loads((tmp_path / "runs" / "x" / "summary.json").read_text())["status"] == "ok"


def test_a_run_from_python_is_the_command_lines(tmp_path):
    from mjtrack.cli import main

    over = {"duration": 3.0, "controller.ke": 0.8}
    assert main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "cli"), "--quiet", "--no-figures",
                 *(a for k, v in over.items() for a in ("--set", f"{k}={v}"))]) == 0
    result = mjtrack.run("hovercraft_unicycle", set=over)
    result.save(tmp_path / "api", figures=False)
    for name in ("log.csv", "scenario.toml"):
        cli, api = ((tmp_path / d / name).read_text() for d in ("cli", "api"))
        assert api.splitlines()[1:] == cli.splitlines()[1:]  # the first line of scenario.toml names the source
    cli, api = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("cli", "api"))
    # the first of the two runs may compile; provenance holds each one's command line and start time
    for measured in ("wall_time_s", "compile_time_s", "compiled", "provenance"):
        cli.pop(measured), api.pop(measured)
    assert api == cli


def test_a_scenario_built_in_code():
    # hovercraft_setpoint's tables, written in code
    table = {"name": "in_code", "vehicle": "hovercraft", "duration": 2.0, "physics": {"actuator_limits": False},
             "controller": {"type": "aguiar-hespanha", "ke": 1.0, "K_phi": 2.0, "K_z2": 2.0, "delta": [-0.01, 0.0]},
             "reference": {"type": "setpoint", "position": [1.0, 1.0]},
             "initial": {"position": [-0.5, -0.3], "yaw": 3.14159}}
    scen = mjtrack.Scenario(table, set={"duration": 1.0})
    assert scen.raw["duration"] == 1.0 and table["duration"] == 2.0  # the table is copied
    result = mjtrack.run(scen)
    assert result.status == "ok" and result.summary["steps"] == 1000
    again = mjtrack.run(scen)  # the same scenario and seed give the same numbers
    assert_array_equal(again.result.log, result.result.log)


@pytest.mark.parametrize("set_, key", [
    ({"controller.kee": 1.0}, "controller.kee"),
    ({"duration": "long"}, "duration"),
    ({"controller.K_phi": -2.0}, "controller.K_phi"),
])
def test_bad_input_raises_config_error_by_key(set_, key):
    with pytest.raises(mjtrack.ConfigError) as exc:
        mjtrack.run("hovercraft_unicycle", set=set_)
    assert str(exc.value).startswith(key)


@pytest.mark.parametrize("args, kwargs, key", [
    (("hovercraft_unicycle",), {"set": "duration=1"}, "set"),   # was AttributeError
    (("hovercraft_unicycle",), {"set": ["duration=1"]}, "set"),
    ((123,), {}, "scenario"),                                  # was TypeError
    ((None,), {}, "scenario"),
])
def test_arguments_of_the_wrong_type_are_config_errors_by_name(args, kwargs, key):
    with pytest.raises(mjtrack.ConfigError) as exc:
        mjtrack.run(*args, **kwargs)
    assert str(exc.value).startswith(f"{key}: expected")


# Pass 20: load_scenario took a non-path to pathlib (TypeError) where run refused it by name. Every entrance that
# takes a scenario file, given a value of any other type, names the argument.
ENTRANCES = {"run": lambda a, s: mjtrack.run(a, set=s), "load_scenario": mjtrack.load_scenario,
             "Scenario.from_file": mjtrack.Scenario.from_file, "as_scenario": as_scenario}


@settings(max_examples=80, deadline=None)
@given(entrance=st.sampled_from(sorted(ENTRANCES)),
       value=st.one_of(st.binary(max_size=8), st.integers(), st.none(), st.floats(), st.lists(st.text(max_size=3),
                                                                                              max_size=2),
                       st.builds(bytearray, st.binary(max_size=4)), st.dictionaries(st.text(max_size=2), st.integers(),
                                                                                    max_size=2)),
       bad_set=st.booleans())
def test_every_entrance_names_an_argument_of_the_wrong_type(entrance, value, bad_set):
    scenario, set_ = ("hovercraft_unicycle", value) if bad_set else (value, None)
    assume(not (bad_set and (value is None or isinstance(value, dict))))  # a valid set: other tests check its keys
    with pytest.raises(mjtrack.ConfigError) as exc:
        ENTRANCES[entrance](scenario, set_)
    assert str(exc.value).startswith(f"{'set' if bad_set else 'scenario'}: expected"), str(exc.value)


def test_a_missing_file_and_an_unknown_plant_are_config_errors(tmp_path):
    with pytest.raises(mjtrack.ConfigError, match="no such file"):
        mjtrack.load_scenario(tmp_path / "nothing.toml")
    with pytest.raises(mjtrack.ConfigError, match="plant.*mujoco"):
        mjtrack.run("hovercraft_unicycle", plant="gazebo")


def test_the_log_without_pandas_is_a_record_array(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas":
            raise ImportError(name)
        return real(name, *a, **k)

    result = mjtrack.run("hovercraft_unicycle", set={"duration": 0.2})
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    log = result.log
    assert isinstance(log, np.recarray) and log.dtype.names == tuple(result.result.columns)
    assert_array_equal(log["x"], result.result.column("x"))
