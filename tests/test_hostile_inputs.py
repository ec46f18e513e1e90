"""Hostile inputs, part three: numbers no double holds, verdicts on data that is not there, log names that collide.

Each choke point has a Hypothesis property over the variants and regression tests for the issue's own cases
(classes 5 and 6); each regression test failed on the code before its fix (a traceback, a verdict, or ctrl[1]
reading actuator 0).
"""

import json
import math
import re
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mjtrack
from mjtrack.verdict import requirements
from mjtrack.inputs import scenario
from mjtrack.support import validate
from mjtrack import vehicles
from mjtrack.errors import ConfigError

from conftest import ROOT, SCENARIOS, StubLog, run_cli

PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
HOVER = SCENARIOS / "hovercraft_unicycle.toml"

#: Every number-valued key of a scenario (SCHEMA's "number" and "number or list" keys).
NUMERIC_KEYS = sorted(f"{s}.{k}" if s else k for s, keys in scenario.SCHEMA.items() for k, kind in keys.items()
                      if kind in (scenario._NUM, scenario._NUM_OR_LIST))

#: Values no numeric key accepts, each as a Python value and, where TOML can say it, as --set text.
HOSTILE = st.one_of(
    st.integers(min_value=10**309, max_value=10**420).map(lambda n: (n, str(n))),
    st.integers(min_value=10**309, max_value=10**420).map(lambda n: (-n, str(-n))),
    st.sampled_from([(math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf"), (True, "true"), (False, "false"),
                     ("1.0", '"1.0"'), ({"a": 1.0}, "{a = 1.0}"), (np.bool_(True), None), (np.float64("nan"), None),
                     (None, None), (b"1", None)]),
)


def _one_line_exit_2(code, err, key):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f"error: {key}: " in err, err


# --- every number is checked before it is used -------------------------------------------------------------------


@PROPERTY
@given(key=st.sampled_from(NUMERIC_KEYS), value=HOSTILE)
def test_a_hostile_number_in_any_numeric_key_is_one_line_naming_it(tmp_path, capsys, key, value):
    py, text = value
    with pytest.raises(ConfigError) as exc:
        mjtrack.Scenario(scenario.load(HOVER), set={key: py})
    assert exc.value.key == key and "\n" not in str(exc.value), str(exc.value)
    if text is not None:  # the command line: exit 2, one line, and nothing written
        out = tmp_path / "o"
        code, _, err = run_cli(["run", str(HOVER), "--set", f"{key}={text}", "--out", str(out)], capsys)
        _one_line_exit_2(code, err, key)
        assert not out.exists()


@PROPERTY
@given(x=st.one_of(st.integers(-10**15, 10**15).map(np.int64), st.floats(-1e30, 1e30).map(np.float32),
                   st.floats(-1e300, 1e300).map(np.float64), st.integers(-10**300, 10**300),
                   st.floats(allow_nan=False, allow_infinity=False)))
def test_numpy_and_python_numbers_are_numbers_and_come_back_as_python_floats(x):
    v = validate.number("k", x)
    assert type(v) is float and math.isfinite(v) and v == pytest.approx(float(x))
    assert type(validate.plain({"a": [x]}, "")["a"][0]) in (int, float)


@PROPERTY
@given(x=st.one_of(st.booleans(), st.just(np.bool_(False)), st.text(max_size=3), st.none(),
                   st.integers(min_value=2**63), st.integers(max_value=-1)))
def test_a_whole_number_out_of_its_range_or_type_names_the_range(x):
    with pytest.raises(ConfigError, match=r"^falsify\.population: expected a whole number in \[2, 1000000\]"):
        validate.whole("falsify.population", x, 2, 1_000_000)


def test_the_issue_s_400_digit_integers_are_one_line_errors(tmp_path, capsys):
    huge = "1" + "0" * 400
    for key in ("duration", "controller.ke", "controller.K_phi", "initial.yaw", "controller.delta"):
        value = f"[{huge}, 0.0]" if key == "controller.delta" else huge
        code, _, err = run_cli(["run", str(HOVER), "--set", f"{key}={value}", "--out", str(tmp_path / "o")], capsys)
        _one_line_exit_2(code, err, key if key != "controller.delta" else "controller.delta")
        assert "401 digits" in err and not (tmp_path / "o").exists()


def test_the_api_takes_numpy_scalars_and_refuses_keys_that_are_not_strings():
    s = mjtrack.Scenario(scenario.load(HOVER), set={"duration": np.int64(2), "controller.ke": np.float32(0.5),
                                                    "physics.actuator_limits": np.bool_(True)})
    assert type(s.raw["duration"]) is int and type(s.raw["controller"]["ke"]) is float
    assert "duration = 2\n" in s.to_toml()  # scenario.toml holds what a file would
    assert s.setup().duration == 2.0
    with pytest.raises(ConfigError, match=r"^set: expected dotted keys as strings.*int 1"):
        mjtrack.run("hovercraft_unicycle", set={1: 2})
    table = scenario.load(HOVER)
    table["controller"][3] = 1.0
    with pytest.raises(ConfigError, match=r"^controller: keys are strings"):
        mjtrack.Scenario(table)


def test_a_population_of_10_30_is_refused_before_any_output(tmp_path, capsys):
    text = (ROOT / "campaigns" / "hover_falsify_sampling.toml").read_text() + "population = 1" + "0" * 30 + "\n"
    f = tmp_path / "f.toml"
    f.write_text(text)
    out = tmp_path / "o"
    code, _, err = run_cli(["falsify", str(f), "--out", str(out)], capsys)
    _one_line_exit_2(code, err, "falsify.population")
    assert "[2, 1000000]" in err and not out.exists()


def _model(tmp_path, edit) -> str:
    """The hovercraft's MJCF with ``edit`` applied to its body file, as a scene in tmp_path."""
    for f in ("hovercraft.xml", "hovercraft_scene.xml"):
        shutil.copy(ROOT / "models" / f, tmp_path / f)
    body = tmp_path / "hovercraft.xml"
    body.write_text(edit(body.read_text()))
    return str(tmp_path / "hovercraft_scene.xml")


@pytest.mark.parametrize("edit, field", [
    (lambda s: s.replace('site="fan_s" gear="1 0 0 0 0 0"', 'site="fan_s" gear="nan 0 0 0 0 0"'), "actuator_gear"),
    (lambda s: s.replace('ctrlrange="-4.5 4.5"', 'ctrlrange="-4.5 nan"'), "actuator_ctrlrange"),
    (lambda s: s.replace('<site name="fan_s" pos="-0.1 -0.123 0"/>', '<site name="fan_s" pos="nan -0.123 0"/>'),
     "site_pos"),  # a fan's lever arm
])
def test_a_non_finite_number_in_a_user_s_mjcf_is_refused_naming_the_field(tmp_path, capsys, edit, field):
    # Before: a NaN gear gave LinAlgError; a NaN ctrlrange ran, clipping to NaN.
    scene = _model(tmp_path, edit)
    with pytest.raises(ConfigError) as exc:
        vehicles.load(scene)
    assert exc.value.key == "vehicle" and field in exc.value.message and "finite" in exc.value.message
    code, _, err = run_cli(["run", str(HOVER), "--set", f'vehicle="{scene}"', "--out", str(tmp_path / "o")], capsys)
    _one_line_exit_2(code, err, "vehicle")
    assert not (tmp_path / "o").exists()


def test_actuators_whose_log_names_collide_are_refused(tmp_path):
    # Before: actuator 0 unnamed (so "act0") and actuator 1 named "act0" made two ctrl_act0 columns, and
    # ctrl[1] read actuator 0's.
    scene = _model(tmp_path, lambda s: s.replace('<motor name="fan_s" ', "<motor ")
                   .replace('<motor name="fan_p" ', '<motor name="act0" '))
    with pytest.raises(ConfigError, match=r"^vehicle: actuators 0 and 1 are both named 'act0'"):
        vehicles.load(scene)


def test_log_names_are_unique_for_every_shipped_vehicle():
    for name in ("hovercraft", "auv", "quadrotor", "ship"):
        acts = vehicles.load(name).model.actuators.names
        assert len(set(acts)) == len(acts)
        known = requirements.signals(2, acts, 1)
        assert [known[f"ctrl[{i}]"] for i in range(len(acts))] == [f"ctrl_{a}" for a in acts]


def test_a_non_finite_jacobian_makes_the_estimate_unavailable_not_a_crash():
    from mjtrack.sim.sampling import sampling_estimate
    from mjtrack.verdict.analysis import continuous_estimate

    for override in ("controller.K_phi=1e100", "initial.position=[1e300, 0.0]"):
        setup = scenario.build(scenario.load(HOVER, [override]))
        est = sampling_estimate(setup)  # the one-step map (issue 42)
        assert est["spectral_radius"] is None and est["diverges"] is None, est
        assert "not finite" in est["unavailable"], est
        est = continuous_estimate(setup)  # and the continuous loop's rate, kept beside it
        assert est["fastest_rate_per_s"] is None and est["rate_times_period"] is None, est
        assert "not finite" in est["unavailable"], est
    est = sampling_estimate(scenario.build(scenario.load(HOVER)))
    assert est["unavailable"] is None and est["spectral_radius"] > 0
    assert continuous_estimate(scenario.build(scenario.load(HOVER)))["rate_times_period"] > 0


@pytest.mark.physics
@pytest.mark.parametrize("args", [
    ["run", "hovercraft_unicycle", "--set", "controller.rate=5"],
    ["run", "hovercraft_unicycle", "--set", "controller.K_phi=1e100"],
    ["run", "hovercraft_unicycle", "--set", "initial.position=[1e300, 0.0]"],
    ["campaign", "hover_sampling", "--sample", "6"],
])
def test_the_issue_s_linalg_errors_are_runs_with_results(tmp_path, capsys, args):
    # Before: each gave LinAlgError (eigvals of a NaN Jacobian) and no run directory.
    out = tmp_path / "o"
    code, _, err = run_cli([*args, "--set", "duration=0.3", "--out", str(out), "--quiet"], capsys)
    assert code in (0, 1) and "Traceback" not in err, err  # ok, or a diverged run: results either way
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sampling_estimate"] is not None


# --- undecided is a value ----------------------------------------------------------------------------------------


KNOWN = requirements.signals(2, ("a", "b"), 1)
FUTURE, PAST = ("always", "eventually"), ("once", "historically")


@PROPERTY
@given(end=st.sampled_from([0.3, 1.0, 2.5]), a=st.floats(0, 5).map(lambda x: round(x, 2)),
       b=st.floats(0, 5).map(lambda x: round(x, 2)), op=st.sampled_from(FUTURE + PAST),
       nest=st.sampled_from([None, "always", "eventually"]))
def test_a_window_is_undecided_exactly_when_it_reaches_past_the_data(end, a, b, op, nest):
    formula = f"{op}[{a}:{b}] (err <= 1.5)"
    if nest:  # an untimed operator around it judges it at every time of the log, up to its end
        formula = f"{nest} ({formula})"
    if a > b:
        with pytest.raises(ConfigError, match=r"^requirements\.r: the window .* is not a span of time"):
            requirements.parse_table({"r": formula}, KNOWN)
        return
    if op in PAST and b > 0:  # at t = 0 it reads [-b, -a], before every log: refused before the run (pass 14)
        with pytest.raises(ConfigError, match=r"^requirements\.r: reads from t = .* before any log starts"):
            requirements.parse_table({"r": formula}, KNOWN)
        return
    req = requirements.parse_table({"r": formula}, KNOWN)
    t = np.linspace(0.0, end, 11)
    why = {}
    got = requirements.evaluate(req, StubLog(t, e_x=1.0 + 0.1 * np.sin(7 * t), e_y=0 * t), None, KNOWN, why)["r"]
    if op in FUTURE:
        past_the_data = (end if nest else 0.0) + b > end + 1e-9
    else:  # a past window at t = 0 reads [-b, -a]: before the data unless b = 0
        past_the_data = b > 0
    assert (got is None) == past_the_data, (formula, end, got)
    assert ("r" in why) == past_the_data


@PROPERTY
@given(op=st.sampled_from(["prev", "next", "rise", "fall"]), signal=st.sampled_from(["err", "u1", "e[0]"]))
def test_an_operator_the_monitor_lacks_is_refused_up_front(op, signal):
    body = f"{op} ({signal} <= 1)" if op in ("rise", "fall") else f"({op} {signal}) <= 1"
    with pytest.raises(ConfigError, match=r"^requirements\.r: cannot be evaluated on any log of its signals"):
        requirements.parse_table({"r": f"always ({body})"}, KNOWN)


@pytest.mark.parametrize("formula, message", [
    ("always[5:1] (err <= 1.05)", "the window [5:1] of always is not a span of time"),
    ("always (err / 0 <= 1)", "cannot be evaluated on any log of its signals: float division by zero"),
    ("always (prev err <= 1)", "cannot be evaluated on any log of its signals: Previous operator"),
    ("always (rise(err <= 1))", "cannot be evaluated on any log of its signals: Rise operator"),
    ("always[500ms:2] (err <= 1)", "gives a unit for its start only"),
])
def test_the_issue_s_formulas_are_refused_before_the_run(tmp_path, capsys, formula, message):
    # Before: always[5:1] was judged; the others parsed, then crashed after the simulation, its results lost.
    out = tmp_path / "o"
    code, _, err = run_cli(["run", str(HOVER), "--set", f"requirements.r={json.dumps(formula)}", "--out", str(out)],
                           capsys)
    _one_line_exit_2(code, err, "requirements.r")
    assert message in err and not out.exists(), err


def test_a_division_only_the_data_makes_zero_is_undecided_not_a_crash():
    req = requirements.parse_table({"r": "always (err / u1 <= 100)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    why = {}
    log = StubLog(t, e_x=1 + t, e_y=0 * t, u1=np.zeros(11))
    assert requirements.evaluate(req, log, None, KNOWN, why) == {"r": None}
    assert "cannot be evaluated on this log" in why["r"]


@pytest.mark.physics
def test_a_window_past_a_1_s_run_is_undecided_in_summary_and_report(tmp_path, capsys):
    # Before: "satisfied (robustness 0.01127)": rtamt extrapolated the run's last sample over [10, 20].
    out = tmp_path / "o"
    code, stdout, err = run_cli(["run", str(HOVER), "--set", "duration=0.3", "--set",
                                 'requirements.late="always[10:20] (err <= 1.05)"', "--set",
                                 'requirements.now="always[0:0.2] (err <= 1.05)"', "--out", str(out)], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requirements"]["late"] is None and summary["requirements"]["now"] is not None
    assert re.search(r"reads \[0, 20\] s, the log spans \[0, 0.3\] s", summary["requirements_undecided"]["late"])
    assert "late undecided (reads [0, 20] s" in stdout
    assert 'data-key="requirements.late" data-value="null"><span class="badge undecided">undecided' in \
        (out / "report.html").read_text()


def test_campaign_tallies_count_undecided_runs_apart():
    from mjtrack.studies.campaign.report import requirement_counts

    rows = [{"sample": "0", "status": "ok", "requirements.r": "0.5"},
            {"sample": "1", "status": "ok", "requirements.r": ""},
            {"sample": "2", "status": "diverged", "requirements.r": "-1.0"},
            {"sample": "3", "status": "invalid", "requirements.r": ""}]
    c = requirement_counts(rows)["r"]
    assert (c["runs"], c["satisfied"], c["violated"], c["undecided"]) == (2, 1, 1, 1)


# --- the ninth pass: a TOML input nested past what is read is one line, at the one TOML parser ---------------

#: A value nested ``n`` deep, in each TOML form that nests: arrays, inline tables, and both mixed.
NESTINGS = {"array": lambda n: "[" * n + "1" + "]" * n,
            "inline table": lambda n: "{a = " * n + "1" + "}" * n,
            "mixed": lambda n: "".join("[" if j % 2 else "{a = " for j in range(n)) + "1"
            + "".join("]" if j % 2 else "}" for j in reversed(range(n)))}


@PROPERTY
@given(form=st.sampled_from(sorted(NESTINGS)), depth=st.integers(33, 3000), where=st.sampled_from(["file", "--set"]))
def test_a_toml_value_nested_past_the_limit_is_one_line_never_a_recursionerror(tmp_path, form, depth, where):
    # The ninth pass: an array nested 500 deep was a RecursionError traceback (rc 1) from run, --set and campaign.
    from mjtrack.inputs import tomlfile

    value = NESTINGS[form](depth)
    with pytest.raises(ConfigError, match=f"more than {tomlfile.MAX_DEPTH} deep") as exc:
        if where == "file":
            path = tmp_path / "deep.toml"
            path.write_text(f"name = 'x'\n[extra]\nx = {value}\n")
            tomlfile.read_toml(path, "scenario")
        else:
            scenario.parse_assignment(f"duration={value}")
    assert "\n" not in str(exc.value) and str(exc.value).startswith("scenario:" if where == "file" else "--set:")


def test_a_value_nested_to_the_limit_is_read():
    from mjtrack.inputs import tomlfile

    assert scenario.parse_assignment(f"x={NESTINGS['array'](tomlfile.MAX_DEPTH - 1)}")[0] == "x"
    assert scenario.parse_assignment("x=[[1, 2], [3, 4]]") == ("x", [[1, 2], [3, 4]])


# --- the twelfth pass: a dotted key path deeper than a file may nest is one line, at the one path setter ------

def test_a_key_path_deeper_than_the_limit_is_one_line_never_a_recursionerror(tmp_path, capsys):
    # The twelfth pass: --set controller.params.a.a...a=1 (3000 levels) was a RecursionError traceback (rc 1).
    # (A campaign's [set] writes such a key as TOML, refused by the file's nesting limit.)
    key = "controller.params." + ".".join(["a"] * 3000)
    shutil.copy(ROOT / "tests" / "data" / "ctl_example.py", tmp_path / "myctl.py")
    args = ["run", str(HOVER), "--out", str(tmp_path / "o"), "--set",
            'controller={type="python",target="myctl:Constant"}', "--set", f"{key}=1"]
    code, _, err = run_cli(args, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "key path of 3002 keys" in err, err
    assert "controller.params.a" in err and not (tmp_path / "o").exists()


# --- the twelfth pass: an input TOML file past its size limit is refused before it is read ------------------

@pytest.mark.parametrize("command", ["run", "campaign", "falsify", "margins", "campaign's scenario"])
def test_an_input_file_past_the_size_limit_is_one_line_before_it_is_read(tmp_path, capsys, command):
    # The twelfth pass: a 1 GiB sparse file named as a scenario was read whole (2.2 GB of memory, 8 s).
    from mjtrack.inputs import tomlfile

    big = tmp_path / "big.toml"
    with open(big, "wb") as f:  # sparse: no disk used
        f.truncate(tomlfile.MAX_BYTES + 1)
    (tmp_path / "c.toml").write_text(f'name = "dc"\nscenario = "{big}"\nsamples = 1\n')
    out = str(tmp_path / "o")
    args = {"run": ["run", str(big), "--out", out], "campaign": ["campaign", str(big), "--out", out],
            "falsify": ["falsify", str(big), "--out", out], "margins": ["margins", str(big), "--out", out],
            "campaign's scenario": ["campaign", str(tmp_path / "c.toml"), "--out", out]}[command]
    code, _, err = run_cli(args, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"big.toml is {tomlfile.MAX_BYTES + 1} bytes" in err and f"at most {tomlfile.MAX_BYTES} bytes" in err, err
    assert not (tmp_path / "o").exists()


def test_an_input_file_at_the_size_limit_is_read(tmp_path):
    from mjtrack.inputs import tomlfile

    path = tmp_path / "s.toml"
    path.write_bytes(b'name = "x"\n' + b"#" * (tomlfile.MAX_BYTES - 12) + b"\n")
    assert path.stat().st_size == tomlfile.MAX_BYTES
    assert tomlfile.read_toml(path, "scenario")[0] == {"name": "x"}


def test_a_key_path_as_deep_as_the_limit_is_set():
    from mjtrack.inputs import tomlfile

    raw = {}
    scenario.set_path(raw, ".".join(["a"] * tomlfile.MAX_DEPTH), 1)
    with pytest.raises(ConfigError, match=f"at most {tomlfile.MAX_DEPTH} levels"):
        scenario.set_path({}, ".".join(["a"] * (tomlfile.MAX_DEPTH + 1)), 1)


@pytest.mark.parametrize("command", ["run", "--set", "campaign"])
def test_the_issue_s_500_deep_array_is_one_line_for_each_command(tmp_path, capsys, command):
    deep = tmp_path / "deep.toml"
    deep.write_text(HOVER.read_text() + "\n[extra]\nx = " + NESTINGS["array"](500) + "\n")
    args = {"run": ["run", str(deep), "--out", str(tmp_path / "o")],
            "--set": ["run", str(HOVER), "--out", str(tmp_path / "o"), "--set", f"duration={NESTINGS['array'](500)}"],
            "campaign": ["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--workers", "1"]}[command]
    (tmp_path / "c.toml").write_text(f'name = "dc"\nscenario = "{deep}"\nsamples = 1\n'
                                     '[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    code, _, err = run_cli(args, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "nests arrays or tables" in err, err
    assert not (tmp_path / "o").exists()
