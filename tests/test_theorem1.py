"""Theorem 1's verdict (mjtrack.verdict.theorem1): each check on exact sequences, and on physics runs that must break it."""

import math
import shutil

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.verdict import theorem1
from mjtrack.verdict.theorem1 import SLACK, Verdict, clopper_pearson_upper, decay_update, error_update

from conftest import ROOT, build, simulate


class _Cert:
    epsilon, rate, v3_limit = 0.5, 0.2, 0.125


def _verdict(emax=100.0, dt=0.01):
    return Verdict(_Cert, dt, "continuous", emax)


def _feed(v, ts, v3s, errs, damping=1.0):
    for t, v3, e in zip(ts, v3s, errs):
        decay_update(v.state, float(t), float(v3), damping)
        error_update(v.state, float(t), float(e))


def _sharp(t, v3_0, lam=0.2, v_inf=0.125):
    return v_inf + (v3_0 - v_inf) * np.exp(-lam * t)


# --- each check on sequences whose margins are known in closed form -------------------------------------


def test_an_exact_exponential_faster_than_certified_holds_every_check():
    v = _verdict()
    t = np.arange(2001) * 0.01
    v3 = _sharp(t, 10.0, lam=0.7)
    _feed(v, t, v3, 0.9 * np.sqrt(2 * v3))
    r = v.record("ok", 0.9 * math.sqrt(20.0))
    assert r["holds"] is True and r["error_bound"]["holds"] and r["decay"]["holds"] and r["bounded"]
    assert_allclose(r["decay"]["lambda_measured_per_s"], 0.7, rtol=1e-9)
    # the decay margin is smallest at the first step after 0: 1 - V3(h) / bound(h)
    assert_allclose(r["decay"]["margin_min"], 1 - v3[1] / _sharp(0.01, 10.0), rtol=1e-12)
    # ||e|| = 0.9 sqrt(2 V3) against sqrt(2 bound): the margin is 1 - 0.9 sqrt(V3 / bound), smallest at t = 0
    assert_allclose(r["error_bound"]["margin_min"], 0.1, rtol=1e-12)
    assert_allclose(r["envelope_ratio"], 1 / 0.9, rtol=1e-12)
    # ||e|| falls to epsilon = 0.5 when V3 = (0.5 / 0.9)^2 / 2; resolution one step
    t_eps = -math.log(((0.5 / 0.9) ** 2 / 2 - 0.125) / (10.0 - 0.125)) / 0.7
    assert abs(r["time_to_epsilon_s"] - t_eps) <= 0.01 + 1e-9


def test_the_robustness_weighs_each_margin_by_the_decay_that_has_had_time_to_act():
    # V3 at 0.7 /s against the certified 0.2, and ||e|| = sqrt(2 V3): (9) tight, so the error bound's margin
    # is 0 at t = 0 and the decay's is O(t) after it; both plain minima sit at t -> 0, where no dynamics
    # can break either. The robustness is each margin over min(1, lambda t), at t > 0 only.
    v = _verdict()
    t = np.arange(2001) * 0.01
    v3 = _sharp(t, 10.0, lam=0.7)
    e = np.sqrt(2 * v3)
    _feed(v, t, v3, e)
    r = v.record("ok", float(e[0]))
    w = np.minimum(1.0, 0.2 * t[1:])
    dec = 1 - v3[1:] / _sharp(t[1:], 10.0)
    env = np.sqrt(0.25 + (20.0 - 0.25) * np.exp(-0.2 * t[1:]))
    err = 1 - e[1:] / env
    assert r["error_bound"]["margin_min"] == 0.0 and r["decay"]["margin_min"] < 0.005
    assert_allclose(r["decay"]["robustness"], np.min((dec + SLACK) / w), rtol=1e-12)
    assert_allclose(r["error_bound"]["robustness"], np.min((err + SLACK) / w), rtol=1e-12)
    # At t -> 0 the decay's term tends to V3's excess rate over lambda in units of lambda, (0.7 - 0.2) / 0.2
    # times V3(0)'s share above V_inf, 2.47; both minima move to the end (0.59 and 0.36), far from 0.
    assert_allclose((dec[0] + SLACK) / w[0], 2.5 * (10.0 - 0.125) / 10.0, rtol=0.01)  # O(h) at h = 0.01 s
    assert r["decay"]["robustness"] > 100 * r["decay"]["margin_min"] and r["error_bound"]["robustness"] > 0.3


@pytest.mark.parametrize("lam", [0.2, 5.0])
def test_a_checks_robustness_is_negative_exactly_where_its_margin_breaks_the_slack(lam):
    for t in (1e-3, 1.0, 50.0):
        for margin in (-0.3, -2 * SLACK, -0.5 * SLACK, 0.0, 0.2):
            r = theorem1.robustness_term(margin, SLACK, lam, t)
            assert (r < 0) == (margin < -SLACK), (t, margin)
            assert abs(r) >= abs(margin + SLACK)


def test_a_decay_slower_than_certified_fails_by_its_exact_margin():
    # V3 at 0.15 /s against the certified 0.2: the relative excess grows with t, largest at the end.
    v = _verdict()
    t = np.arange(1001) * 0.01
    v3 = _sharp(t, 10.0, lam=0.15)
    _feed(v, t, v3, np.full_like(t, 1e-3))
    r = v.record("ok", 1e-3)
    bound = _sharp(t, 10.0)
    assert r["decay"]["holds"] is False and r["holds"] is False and r["error_bound"]["holds"]
    assert_allclose(r["decay"]["margin_min"], ((bound - v3) / bound)[1:].min(), rtol=1e-12)
    assert r["decay"]["t_margin_min_s"] == 10.0
    # the first step whose excess passes the slack
    first = t[1:][((bound - v3) / bound)[1:] < -SLACK][0]
    assert r["decay"]["t_first_violation_s"] == first
    assert_allclose(r["decay"]["lambda_measured_per_s"], 0.15, rtol=1e-9)
    # the printed (15) is weaker by V_inf e^(-lambda t): its margin is larger
    assert r["decay"]["printed_15_margin_min"] > r["decay"]["margin_min"]


def test_an_error_above_the_envelope_fails_by_its_exact_margin_at_its_time():
    v = _verdict()
    t = np.arange(501) * 0.01
    v3 = _sharp(t, 2.0)
    env = np.sqrt(2 * v3)  # sqrt(eps^2 + (2 V3(0) - eps^2) e^(-lambda t)) = sqrt(2 x the sharp bound)
    err = 0.5 * env
    err[300] = 1.25 * env[300]  # one step out, at t = 3 s
    _feed(v, t, v3, err)
    r = v.record("ok", err[0])
    assert r["error_bound"]["holds"] is False and r["decay"]["holds"] and r["holds"] is False
    assert_allclose(r["error_bound"]["margin_min"], -0.25, rtol=1e-12)
    assert r["error_bound"]["t_margin_min_s"] == r["error_bound"]["t_first_violation_s"] == 3.0


def test_an_excess_within_the_round_off_slack_holds_and_one_just_past_it_fails():
    for excess, held in ((0.5 * SLACK, True), (2 * SLACK, False)):
        v = _verdict()
        _feed(v, [0.0, 1.0], [2.0, _sharp(1.0, 2.0) * (1 + excess)], [0.1, 0.1])
        assert v.record("ok", 0.1)["decay"]["holds"] is held


def test_bounded_is_the_status_and_a_run_cut_short_has_no_verdict():
    for status, bounded, holds in (("ok", True, True), ("diverged", False, False), ("timeout", None, None)):
        v = _verdict()
        _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
        r = v.record(status, 0.1)
        assert (r["bounded"], r["holds"]) == (bounded, holds), status
    for status in ("timeout", "error"):  # one status table (mjtrack.verdict.statuses): a run cut short has no verdict,
        v = _verdict()                   # not even from a violation before the cut, and no robustness
        _feed(v, [0.0, 1.0], [2.0, 3.0], [0.1, 0.1])
        r = v.record(status, 0.1)
        assert r["holds"] is r["error_bound"]["holds"] is r["decay"]["holds"] is None, status
        assert r["error_bound"]["robustness"] is r["decay"]["robustness"] is None, status
        assert v.record("diverged", 0.1)["holds"] is False


def test_a_damping_that_adds_energy_gets_no_certificate_and_no_verdict():
    v = _verdict()
    _feed(v, [0.0, 1.0, 2.0], [2.0, 1.0, 0.5], [0.1, 0.1, 0.1], damping=0.3)
    assert v.record("ok", 0.1)["certified"]
    decay_update(v.state, 3.0, 0.4, -0.01)
    r = v.record("ok", 0.1)
    assert r["certified"] is False and r["holds"] is None and "t = 3.000 s" in r["reason"]
    assert "-0.01" in r["reason"]


def test_vacuous_is_an_envelope_that_never_falls_below_the_divergence_limit():
    v = Verdict(_Cert, 0.01, "mujoco", 0.4)  # epsilon 0.5 >= 0.4
    _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
    r = v.record("ok", 0.1)
    assert r["vacuous"] and "epsilon = 0.5 m is at least limits.max_position_error = 0.4 m" in r["vacuous_reason"]
    v = Verdict(_Cert, 0.01, "mujoco", 1.5)  # epsilon under the limit, but V3(0) = 200 keeps the envelope above it
    t = np.arange(11) * 0.1
    _feed(v, t, _sharp(t, 200.0), np.full(11, 0.1))
    r = v.record("ok", 0.1)
    assert r["vacuous"] and "never fell below" in r["vacuous_reason"]
    v = Verdict(_Cert, 0.01, "mujoco", 1.5)
    t = np.arange(401) * 0.1  # 40 s: the envelope comes down to sqrt(0.25 + 399.75 e^-8) = 0.62 m
    _feed(v, t, _sharp(t, 200.0), np.full(401, 0.1))
    assert not v.record("ok", 0.1)["vacuous"]


def test_clopper_pearson_upper_bounds_by_hand():
    assert_allclose(clopper_pearson_upper(0, 256), 1 - 0.05 ** (1 / 256), rtol=1e-10)  # 1.16 %
    assert_allclose(clopper_pearson_upper(0, 256), 0.011634, atol=1e-6)
    assert clopper_pearson_upper(5, 5) == 1.0 and clopper_pearson_upper(0, 0) is None
    # 1 of 10: the 0.95 quantile of Beta(2, 9), which solves 1 - (1 - p)^10 - 10 p (1 - p)^9 = 0.05
    p = clopper_pearson_upper(1, 10)
    assert_allclose(1 - (1 - p) ** 10 - 10 * p * (1 - p) ** 9, 0.95, rtol=1e-9)


def test_flatten_gives_every_column_and_none_without_the_law():
    v = _verdict()
    _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
    flat = theorem1.flatten(v.record("ok", 0.1))
    assert list(flat) == list(theorem1.COLUMNS)
    assert flat["theorem1.decay.holds"] is True and flat["theorem1.plant"] == "continuous"
    assert all(x is None for x in theorem1.flatten(None).values())


def test_a_record_carries_its_certificate_its_loop_and_a_run_the_law_never_reached():
    for plant, loop in (("mujoco", "sampled"), ("ode", "sampled"), ("continuous", "continuous")):
        v = Verdict(_Cert, 0.01, plant, 100.0)
        _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
        r = v.record("ok", 0.5)
        assert (r["plant"], r["loop"]) == (plant, loop)
        assert (r["epsilon_m"], r["lambda_per_s"], r["V3_limit"], r["slack"]) == (0.5, 0.2, 0.125, 1e-8)
        assert r["V3_0"] == 2.0 and r["certified"] is True and r["reason"] is None
        assert_allclose(r["envelope_ratio"], math.sqrt(2 * 2.0) / 0.5, rtol=1e-15)  # sqrt(2 V3(0)) / ||e(0)||
        assert v.record("ok", 0.0)["envelope_ratio"] is None  # no error at the start: no ratio
    # a plant named on the command line is a string of its own, equal to the literal, not the same object
    assert Verdict(_Cert, 0.01, "".join(["contin", "uous"]), 100.0).record("ok", 0.5)["loop"] == "continuous"
    r = Verdict(_Cert, 0.01, "mujoco", 100.0).record("ok", 0.5)  # stopped before the first control step
    assert r["V3_0"] is None and r["certified"] is False and "never ran" in r["reason"]
    assert r["holds"] is r["error_bound"]["holds"] is r["decay"]["holds"] is None and r["bounded"] is True
    assert r["envelope_ratio"] is r["time_to_epsilon_s"] is None and r["vacuous"] is False
    assert r["error_bound"]["margin_min"] is r["decay"]["lambda_measured_per_s"] is None  # infinities are no values
    assert theorem1.flatten(r)["theorem1.error_bound.robustness"] is None


def test_each_check_holds_at_exactly_its_slack_and_a_damping_at_exactly_its_own():
    for col, key in ((theorem1.ERR_MARGIN, "error_bound"), (theorem1.DEC_MARGIN, "decay")):
        for margin, held in ((-SLACK, True), (-SLACK * (1 + 1e-9), False), (0.0, True)):
            v = _verdict()
            _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
            v.state[col] = margin
            r = v.record("ok", 0.1)
            assert r[key]["holds"] is held and r["holds"] is held and r[key]["margin_min"] == margin, (key, margin)
    for damping, certified in ((-theorem1.DAMPING_SLACK, True), (-2 * theorem1.DAMPING_SLACK, False), (0.0, True)):
        v = _verdict()
        _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1], damping=damping)
        assert v.record("ok", 0.1)["certified"] is certified, damping


def test_an_epsilon_equal_to_the_divergence_limit_is_the_reason_a_run_is_vacuous():
    v = Verdict(_Cert, 0.01, "mujoco", 0.5)  # epsilon 0.5 m, exactly limits.max_position_error
    _feed(v, [0.0, 1.0], [2.0, 1.0], [0.1, 0.1])
    r = v.record("ok", 0.1)
    assert r["vacuous"] and r["vacuous_reason"] == "epsilon = 0.5 m is at least limits.max_position_error = 0.5 m"


def test_time_to_epsilon_is_given_to_an_ok_run_that_ends_inside_alone():
    v = _verdict()
    t = np.arange(11) * 0.1
    _feed(v, t, _sharp(t, 2.0), np.r_[np.full(5, 0.9), np.full(6, 0.1)])  # outside epsilon = 0.5 up to t = 0.4 s
    assert_allclose(v.record("ok", 0.9)["time_to_epsilon_s"], 0.41, rtol=1e-12)  # the step after the last outside
    for status in ("diverged", "timeout", "error"):
        assert v.record(status, 0.9)["time_to_epsilon_s"] is None, status
    v = _verdict()
    _feed(v, t, _sharp(t, 2.0), np.full(11, 0.1))  # inside from the start
    assert v.record("ok", 0.1)["time_to_epsilon_s"] == 0.0


def test_the_printed_line_of_a_run_says_each_check_its_margin_and_the_plant():
    ok = {"holds": True, "margin_min": 0.1234, "t_first_violation_s": None}
    rec = {"plant": "mujoco", "loop": "sampled", "certified": True, "reason": None, "holds": True,
           "error_bound": ok, "decay": {**ok, "margin_min": 0.5, "lambda_measured_per_s": 0.712},
           "lambda_per_s": 0.2, "bounded": True, "vacuous": False, "vacuous_reason": None}
    assert theorem1.describe(rec) == ("Theorem 1 on mujoco (sampled loop): holds - error bound holds (margin 12.3 %), "
                                      "decay (15) holds (margin 50 %; V3's rate 0.712 /s, certified 0.2 /s), bounded")
    bad = {"holds": False, "margin_min": -0.05, "t_first_violation_s": 7.176}
    rec2 = {**rec, "holds": False, "error_bound": bad, "bounded": False, "vacuous": True, "vacuous_reason": "why",
            "decay": {"holds": None, "margin_min": None, "t_first_violation_s": None, "lambda_measured_per_s": None}}
    assert theorem1.describe(rec2) == ("Theorem 1 on mujoco (sampled loop): violated - error bound fails from "
                                       "t = 7.176 s (margin -5 %), decay (15) undecided, not bounded (diverged); "
                                       "vacuous: why")
    rec3 = {**rec, "holds": None, "bounded": None, "error_bound": {**ok, "margin_min": None}}
    assert theorem1.describe(rec3).endswith("undecided - error bound holds (margin -), decay (15) holds (margin 50 %; "
                                            "V3's rate 0.712 /s, certified 0.2 /s), boundedness undecided")
    none = {**rec, "certified": False, "reason": "the law never ran"}
    assert theorem1.describe(none) == "Theorem 1 on mujoco (sampled loop): no certificate - the law never ran"


def test_a_campaigns_line_counts_each_check_and_says_its_bound():
    part = {"plant": ["mujoco", "ode"], "vacuous": 2, "uncertified": 1,
            "checks": {"holds": {"held": 7, "runs": 9, "violation_upper_95": 0.4},
                       "error_bound": {"held": 8, "runs": 9}, "decay": {"held": 7, "runs": 8},
                       "bounded": {"held": 9, "runs": 10}}}
    assert theorem1.describe_campaign(part) == (
        "Theorem 1 on mujoco, ode: held in 7 of 9 judged runs (violation probability < 40 % at 95 %); "
        "error bound 8/9, decay 7/8, bounded 9/10; 2 vacuous, 1 uncertified apart")
    one = {**part, "plant": "ode", "checks": {**part["checks"], "holds": {"held": 0, "runs": 0,
                                                                        "violation_upper_95": None}}}
    assert theorem1.describe_campaign(one).startswith("Theorem 1 on ode: held in 0 of 0 judged runs; error bound")
    assert theorem1.describe_campaign({**part, "plant": []}).startswith("Theorem 1 on -: held")


def test_clopper_pearson_at_another_level_and_one_short_of_every_run():
    assert_allclose(clopper_pearson_upper(0, 100, 0.99), 1 - 0.01 ** (1 / 100), rtol=1e-10)
    # 9 of 10: the p at which 9 or fewer of 10 has probability 0.05, 1 - p^10 = 0.05
    assert_allclose(clopper_pearson_upper(9, 10), 0.95 ** (1 / 10), rtol=1e-10)
    assert clopper_pearson_upper(11, 10) == 1.0 and clopper_pearson_upper(0, -1) is None


# --- physics runs that must break a check, and runs that must keep it ------------------------------------


@pytest.mark.physics
def test_the_hovercraft_at_20_hz_breaks_the_error_bound():
    # Sample 102 of hover_sampling at 20 Hz: the loop stays ok (bounded), but the yaw loop (42 /s, N9) held
    # for 50 ms drives ||e|| out of the envelope from t = 7.176 s; by 10 s it is 32 % over. At 1 kHz the
    # same start keeps the bound with a 30 % margin.
    start = ("initial.position=[0.18457353511584618, -0.8623991827532791]", "initial.yaw=-1.6458288606309397")
    r = simulate("hovercraft_unicycle", "duration=10.0", "controller.rate=20.0", *start)
    t1 = r.theorem1
    assert r.status == "ok" and t1["bounded"] and t1["certified"] and not t1["vacuous"]
    assert t1["error_bound"]["holds"] is False and t1["holds"] is False
    assert abs(t1["error_bound"]["t_first_violation_s"] - 7.176) < 1e-9  # a physics step, exactly
    assert -0.34 < t1["error_bound"]["margin_min"] < -0.31  # -0.3248 measured
    assert t1["decay"]["holds"] is False and t1["decay"]["lambda_measured_per_s"] < 0  # V3 grows
    fast = simulate("hovercraft_unicycle", "duration=10.0", *start).theorem1
    assert fast["holds"] and fast["error_bound"]["margin_min"] > 0.25


@pytest.mark.physics
def test_the_ship_on_mujoco_breaks_the_decay_and_the_continuous_loop_keeps_it():
    # ship_circle at 5 ms: V3 decays at 0.0797 /s against the certified 0.1 /s, 5.2 % over the bound by
    # t = 11 s, while ||e|| stays 95 % under its envelope (so the error bound alone would say "holds").
    # The same gains under --plant continuous keep (15), at 0.102 /s: the zero-order hold breaks it.
    sampled = simulate("ship_circle", "duration=20.0").theorem1
    assert sampled["plant"] == "mujoco" and sampled["loop"] == "sampled"
    assert sampled["decay"]["holds"] is False and sampled["holds"] is False
    assert sampled["error_bound"]["holds"] and sampled["error_bound"]["margin_min"] > 0.9
    assert -0.055 < sampled["decay"]["margin_min"] < -0.05  # -0.05225 measured
    assert abs(sampled["decay"]["t_margin_min_s"] - 11.065) < 0.05
    assert sampled["decay"]["lambda_measured_per_s"] < 0.081
    theorem = simulate("ship_circle", "duration=20.0", plant="continuous").theorem1
    assert theorem["plant"] == "continuous" and theorem["loop"] == "continuous" and theorem["holds"] is True
    # the smallest margin, 1.0e-5 at the first step, is three orders above the slack: LSODA's error is not near it
    assert theorem["decay"]["margin_min"] > 1000 * SLACK
    assert theorem["decay"]["lambda_measured_per_s"] > 0.1


@pytest.mark.physics
def test_the_verdict_judges_the_true_error_and_v3_under_sensor_noise():
    # Every physics step logged and the law at every step, so the margins can be recomputed here from
    # the true state: the logged e is the true one, and V3 is re-evaluated by the law at the true state.
    # 0.1 m of position noise moves the measured V3 by tens of percent, so the measured margins differ.
    setup = build("hovercraft_unicycle", "duration=3.0", "output.log_rate=1000.0",
                  "disturbance.sensor_noise.position=0.1", "disturbance.sensor_noise.seed=3")
    from mjtrack.sim import runner

    r = runner.run(setup, runner.make_plant(setup, "mujoco"))
    t1, law = r.theorem1, setup.law
    t = r.column("t")
    v3_true = np.empty(len(t))
    for k in range(len(t)):
        c, s = math.cos(r.column("yaw")[k]), math.sin(r.column("yaw")[k])
        p = np.array([r.column("x")[k], r.column("y")[k]])
        v, w = np.array([r.column("u")[k], r.column("v")[k]]), np.array([r.column("r")[k]])
        v3_true[k] = law(setup.reference(t[k]), p, np.array([[c, -s], [s, c]]), v, w).V3
    err_true = r.position_error()
    eps, lam = t1["epsilon_m"], t1["lambda_per_s"]
    env = np.sqrt(eps**2 + (2 * v3_true[0] - eps**2) * np.exp(-lam * t))
    bound = eps**2 / 2 + (v3_true[0] - eps**2 / 2) * np.exp(-lam * t)
    assert_allclose(t1["V3_0"], v3_true[0], rtol=1e-12)
    assert_allclose(t1["error_bound"]["margin_min"], ((env - err_true) / env).min(), rtol=1e-9)
    assert_allclose(t1["decay"]["margin_min"], ((bound - v3_true) / bound)[1:].min(), rtol=1e-9)
    v3_measured = r.column("V3")  # what the law saw
    assert np.abs(v3_measured / v3_true - 1).max() > 0.1


@pytest.mark.physics
def test_the_printed_auv_example_is_vacuous():
    # auv_helix_paper's gains certify epsilon = 32,688 m: above the scenario's 200 m divergence limit, the
    # certificate says nothing the harness does not already enforce. Flagged, not passed.
    t1 = simulate("auv_helix_paper", "duration=0.5").theorem1
    assert t1["vacuous"] and t1["epsilon_m"] > 3.2e4
    assert "is at least limits.max_position_error = 200 m" in t1["vacuous_reason"]


@pytest.mark.physics
def test_negative_yaw_damping_under_section_5s_form_gets_no_certificate(tmp_path):
    # Section 5's u2 keeps -d_w z2 in place: with d_w < 0 that term adds energy and H2's argument fails.
    for name in ("hovercraft.xml", "hovercraft_scene.xml"):
        shutil.copy(ROOT / "models" / name, tmp_path / name)
    mjcf = tmp_path / "hovercraft.xml"
    mjcf.write_text(mjcf.read_text().replace('damping="0.41"', 'damping="-0.41"'))
    scene = f'vehicle="{tmp_path / "hovercraft_scene.xml"}"'
    t1 = simulate("hovercraft_unicycle", "duration=1.0", scene).theorem1
    assert t1["certified"] is False and t1["holds"] is None
    assert "eigenvalue of -1 of its norm at t = 0.000 s" in t1["reason"]
    # Section 3's form cancels the damping instead: certified whatever its sign
    t3 = simulate("hovercraft_unicycle", "duration=1.0", scene, 'controller.h_form="section3"').theorem1
    assert t3["certified"] and t3["holds"]


# --- the folds' corners: each a record's field computed in the test from the sequence fed -----------------------


class _Exact:
    """A certificate of a perfect model: no disturbance, so epsilon = V_inf = 0."""
    epsilon, rate, v3_limit = 0.0, 0.2, 0.0


def test_a_run_on_its_reference_under_a_perfect_model_holds_both_checks_at_a_margin_of_zero():
    # epsilon = 0 and V3(0) = 0: the envelope and (14)'s bound are 0 at every t, and so are ||e|| and V3. A bound of
    # 0 met by a value of 0 is a margin of 0, not a violation
    v = Verdict(_Exact, 0.01, "continuous", 100.0)
    _feed(v, [0.0, 0.5, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    r = v.record("ok", 0.0)
    assert r["holds"] is True and r["error_bound"]["margin_min"] == 0.0 and r["decay"]["margin_min"] == 0.0
    assert r["error_bound"]["t_first_violation_s"] is None and r["decay"]["t_first_violation_s"] is None
    _feed(v, [1.5], [0.0], [1e-3])  # any error over a bound of 0 breaks it
    assert v.record("ok", 0.0)["error_bound"]["holds"] is False


@pytest.mark.parametrize("lam", [0.0, -0.5])
def test_a_robustness_without_a_positive_decay_rate_is_the_plain_margin(lam):
    # min(1, lambda t) <= 0 weighs nothing: the robustness is margin + slack, its sign the margin's
    for t in (0.5, 1.0, 3.0):
        for margin in (-0.3, 0.0, 0.2):
            assert theorem1.robustness_term(margin, SLACK, lam, t) == margin + SLACK, (lam, t, margin)


def test_the_printed_15s_margin_is_of_v3_0_e_minus_lambda_t_plus_v_inf():
    # V3(0) = 0.5 and V_inf = 0.125: (15) as printed, V3(0) e^(-0.2 t) + V_inf, is under 1 throughout; V3 decays at
    # 0.1 /s toward V_inf, slower than certified, so (14) fails and (15)'s margin is smallest at the end
    v = _verdict()
    t = np.arange(101) * 0.1
    v3 = _sharp(t, 0.5, lam=0.1)
    _feed(v, t, v3, np.full_like(t, 1e-3))
    printed = 0.5 * np.exp(-0.2 * t[1:]) + 0.125
    r = v.record("ok", 1e-3)
    assert_allclose(r["decay"]["printed_15_margin_min"], ((printed - v3[1:]) / printed).min(), rtol=1e-12)
    assert r["decay"]["printed_15_margin_min"] < 0 and r["decay"]["holds"] is False


def test_a_run_that_starts_at_or_under_v_inf_has_no_measured_rate():
    # V3(0) - V_inf <= 0: there is no excess to decay, and log((V3 - V_inf) / (V3(0) - V_inf)) has no value
    for v3_0 in (0.125, 0.1):  # V_inf = 0.125
        v = _verdict()
        _feed(v, [0.0, 1.0, 2.0], [v3_0, 0.13, 0.14], [1e-3] * 3)
        r = v.record("ok", 1e-3)
        assert r["decay"]["lambda_measured_per_s"] is None and r["decay"]["holds"] is False, v3_0


def test_the_verdicts_state_is_named_once_and_each_index_is_its_names():
    # The verdict's index constants are STATE's names, upper case, at their positions: one added to the
    # declaration and not the constants (or out of order) would fold a check into another's slot.
    names = theorem1.STATE
    assert [getattr(theorem1, n.upper()) for n in names] == list(range(len(names)))
    assert theorem1.N_STATE == len(names) and len(set(names)) == len(names)


# --- envelope_of: the STL signal "envelope" from a run's record -----------------------------------------


def _record(eps, lam, v3_0):
    return {"epsilon_m": eps, "lambda_per_s": lam, "V3_0": v3_0}


LN2 = math.log(2.0)  # e^(-lambda t) = 2^-t: the envelope's square is a sum of dyadic fractions, by hand


@pytest.mark.parametrize("record, t, want", [
    # V3(0) = 0.5 over epsilon^2 / 2 = 0.125: 0.25 + 0.75 2^-t falls from sqrt(2 V3(0)) = 1 toward epsilon
    (_record(0.5, LN2, 0.5), [0.0, 1.0, 2.0, 3.0], [1.0, math.sqrt(0.625), math.sqrt(0.4375), math.sqrt(0.34375)]),
    # V3(0) = 0.02 under epsilon^2 / 2: 0.25 - 0.21 2^-t rises from sqrt(0.04) = 0.2 to epsilon (exactly, by 1000 s)
    (_record(0.5, LN2, 0.02), [0.0, 1.0, 2.0, 1000.0], [0.2, math.sqrt(0.145), math.sqrt(0.1975), 0.5]),
    # a negative rate and V3(0) under epsilon^2 / 2: 0.25 - 0.21 2^t is below 0 from t = 1, and the envelope is 0
    (_record(0.5, -LN2, 0.02), [0.0, 1.0, 2.0], [0.2, 0.0, 0.0]),
    # V3(0) = 0 and epsilon = 0: 0 at every t
    (_record(0.0, 0.3, 0.0), [0.0, 5.0], [0.0, 0.0]),
    # V3(0) = 2.42, epsilon = 1.1 (epsilon^2 = 1.21, 2 V3(0) - epsilon^2 = 3.63), lambda = 0.5 ln 2: 1.21 (1 + 3 2^(-t/2))
    (_record(1.1, 0.5 * LN2, 2.42), [0.0, 2.0, 4.0], [2.2, 1.1 * math.sqrt(2.5), 1.1 * math.sqrt(1.75)]),
])
def test_the_envelope_signal_is_its_closed_form_from_the_record(record, t, want):
    got = theorem1.envelope_of(record, np.array(t))
    assert got.shape == (len(t),)
    assert_allclose(got, want, rtol=1e-15, atol=0.0)
    assert got[0] == pytest.approx(math.sqrt(2 * record["V3_0"]), rel=1e-15, abs=0.0)  # t = 0: sqrt(2 V3(0))
    for tk, w in zip(t, want):  # a scalar t gives a 0-d array of the same value
        one = theorem1.envelope_of(record, tk)
        assert one.shape == () and one == theorem1.envelope_of(record, np.array([tk]))[0]
        assert_allclose(one, w, rtol=1e-15, atol=0.0)
    assert_allclose(theorem1.envelope_of(record, list(t)), want, rtol=1e-15, atol=0.0)  # a list as an array


def test_the_envelope_signal_is_exact_where_its_terms_are():
    # 0.25 + 0.75 e^0 and 0.25 - 0.21 2^-1000 round to 1 and 0.25 exactly; a clipped square is exactly 0
    assert theorem1.envelope_of(_record(0.5, LN2, 0.5), 0.0) == 1.0
    assert theorem1.envelope_of(_record(0.5, LN2, 0.02), 1000.0) == 0.5
    assert list(theorem1.envelope_of(_record(0.5, -LN2, 0.02), np.array([1.0, 2.0, 10.0]))) == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("record", [None, {}, _record(0.5, 0.2, None)])
def test_the_envelope_signal_without_v3_0_is_nan_in_the_shape_of_t(record):
    # no record (no law), an empty one, or one whose law never reached a control step
    for t, shape in ((np.array([0.0, 1.0, 2.0]), (3,)), (1.0, ()), (np.zeros((2, 2)), (2, 2)), ([0.0, 1.0], (2,))):
        got = theorem1.envelope_of(record, t)
        assert got.shape == shape and np.isnan(got).all()
