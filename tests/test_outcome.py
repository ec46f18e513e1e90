"""A run's outcome is data, and its sentence is made from the data alone (issue 41: ``mjtrack.sim.outcome``).

Before, the runner wrote the cause of a divergence as prose and the API struck two phrases out of it when the
continuous rerun decided; phrases written elsewhere survived, and a clause contradicted the verdict beside it.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import given, strategies as st

from mjtrack.sim.outcome import BLOWUP_FACTOR, NEAR_SINGULAR, STATUS, Blowup, Outcome, Reason, Rerun, too_far
from mjtrack.verdict.statuses import STATUSES

GUESSES = ("Assumption 2 failing along the trajectory drove it", "which Theorem 1 rules out for the continuous law")

finite = st.floats(1e-6, 1e6, allow_nan=False)
blowups = st.builds(Blowup, t_s=st.floats(0, 100), v3=finite, v3_0=finite,
                    det_b_ratio=st.sampled_from([1e-9, NEAR_SINGULAR / 2, NEAR_SINGULAR, 0.5, 1.0]),
                    saturated=st.booleans())
reruns = st.builds(Rerun, cause=st.sampled_from(["sampled loop", "the law", "undetermined"]),
                   until_s=st.floats(0.01, 100), status=st.sampled_from(["ok", "diverged", "timeout", "error"]),
                   message=st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=40),
                   max_position_error_m=finite, wall_time_s=st.floats(0, 30), budget_s=st.just(30.0))
outcomes = st.builds(Outcome, reason=st.sampled_from(list(Reason)), t_s=st.floats(0, 100),
                     detail=st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=40),
                     error_m=finite, limit_m=finite, v3=finite, v3_0=finite,
                     blowup=st.none() | blowups, rerun=st.none() | reruns)


def test_every_reason_has_one_of_the_status_tables_statuses():
    assert set(STATUS) == set(Reason)
    assert set(STATUS.values()) <= set(STATUSES)
    assert STATUS[Reason.REACHED_END] == "ok" and STATUS[Reason.CONTROLLER_FAILED] == "error"
    assert STATUS[Reason.WALL_TIME] == "timeout"
    assert {STATUS[r] for r in (Reason.MUJOCO_WARNED, Reason.NON_FINITE, Reason.TOO_FAR, Reason.RANK_LOST)} == \
        {"diverged"}


@given(outcomes)
def test_a_decided_rerun_leaves_no_guess_at_the_cause_and_says_its_verdict_last(outcome):
    text = outcome.sentence()
    if outcome.reason is Reason.REACHED_END:
        assert text == ""
        return
    assert "\n" not in text
    if outcome.rerun is not None and outcome.reason is not Reason.CONTROLLER_FAILED \
            and outcome.reason is not Reason.WALL_TIME:
        assert text.endswith("; " + outcome.rerun.sentence())
    if outcome.rerun is not None and outcome.rerun.decided:
        head = text[:len(text) - len(outcome.rerun.sentence())]
        assert not any(g in head for g in GUESSES), text


@given(outcomes)
def test_the_record_carries_the_facts_as_fields(outcome):
    record = json.loads(json.dumps(outcome.record()))  # summary.json's own round trip
    assert record["reason"] == outcome.reason.value and record["t_s"] == outcome.t_s
    assert record["detail"] == (outcome.detail or None)
    if outcome.blowup is None:
        assert record["blowup"] is None
    else:
        assert record["blowup"] == {"t_s": outcome.blowup.t_s, "v3": outcome.blowup.v3, "v3_0": outcome.blowup.v3_0,
                                    "det_b_ratio": outcome.blowup.det_b_ratio, "saturated": outcome.blowup.saturated}
    if outcome.rerun is None:
        assert record["rerun"] is None
    else:
        assert record["rerun"]["cause"] == outcome.rerun.cause
        assert record["rerun"]["until_s"] == outcome.rerun.until_s


def _diverged(ratio: float, saturated: bool = False, rerun: Rerun | None = None) -> Outcome:
    return Outcome(Reason.NON_FINITE, 0.086, v3_0=2.0, blowup=Blowup(0.05, 40.0, 2.0, ratio, saturated), rerun=rerun)


def test_the_issues_auv_message_has_its_separator_and_no_contradicting_clause():
    # "...(over 10 x V3(0)) B of eq. (3) was already near-singular then (...); rerun in continuous time ... the
    # sampled loop diverged ..., not the law": a missing separator, and a guess the verdict beside it denies.
    rerun = Rerun("sampled loop", 0.1, "ok", "", 0.2, 1.0, 30.0)
    text = _diverged(2.7e-11, rerun=rerun).sentence()
    assert text == ("non-finite state at t = 0.086 s; before that, at t = 0.050 s, V3 had grown from 2 to 40 "
                    f"(over {BLOWUP_FACTOR:g} x V3(0)) with B of eq. (3) already near-singular (|det B| at 2.7e-11 "
                    "of its initial value); rerun in continuous time from the same start, the law stays bounded to "
                    "t = 0.1 s (max error 0.2 m): the sampled loop diverged (a control period too long for these "
                    "gains, or the engine's integration), not the law")


@pytest.mark.parametrize("ratio, saturated, guess", [
    (1e-3, False, GUESSES[0]), (1e-3, True, GUESSES[0]), (0.5, False, GUESSES[1]), (0.5, True, None)])
def test_without_a_rerun_the_log_guesses_from_b_and_the_actuators(ratio, saturated, guess):
    text = _diverged(ratio, saturated).sentence()
    for g in GUESSES:
        assert (g in text) == (g == guess), text
    undecided = _diverged(ratio, saturated, Rerun("undetermined", 0.1, "timeout", "w", 0.2, 30.0, 30.0)).sentence()
    assert undecided.startswith(text + "; a continuous-time rerun from the same start did not decide it")


def test_each_reasons_sentence_names_its_facts():
    assert Outcome(Reason.WALL_TIME, 1.5).sentence() == "wall-time limit reached at t = 1.500 s"
    assert Outcome(Reason.TOO_FAR, 2.0, error_m=12.5, limit_m=10.0).sentence() == \
        "position error 12.5 m exceeds limits.max_position_error = 10 m at t = 2.000 s"
    assert Outcome(Reason.CONTROLLER_FAILED, 0.3, "the controller C raised").sentence() == "the controller C raised"
    assert Outcome(Reason.MUJOCO_WARNED, 0.03, "Nan in CTRL.").sentence().startswith(
        'MuJoCo warned after the step to t = 0.030 s: "Nan in CTRL"; it resets a state')
    assert Outcome(Reason.RANK_LOST, 0.4, "det B = 0", v3=3.0, v3_0=1.0).sentence() == \
        "at t = 0.400 s, at a sane state (V3 = 3, V3(0) = 1): det B = 0"
    first = Outcome(Reason.RANK_LOST, 0.4, "det B = 0", blowup=Blowup(0.2, 40.0, 2.0, 1e-5, False)).sentence()
    assert first.startswith("at t = 0.400 s: det B = 0. The rank loss came first")


@given(limit=st.floats(1e-6, 1e6), above=st.floats(0.0, 1.0), ulps=st.integers(1, 4))
def test_a_too_far_error_reads_past_its_limit(limit, above, ulps):
    """The printed error is past the printed limit, however close they are (pass 13: a 5.0000x m error
    at three digits read "5 m exceeds ... 5.004 m")."""
    import math

    err = limit * (1.0 + above)
    for _ in range(ulps):
        err = math.nextafter(err, math.inf)
    text = too_far(err, limit)
    words = text.split()
    shown, printed_limit = float(words[2]), float(words[-2])
    assert printed_limit == limit and shown > printed_limit, text
    assert text.startswith("position error ") and words[-1] == "m"


def test_too_far_keeps_three_digits_where_they_suffice():
    assert too_far(12.5, 10.0) == "position error 12.5 m exceeds limits.max_position_error = 10 m"
    assert too_far(5.0040013, 5.004) == "position error 5.004001 m exceeds limits.max_position_error = 5.004 m"
