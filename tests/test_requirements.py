"""STL requirements on tiny logs whose robustness is computed by hand: each test holds a rule of mjtrack.verdict.requirements
that the wider tests (test_falsify.py, test_hostile_inputs.py, test_verdict_oracle.py) leave free.

Each was written against a mutant of the module that those tests let survive (docs/mutation.md, ``requirements``)."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.verdict import requirements
from mjtrack.errors import ConfigError

from conftest import StubLog

KNOWN = requirements.signals(2, ("a", "b"), 1)


def _log(t, e_x, **cols):
    return StubLog(t, e_x=np.asarray(e_x, dtype=float), e_y=0 * t, **cols)


def test_an_endless_window_is_refused_naming_where_it_starts():
    # always[1.5:1e400]: the end overflows a float, the start must still read as 1.5 s (in ns and back)
    for formula in ("always[1.5:1e400] (err <= 1)", "always[1500ms:1e400s] (err <= 1)"):
        with pytest.raises(ConfigError, match=r"^requirements\.r: the window \[1\.5:inf\] of always is not a span"):
            requirements.parse_table({"r": formula}, KNOWN)


def test_a_formula_undefined_on_every_trial_value_but_a_negative_one_is_left_to_the_data():
    # 1 / ((x - 1)(x - 0.25)(x - 3) x) divides by zero at 1, 0.25, 3 and 0; at -2 it is 1 / 67.5. A formula some value
    # makes finite is not refused before the run, and on a log of e[0] = -2 its robustness is 1 - 1 / 67.5
    reqs = requirements.parse_table({"r": "always (1 / ((e[0] - 1) * (e[0] - 0.25) * (e[0] - 3) * e[0]) <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 3)
    assert_allclose(requirements.evaluate(reqs, _log(t, np.full(3, -2.0)), None, KNOWN)["r"], 1 - 1 / 67.5,
                    rtol=1e-14)


def test_a_timed_until_reads_its_window_and_is_the_hand_computed_robustness():
    # (err <= 2) until[0:0.5] (err <= 1) at t = 0, on err = 1.5 - 2t: the best t' in [0, 0.5] is 0.5, where
    # err <= 1 has robustness 0.5 and err <= 2 held on [0, 0.5] with robustness 2 - 1.5 = 0.5 at worst
    reqs = requirements.parse_table({"r": "(err <= 2) until[0:0.5] (err <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    assert requirements.reach(reqs["r"].spec(), 1.0) == (0.0, 0.5)
    why = {}
    assert_allclose(requirements.evaluate(reqs, _log(t, 1.5 - 2 * t), None, KNOWN, why)["r"], 0.5, rtol=1e-12)
    assert why == {}
    short = t[:3]  # 0.2 s of data: the window reaches past it
    assert requirements.evaluate(reqs, _log(short, 1.5 - 2 * short), None, KNOWN, why)["r"] is None
    assert why == {"r": "reads [0, 0.5] s, the log spans [0, 0.2] s"}


def test_a_timed_since_under_a_shift_reads_its_past_window_and_is_the_hand_computed_robustness():
    # at t = 1, (err <= 2) since[0:0.5] (err <= 1) on err = 1.5 - t: the best t' in [0.5, 1] is 1, where err <= 1 has
    # robustness 0.5 and err <= 2 holds on [1, 1] by 1.5. It reads [0.5, 1], inside a 1 s log
    reqs = requirements.parse_table({"r": "eventually[1:1] ((err <= 2) since[0:0.5] (err <= 1))"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    assert requirements.reach(reqs["r"].spec(), 1.0) == (0.0, 1.0)
    why = {}
    assert_allclose(requirements.evaluate(reqs, _log(t, 1.5 - t), None, KNOWN, why)["r"], 0.5, rtol=1e-12)
    assert why == {}


def test_a_requirement_is_frozen_a_campaign_shares_it_across_its_runs():
    # parse_table runs once for a campaign, and each run evaluates the same Requirement: none may change it
    req = requirements.parse_table({"r": "always (err <= 1)"}, KNOWN)["r"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        req.text = "always (s_err <= 2)"
    assert {req: 1}[requirements.parse_table({"r": "always (err <= 1)"}, KNOWN)["r"]] == 1  # equal, so one key


def test_signals_of_the_same_index_are_apart():
    # e[0], u2[0] and ctrl[0] are three columns: e[0] - u2[0] on e_x = 0.5, u2_0 = -1 is 1.5, so the robustness of
    # always (e[0] - u2[0] <= 1) is 1 - 1.5
    reqs = requirements.parse_table({"r": "always (e[0] - u2[0] <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    assert_allclose(requirements.evaluate(reqs, _log(t, np.full(11, 0.5), u2_0=np.full(11, -1.0)), None, KNOWN)["r"],
                    -0.5, rtol=1e-14)


@pytest.mark.parametrize("formula, reads, ends", [
    # eventually[0:1] judges historically[0:0.5] at every t in [0, 1]: at t = 0 it reads [-0.5, 0], before the data
    ("eventually[0:1] (historically[0:0.5] (err <= 1))", "[-0.5, 1]", (1.0, 2.8)),
    # the left side of until[0.5:1] holds from t = 0 on, so its historically reads [-0.5, 0] too
    ("(historically[0:0.5] (err <= 2)) until[0.5:1] (err <= 1)", "[-0.5, 1]", (1.0, 2.8)),
    # and until's left side is judged up to the window's end, 0.5 s: its eventually[0:1] reads up to 1.5 s
    ("(eventually[0:1] (err <= 1)) until[0:0.5] (err <= 2)", "[0, 1.5]", (1.0, 1.2)),
    # an untimed since's left side is judged from 0 on, whatever time the since is judged at (0.5 s here)
    ("eventually[0.5:0.5] ((historically[0:0.2] (err <= 2)) since (err <= 1))", "[-0.2, 0.5]", (1.0, 2.8)),
    # a timed since's left side is judged up to the time the since is (2 s), its right side up to 2 - 0.5 s
    ("eventually[2:2] ((eventually[0:1] (err <= 2)) since[0.5:1] (err <= 1))", "[0, 3]", (2.8,)),
])
def test_a_window_inside_another_reads_where_the_outer_one_judges_it(formula, reads, ends):
    if reads.startswith("[-"):  # it reads before 0 at t = 0, on every log: refused before the run (pass 14)
        with pytest.raises(ConfigError, match=rf"^requirements\.r: reads from t = {reads[1:].split(',')[0]} s at t = 0"):
            requirements.parse_table({"r": formula}, KNOWN)
        return
    reqs = requirements.parse_table({"r": formula}, KNOWN)
    for end in ends:  # each log too short for what it reads
        t = np.linspace(0.0, end, 13)
        why = {}
        assert requirements.evaluate(reqs, _log(t, np.full(13, 0.5)), None, KNOWN, why) == {"r": None}
        assert why == {"r": f"reads {reads} s, the log spans [0, {end:g}] s"}


def test_the_reason_a_log_is_not_finite_names_the_signals_that_are_not():
    reqs = requirements.parse_table({"r": "always (err + u1 + e[0] <= 5)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    why = {}
    e_x = np.r_[np.full(10, 1.0), np.nan]  # err and e[0] both read e_x; u1 is finite
    assert requirements.evaluate(reqs, _log(t, e_x, u1=0 * t), None, KNOWN, why) == {"r": None}
    named = why["r"].removesuffix(" not finite on the log")
    assert sorted(named.split(", ")) == ["e[0]", "err"], why  # in the order of the requirement's signals


@pytest.mark.parametrize("end", [0.25, 1.0, 1000.0])
def test_a_window_within_the_logs_round_off_of_its_ends_is_decided_and_one_past_it_is_not(end):
    # the slack is 1e-9 of the logged span, and at least 1e-9 s: a window's end given as 1000 meets a last row logged
    # at 1000 - 5e-7, and a past window at t = 0 may reach 5e-10 s before the first row of a log of 0.25 s
    near, far = 5e-10 * max(1.0, end), 1e-8 * max(1.0, end)
    t = np.linspace(0.0, end - near, 11)
    log = _log(t, 0.25 + t / end)
    inside = requirements.parse_table({"fut": f"always[0:{end:g}] (err <= 2)", "past": f"once[0:{near:g}] (err <= 1)"},
                                      KNOWN)
    assert_allclose(list(requirements.evaluate(inside, log, None, KNOWN).values()), [2 - 1.25, 1 - 0.25], rtol=1e-8)
    past = requirements.parse_table({"fut": f"always[0:{end + far:.15g}] (err <= 2)"}, KNOWN)
    assert requirements.evaluate(past, log, None, KNOWN) == {"fut": None}
    if far > requirements.BEFORE_EVERY_LOG:  # so far before 0 that no log decides it: refused before the run
        with pytest.raises(ConfigError, match=r"^requirements\.past: reads from t = "):
            requirements.parse_table({"past": f"once[0:{far:g}] (err <= 1)"}, KNOWN)
    else:
        past = requirements.parse_table({"past": f"once[0:{far:g}] (err <= 1)"}, KNOWN)
        assert requirements.evaluate(past, log, None, KNOWN) == {"past": None}


# the traces a formula is tried on before the run: a positive, one under 1 and one over it, a negative
TRIAL_VALUES = (1.0, 0.25, 3.0, -2.0)


@pytest.mark.parametrize("v", TRIAL_VALUES)
def test_a_formula_defined_at_one_trial_value_alone_is_accepted(v):
    # sqrt(-(x - v)^2) is defined at x = v only: on a log of e[0] = v its robustness is 1 - 0
    reqs = requirements.parse_table({"r": f"always (sqrt(0 - (e[0] - {v}) * (e[0] - {v})) <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 3)
    assert requirements.evaluate(reqs, _log(t, np.full(3, v)), None, KNOWN)["r"] == 1.0
    assert 2.0 not in TRIAL_VALUES
    with pytest.raises(ConfigError, match=r"^requirements\.r: cannot be evaluated on any log of its signals: sqrt"):
        requirements.parse_table({"r": "always (sqrt(0 - (e[0] - 2.0) * (e[0] - 2.0)) <= 1)"}, KNOWN)


def test_a_formula_of_negative_values_only_is_left_to_the_data():
    # 1 / sqrt(-x): undefined at 0 and for x > 0; on a log of e[0] = -4 its robustness is 1 - 1 / 2
    reqs = requirements.parse_table({"r": "always (1 / sqrt(0 - e[0]) <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 3)
    assert requirements.evaluate(reqs, _log(t, np.full(3, -4.0)), None, KNOWN)["r"] == 0.5


def test_on_python_3_13_rtamt_is_given_the_typing_io_it_imports(monkeypatch):
    # 3.13 removed typing.io, which rtamt's antlr parsers import: _rtamt puts back the one name they read
    import sys
    import typing

    monkeypatch.delitem(sys.modules, "typing.io", raising=False)
    monkeypatch.setattr(sys, "version_info", (3, 13, 0, "final", 0))
    requirements._rtamt()
    assert sys.modules["typing.io"].TextIO is typing.TextIO


@pytest.mark.parametrize("formula", ["always (err <= 1)\nalways[5:1] (err <= 1)",
                                     "always (err <= 2)\nalways[0:5] (err <= 1)"])
def test_a_formula_of_several_lines_is_refused(formula):
    # rtamt reads each line as a formula and gives the last one's value: the second line's backwards window was never
    # checked, and on a 1 s log always[0:5] was judged (0.5, rtamt extrapolating its last sample)
    with pytest.raises(ConfigError, match=r"^requirements\.r: is 2 STL formulas, one a line"):
        requirements.parse_table({"r": formula}, KNOWN)


def test_a_past_window_inside_a_future_one_reads_back_from_where_that_one_judges_it():
    # eventually[2:2] judges at t = 2; once[0.5:1] there reads [1, 1.5]; eventually[0:1.5] inside it reads up to 3.
    # On err = t / 3 the robustness is max over t' in [1, 1.5] of max over [t', t' + 1.5] of 1 - s / 3: 1 - 1 / 3
    reqs = requirements.parse_table({"r": "eventually[2:2] (once[0.5:1] (eventually[0:1.5] (err <= 1)))"}, KNOWN)
    assert requirements.reach(reqs["r"].spec(), 3.0) == (0.0, 3.0)
    t = np.linspace(0.0, 3.0, 31)
    assert_allclose(requirements.evaluate(reqs, _log(t, t / 3), None, KNOWN)["r"], 2 / 3, rtol=1e-12)
    assert requirements.evaluate(reqs, _log(t[:-1], t[:-1] / 3), None, KNOWN)["r"] is None  # a log of 2.9 s


def test_a_formula_rtamt_cannot_read_is_refused_with_where_and_what_not_its_list_of_expected_tokens():
    with pytest.raises(ConfigError) as e:
        requirements.parse_table({"r": "always (err <= )"}, KNOWN)
    assert str(e.value) == "requirements.r: is not an STL formula rtamt reads: 1:17: Syntax ERROR, mismatched input ')'"


def test_the_reason_an_evaluation_failed_is_its_errors_text_on_one_line_and_at_most_120_characters(monkeypatch):
    reqs = requirements.parse_table({"r": "always (err <= 1)"}, KNOWN)
    text = "x" * 100 + "\n  " + "y" * 100

    def fails(*_):
        raise ZeroDivisionError(text)

    monkeypatch.setattr(requirements, "_run", fails)
    why = {}
    t = np.linspace(0.0, 1.0, 3)
    assert requirements.evaluate(reqs, _log(t, 0 * t), None, KNOWN, why) == {"r": None}
    assert why == {"r": "cannot be evaluated on this log: " + ("x" * 100 + " " + "y" * 100)[:120]}
