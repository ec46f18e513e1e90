"""The fifteenth hostile pass's findings, each closed where its class passes, with properties over variants."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import ROOT
from mjtrack.errors import ConfigError


def test_a_compiled_sources_memo_whose_closure_is_not_the_packages_files_is_recomputed(tmp_path, monkeypatch):
    # pass 15: one bit flipped in a closure path (kernel.py -> kernal.py), the stamp intact, broke every import
    import hashlib
    import json

    from mjtrack.support import _jit

    real = _jit.compiled_sources()
    monkeypatch.setattr(_jit, "_CACHE_ROOT", tmp_path)
    files = sorted(_jit._PACKAGE.rglob("*.py"))
    stamp = [[str(f), st.st_mtime_ns, st.st_size] for f in files for st in (f.stat(),)]
    memo = tmp_path / f"compiled-sources-{hashlib.sha256(str(_jit._PACKAGE).encode()).hexdigest()[:16]}.json"
    for bad in ([str(real[0]).replace(".py", "_x.py")], ["/dev/zero"], [str(tmp_path)]):
        memo.write_text(json.dumps({"stamp": stamp, "closure": [*map(str, real[1:]), *bad]}))
        assert _jit.compiled_sources() == real


@settings(max_examples=20, deadline=None)
@given(st.one_of(st.lists(st.sampled_from(["unicycle", "helix"]), max_size=2),
                 st.dictionaries(st.sampled_from(["a", "type"]), st.integers(0, 2), max_size=2), st.none(),
                 st.integers(), st.booleans()))
def test_a_reference_type_of_any_other_type_is_refused_by_its_key(value):
    # pass 15: a list or a table was "TypeError: unhashable type", a traceback
    import mjtrack

    with pytest.raises(ConfigError, match=r"^reference\.type: expected one of unicycle"):
        mjtrack.load_scenario("hovercraft_unicycle", set={"reference.type": value}).setup()


@settings(max_examples=20, deadline=None)
@given(st.floats(-1e308, -1e-300) | st.sampled_from([-1e308, -1.7976931348623157e308]))
def test_a_negative_input_delay_of_any_size_is_refused_by_its_key(delay):
    # pass 15: -1e308 / dt overflowed round(): an OverflowError traceback
    import mjtrack

    with pytest.raises(ConfigError, match=r"^disturbance\.input_delay: expected a whole number of physics steps"):
        mjtrack.load_scenario("auv_helix", set={"disturbance.input_delay": delay, "duration": 1.0}).setup()


@settings(max_examples=20, deadline=None)
@given(c=st.sampled_from(["1e999", "-1e999", "1e400"]), op=st.sampled_from(["always", "eventually"]),
       sig=st.sampled_from(["err", "u1", "e[0]"]))
def test_a_requirement_whose_robustness_no_log_makes_finite_is_refused(c, op, sig):
    # pass 15: always (err <= 1e999) was accepted and undecided (robustness inf) on every run
    from mjtrack.verdict import requirements

    known = requirements.signals(2, ("a", "b"), 1)
    with pytest.raises(ConfigError, match=r"^requirements\.r: cannot be evaluated on any log of its signals: its "
                                          r"robustness is (-)?inf"):
        requirements.parse_table({"r": f"{op} ({sig} <= {c})"}, known)
    assert requirements.parse_table({"r": f"{op} ({sig} <= 1e300)"}, known)  # large, finite: decided


@pytest.mark.physics
def test_the_largest_error_leaves_out_the_state_mujoco_reset_to(tmp_path):
    # pass 15: on the setpoint with a yaw rate of 1e11, MuJoCo warns at once; the vehicle's own error is 0, and
    # max_position_error_m was 15, the reset rest pose's distance to the target
    import mjtrack

    r = mjtrack.run("hovercraft_setpoint", set={"duration": 0.2, "reference.position": [15.0, 0.0],
                                                "initial.position": [15.0, 0.0], "initial.angular_velocity": 1e11,
                                                "limits.max_position_error": 100.0})
    assert r.summary["outcome"]["reason"] == "mujoco_warned"
    own = r.result.position_error()[:r.result.own_rows]
    assert r.result.position_error()[-1] > 10 and r.summary["max_position_error_m"] == float(own.max())


def test_a_working_directory_that_is_not_utf8_is_one_line_before_the_run(tmp_path):
    # pass 15: a relative --out inside it was accepted; report.html's replay then named a path that is not there
    here = os.path.join(os.fsencode(tmp_path), b"bad\xffdir")
    os.mkdir(here)
    got = subprocess.run([sys.executable, "-m", "mjtrack", "run", "hovercraft_unicycle", "--set", "duration=0.05",
                          "--out", "x", "--quiet"], cwd=here, capture_output=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    err = got.stderr.decode()
    assert got.returncode == 2 and err.startswith("mjtrack: error: the working directory: expected UTF-8 text"), err
    assert len(err.splitlines()) == 1 and os.listdir(here) == []


@pytest.mark.parametrize("table", ["vary", "grid"])
def test_a_requirement_is_never_varied_or_gridded(tmp_path, table):
    # pass 15: its column was the robustness column: the draw was lost and --resume dropped every row
    from mjtrack.studies.campaign import spec

    value = '{ choice = ["always (err <= 1)", "always (err <= 2)"] }' if table == "vary" else \
        '["always (err <= 1)", "always (err <= 2)"]'
    (tmp_path / "c.toml").write_text(f'name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\n[{table}]\n'
                                     f'"requirements.r" = {value}\n')
    with pytest.raises(ConfigError, match=rf'^{table}\."requirements\.r": a requirement is not varied or gridded'):
        spec.load(tmp_path / "c.toml")


@settings(max_examples=12, deadline=None)
@given(key=st.sampled_from(["physics.integrator", "physics.actuator_limits", "controller.h_form", "description"]),
       kind=st.sampled_from(["uniform", "normal", "loguniform"]))
def test_a_numeric_distribution_on_a_key_that_takes_no_number_is_the_files_error(tmp_path_factory, key, kind):
    # pass 15: physics.integrator = { uniform = [0, 1] } passed the load, and every sample was an invalid row
    from mjtrack.studies.campaign import spec

    f = tmp_path_factory.mktemp("c") / "c.toml"
    f.write_text(f'name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\n[vary]\n"{key}" = {{ {kind} = [0.5, 1.0] }}\n')
    with pytest.raises(ConfigError, match=rf'^vary\."{key}"\.{kind}\[0\]: expected'):
        spec.load(f)


@pytest.mark.physics
@pytest.mark.parametrize("edited", ["report.html", "figures/final_error_hist.png"])
def test_a_resume_refuses_an_edited_figure_or_report_before_it_runs(tmp_path, edited):
    # pass 15: --resume on a finished campaign replaced a user-edited report.html and figure without a word
    (tmp_path / "c.toml").write_text('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 1\nseed = 1\n[set]\n'
                                     'duration = 0.2\n[vary]\n"controller.ke" = { uniform = [0.3, 0.5] }\n')
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-m", "mjtrack", "campaign", "c.toml", "--out", "camp", "--workers", "1", "--quiet"]
    assert subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, timeout=900).returncode == 0
    (tmp_path / "camp" / edited).write_bytes(b"the user's own")
    rows = (tmp_path / "camp" / "runs.csv").read_bytes()
    got = subprocess.run([*args, "--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert got.returncode == 2 and "mjtrack did not write it as it is now" in got.stderr, got.stderr
    assert (tmp_path / "camp" / edited).read_bytes() == b"the user's own"
    assert (tmp_path / "camp" / "runs.csv").read_bytes() == rows
