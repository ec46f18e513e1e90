"""Theorem 1's record and the STL signals of real runs, recomputed here from the log's columns alone.

Every physics step is logged (``output.log_rate`` = 1 / timestep), so the log holds every instant the
verdict folds: ||e|| at every physics step, V3 at every control step (its column holds the last control
step's value). From those columns and the certificate's three constants (epsilon, lambda, V_inf, which
the record states) this file recomputes, as ``mjtrack/verdict/theorem1.py``'s notes define them:

- the envelope sqrt(eps^2 + (2 V3(0) - eps^2) e^(-lambda t)), its minimum (what ``vacuous`` reads);
- the error bound's and the decay's margins, where they are smallest, their first violation (a margin below
  -SLACK), and each check's robustness min over t > 0 of (margin + SLACK) / min(1, lambda t);
- the measured rate min over control steps of -ln((V3 - V_inf) / (V3(0) - V_inf)) / t;
- ``time_to_epsilon_s``: one physics step after the last step outside epsilon, for an ``ok`` run that ends
  inside it (0 for one never outside), None otherwise;
- every STL signal ``mjtrack.verdict.requirements`` defines, and requirements over each (its minimum and maximum).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.verdict import requirements, theorem1
from mjtrack.sim import runner
from mjtrack.outputs.summary import summarize
from mjtrack.verdict.theorem1 import SLACK, Verdict, decay_update, error_update

from conftest import ROOT, build


#: The verdict folds in numba with math.exp and math.sqrt, this file in numpy: the same IEEE operations but
#: for exp's last ulp. A margin is a difference of two numbers near 1 that loses at most 3 digits to
#: cancellation here (the smallest margin met, 0.012, of values ~1.1), so 1e-12 relative is round-off;
#: every mutant the file kills moves a margin by 1e-5 relative or more (one physics step of 1 ms).
RTOL = 1e-12
#: rtamt's dense-time min and max of a piecewise-linear signal are its samples' min and max, exactly.
START = ("initial.position=[0.18457353511584618, -0.8623991827532791]", "initial.yaw=-1.6458288606309397")


def _run(*overrides, duration):
    setup = build("hovercraft_unicycle", f"duration={duration}", "output.log_rate=1000.0", *overrides)
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    return setup, result


def _check(times, margin) -> dict:
    """A check's margin min, where it is, its first violation (a margin below -SLACK) and whether it holds."""
    out = {"margin_min": margin.min(), "t_margin_min_s": times[np.argmin(margin)]}
    bad = times[margin < -SLACK]
    out["t_first_violation_s"] = bad[0] if len(bad) else None
    out["holds"] = bool(margin.min() >= -SLACK)
    return out


def error_oracle(rec, t, err, v3_0) -> tuple[np.ndarray, dict]:
    """The envelope at the log's times and the error bound's part of the record, from ||e|| at every physics step,
    V3(0) and the certificate's epsilon and lambda."""
    eps, lam = rec["epsilon_m"], rec["lambda_per_s"]
    env = np.sqrt(np.maximum(eps**2 + (2 * v3_0 - eps**2) * np.exp(-lam * t), 0.0))
    w = np.minimum(1.0, lam * t[1:])  # the robustness' weight at t > 0
    e_margin = (env - err) / env
    return env, {**_check(t, e_margin), "robustness": ((e_margin[1:] + SLACK) / w).min()}


def oracle(setup, result) -> dict:
    """The theorem1 record's numbers, from the log's columns and the certificate's constants alone."""
    rec = result.theorem1
    col = result.column
    t = col("t")
    dt, ce = setup.timestep, setup.control_every
    assert len(t) == round(t[-1] / dt) + 1 and np.array_equal(t, np.arange(len(t)) * dt)  # every physics step
    eps, lam, v_inf = rec["epsilon_m"], rec["lambda_per_s"], rec["V3_limit"]
    err = np.hypot(col("x") - col("x_d"), col("y") - col("y_d"))
    v3 = col("V3")
    v3_0 = v3[0]
    env, error_bound = error_oracle(rec, t, err, v3_0)
    k = np.arange(0, len(t), ce)[1:]  # the control steps after t = 0, where the decay is judged
    bound = v_inf + (v3_0 - v_inf) * np.exp(-lam * t[k])
    d_margin = (bound - v3[k]) / bound
    printed = v3_0 * np.exp(-lam * t[k]) + v_inf
    above = v3[k] > v_inf
    decay = {**_check(t[k], d_margin), "robustness": ((d_margin + SLACK) / np.minimum(1.0, lam * t[k])).min(),
             "printed_15_margin_min": ((printed - v3[k]) / printed).min(),
             # None where V3 never rose above V_inf (or started under it): no rate to measure
             "lambda_measured_per_s": (-np.log((v3[k][above] - v_inf) / (v3_0 - v_inf)) / t[k][above]).min()
             if above.any() and v3_0 > v_inf else None}
    outside = t[err > eps]
    ends_inside = result.status == "ok" and err[-1] <= eps
    tte = (0.0 if not len(outside) else outside[-1] + dt) if ends_inside else None
    return {"V3_0": v3_0, "error_bound": error_bound, "decay": decay, "time_to_epsilon_s": tte, "envelope": env,
            "envelope_min": env.min(), "err": err, "envelope_ratio": math.sqrt(2 * v3_0) / err[0] if err[0] > 0 else None}


def same(rec, want, part) -> None:
    """The record's check ``part`` is the oracle's: a bool or None the same, an instant exactly, a number to RTOL."""
    for key, value in want[part].items():
        got = rec[part][key]
        if value is None or isinstance(value, bool):
            assert got is value, (part, key)
        elif key.startswith("t_"):
            assert got == value, (part, key)  # a logged instant, exactly
        else:
            assert_allclose(got, value, rtol=RTOL, err_msg=f"{part}.{key}")


def compare(setup, result) -> dict:
    rec, want = result.theorem1, oracle(setup, result)
    assert rec["V3_0"] == want["V3_0"]  # the log's V3 at t = 0 is the value the verdict took
    if want["envelope_ratio"] is None:  # a start on p_d: no ratio
        assert rec["envelope_ratio"] is None
    else:
        assert_allclose(rec["envelope_ratio"], want["envelope_ratio"], rtol=RTOL)
    for part in ("error_bound", "decay"):
        same(rec, want, part)
    assert rec["time_to_epsilon_s"] == want["time_to_epsilon_s"]
    # vacuous reads the envelope's minimum over the run
    assert rec["vacuous"] == bool(want["envelope_min"] >= setup.max_position_error)
    return want


@pytest.mark.physics
def test_a_run_that_settles_inside_epsilon_is_the_logs():
    setup, r = _run(*START, duration=10.0)
    want = compare(setup, r)
    assert r.status == "ok" and r.theorem1["holds"] is True
    # it starts outside epsilon and ends inside: time_to_epsilon is one step after its last step outside
    assert 5.0 < r.theorem1["time_to_epsilon_s"] < 7.0 and want["err"][0] > r.theorem1["epsilon_m"]
    i = round(r.theorem1["time_to_epsilon_s"] / setup.timestep)
    assert want["err"][i - 1] > r.theorem1["epsilon_m"] >= want["err"][i:].max()


@pytest.mark.physics
def test_a_run_that_breaks_the_error_bound_and_ends_outside_epsilon_is_the_logs():
    # 20 Hz: the held yaw loop drives ||e|| out of the envelope from t = 7.176 s (tests/test_theorem1.py)
    setup, r = _run(*START, "controller.rate=20.0", duration=10.0)
    want = compare(setup, r)
    assert r.status == "ok" and r.theorem1["error_bound"]["holds"] is False
    assert r.theorem1["error_bound"]["t_first_violation_s"] == want["error_bound"]["t_first_violation_s"] == 7.176
    assert r.theorem1["decay"]["holds"] is False and setup.control_every == 50
    assert want["err"][-1] > r.theorem1["epsilon_m"] and r.theorem1["time_to_epsilon_s"] is None


@pytest.mark.physics
def test_an_envelope_that_rises_has_its_minimum_at_the_start():
    # Started on the reference at its velocity: 2 V3(0) = 0.080 < epsilon^2 = 0.473, so the envelope rises from
    # 0.283 m to 0.447 m. A divergence limit of 0.3 m between the two leaves the certificate not vacuous; a
    # verdict that read the envelope's last value would call it vacuous.
    setup, r = _run("initial.position=[0.0, 0.0]", "initial.velocity=[0.2, 0.0]", "initial.angular_velocity=0.1",
                    "limits.max_position_error=0.3", duration=5.0)
    want = compare(setup, r)
    env = want["envelope"]
    assert env[0] < 0.3 < env[-1] and np.all(np.diff(env) > 0) and r.status == "ok"
    assert r.theorem1["vacuous"] is False


@pytest.mark.physics
def test_the_step_that_diverges_is_folded_into_the_error_bound():
    # The vehicle starts at rest 1.02 m from p_d, which moves away: ||e|| grows past a 1.03 m limit at 0.5 s
    # and the run stops there. That last step has the smallest margin; the verdict must have folded it.
    setup, r = _run("limits.max_position_error=1.03", duration=2.0)
    want = compare(setup, r)
    assert r.status == "diverged" and want["err"][-1] > 1.03 >= want["err"][:-1].max()
    assert r.theorem1["error_bound"]["t_margin_min_s"] == r.column("t")[-1]


STL_RUN = ("initial.position=[0.0, 0.5]", "initial.yaw=0.3")


@pytest.mark.physics
def test_every_stl_signal_and_a_requirement_on_each_is_the_logs():
    setup, r = _run(*STL_RUN, duration=2.0)
    known = setup.signals
    assert set(known) >= {"err", "e[0]", "e[1]", "u1", "u2[0]", "V3", "envelope", "yaw"}
    want = oracle(setup, r)
    col = r.column
    hand = {"err": want["err"], "envelope": want["envelope"], "e[0]": col("e_x"), "e[1]": col("e_y"),
            "u1": col("u1"), "u2[0]": col("u2_0"), "V3": col("V3"), "yaw": col("yaw")}
    actuators = [s for s in known if s.startswith("ctrl[")]
    assert len(actuators) == 2
    for s in known:
        if s.startswith("ctrl"):  # by index and by the MJCF's name, the same column
            hand[s] = col(known[s])
    assert set(hand) == set(known)
    # the body-frame error is R'(p - p_d), from the log's pose alone
    c, s_ = np.cos(col("yaw")), np.sin(col("yaw"))
    dx, dy = col("x") - col("x_d"), col("y") - col("y_d")
    assert_allclose(col("e_x"), c * dx + s_ * dy, rtol=0, atol=1e-14)  # R'(p - p_d) rounds to ulps of ~1 m
    assert_allclose(col("e_y"), -s_ * dx + c * dy, rtol=0, atol=1e-14)
    for name, column in known.items():
        got = requirements._series(r, r.theorem1, column)
        assert_allclose(got, hand[name], rtol=RTOL, atol=0, err_msg=name)
    # and through rtamt: always (s >= 0) is min s, always (s <= 0) is -max s
    names = {s: s.replace("[", "").replace("]", "") for s in hand}
    table = {**{f"lo_{n}": f"always ({s} >= 0)" for s, n in names.items()},
             **{f"hi_{n}": f"always ({s} <= 0)" for s, n in names.items()},
             "late_env": "always[1:2] (envelope >= 0)"}
    reqs = requirements.parse_table(table, known)
    got = summarize(r, setup.name, setup.vehicle.name, "mujoco", setup.duration, reqs, known)["requirements"]
    for s, n in names.items():
        assert_allclose(got[f"lo_{n}"], hand[s].min(), rtol=RTOL, err_msg=s)
        assert_allclose(got[f"hi_{n}"], -hand[s].max(), rtol=RTOL, err_msg=s)
    t = col("t")
    late = (t >= 1.0 - 1e-12) & (t <= 2.0 + 1e-12)
    assert_allclose(got["late_env"], want["envelope"][late].min(), rtol=RTOL)


@pytest.mark.physics
def test_the_damping_condition_is_judged_on_the_true_state_under_sensor_noise(tmp_path):
    # The AUV's D(v) = coef(|v|) I is MuJoCo's drag, linear plus quadratic: with a negative viscosity (-45 Pa s) its
    # linear part is negative and coef < 0 under 0.5 m/s, so Section 5's damping adds energy there (H2 fails). The
    # vehicle starts at 0.6 m/s and stays above 0.5 m/s: on the true state the condition holds at every control
    # step and the run is certified. 0.3 m/s of velocity noise takes the measured speed under 0.5 m/s (at
    # t = 0.070 s with seed 1): a damping judged on what the law measured would withdraw the certificate.
    for name in ("auv.xml", "auv_scene.xml"):
        shutil.copy(ROOT / "models" / name, tmp_path / name)
    mjcf = tmp_path / "auv.xml"
    assert mjcf.read_text().count('viscosity="0.0009"') == 1
    mjcf.write_text(mjcf.read_text().replace('viscosity="0.0009"', 'viscosity="-45"'))
    common = (f'vehicle="{tmp_path / "auv_scene.xml"}"', "duration=0.5", "initial.velocity=[0.6, 0.0, 0.0]",
              "initial.angular_velocity=[0.0, 0.3, 0.3]", "output.log_rate=200.0")
    for noise in ((), ("disturbance.sensor_noise.velocity=0.3", "disturbance.sensor_noise.seed=1")):
        setup = build("auv_setpoint", *common, *noise)
        r = runner.run(setup, runner.make_plant(setup, "mujoco"))
        speed = np.sqrt(r.column("u") ** 2 + r.column("v") ** 2 + r.column("w") ** 2)
        assert setup.control_every == 1 and r.status == "ok" and speed.min() > 0.55, noise  # every step logged
        assert r.theorem1["certified"] is True and r.theorem1["reason"] is None, noise
    # the same vehicle at rest is below 0.5 m/s from t = 0: no certificate, on the true state too
    setup = build("auv_setpoint", *common[:2], "output.log_rate=200.0")
    t1 = runner.run(setup, runner.make_plant(setup, "mujoco")).theorem1
    assert t1["certified"] is False and "at t = 0.000 s" in t1["reason"]


@pytest.mark.physics
def test_under_sensor_noise_the_error_bound_is_folded_on_the_true_error():
    # 0.05 m of position noise: the law's ||e|| is the measured one, the log's x and y the true state's. The error
    # bound is judged on the true ||e|| at every physics step, against the envelope of the true V3(0), which is the
    # noise-free run's (same start, the same state at t = 0): the log's V3 under noise is the measured one.
    noise = ("disturbance.sensor_noise.position=0.05", "disturbance.sensor_noise.seed=1")
    _, clean = _run(*START, duration=2.0)
    setup, r = _run(*START, *noise, duration=2.0)
    col, rec = r.column, r.theorem1
    v3_0 = clean.column("V3")[0]
    assert rec["V3_0"] == v3_0 != col("V3")[0] and r.status == "ok"  # the noise reached the law at t = 0
    t = col("t")
    assert np.array_equal(t, np.arange(len(t)) * setup.timestep)  # every physics step
    err = np.hypot(col("x") - col("x_d"), col("y") - col("y_d"))
    _, want = error_oracle(rec, t, err, v3_0)
    same(rec, {"error_bound": want}, "error_bound")
    assert r.max_position_error == pytest.approx(err.max(), rel=RTOL)


#: MuJoCo's ctrlrange of both fans (the shipped model's is -4.5 4.5), with actuator limits on, the control rate, the
#: divergence limit, and when V3 passes 10 V3(0) from the reference at its speed (V3(0) = 0.040): at 5 Hz at 0.4 s,
#: one fan at its lower limit only or at its upper one only; at 20 Hz at 0.6 s, neither, and V3 = 0.415 there, under
#: 1 (a threshold 10^V3(0) = 1.096 or 10 + V3(0) is passed later). The run then diverges, the only outcome that
#: carries the blow-up.
BLOWUPS = [("-4.5 1000", 5.0, 5.0, True, 0.4), ("-1000 4.5", 5.0, 5.0, True, 0.4),
           ("-1000 1000", 20.0, 0.3, False, 0.6)]


@pytest.mark.physics
@pytest.mark.parametrize("ctrlrange, rate, limit, saturated, when", BLOWUPS)
def test_a_divergence_records_the_first_control_step_v3_passed_ten_times_v3_0_as_the_log_has_it(
        tmp_path, ctrlrange, rate, limit, saturated, when):
    for name in ("hovercraft.xml", "hovercraft_scene.xml"):
        shutil.copy(ROOT / "models" / name, tmp_path / name)
    mjcf = tmp_path / "hovercraft.xml"
    assert mjcf.read_text().count('ctrlrange="-4.5 4.5"') == 1
    mjcf.write_text(mjcf.read_text().replace('ctrlrange="-4.5 4.5"', f'ctrlrange="{ctrlrange}"'))
    setup, r = _run(f'vehicle="{tmp_path / "hovercraft_scene.xml"}"', "physics.actuator_limits=true",
                    f"controller.rate={rate}", "initial.position=[0.0, 0.0]", "initial.velocity=[0.2, 0.0]",
                    "initial.angular_velocity=0.1", f"limits.max_position_error={limit}", duration=4.0)
    col = r.column
    t, v3, sigma = col("t"), col("V3"), col("sigma_min_B")
    assert np.array_equal(t, np.arange(len(t)) * setup.timestep)  # every physics step
    k = np.arange(0, len(t), setup.control_every)  # the control steps: V3 is judged there
    first = k[1:][v3[k[1:]] > 10.0 * v3[0]][0]
    lo, hi = (float(x) for x in ctrlrange.split())
    ctrl = np.array([col("ctrl_fan_s")[first], col("ctrl_fan_p")[first]])
    err = np.hypot(col("x") - col("x_d"), col("y") - col("y_d"))
    assert r.status == "diverged" and err[first] <= limit < err[-1] and t[first] == pytest.approx(when)
    b = r.outcome.blowup
    assert (b.t_s, b.v3, b.v3_0, b.det_b_ratio) == (t[first], v3[first], v3[0], sigma[first] / sigma[0])
    assert b.saturated is bool(((ctrl <= lo) | (ctrl >= hi)).any()) is saturated
    assert r.outcome.v3_0 == v3[0] and r.max_position_error == pytest.approx(err.max(), rel=RTOL)


# --- the verdict on exact sequences: what a run's log cannot show -----------------------------------------


class _Cert:
    epsilon, rate, v3_limit = 0.5, 0.2, 0.125


def test_the_envelopes_minimum_is_over_the_run_not_its_last_value():
    # 2 V3(0) = 0.04 < epsilon^2 = 0.25: the envelope rises from 0.2 m toward 0.5 m. Its minimum, 0.2, is under
    # a 0.3 m divergence limit: not vacuous, though its last value (0.497 m at 30 s) is over it.
    v = Verdict(_Cert, 0.1, "mujoco", 0.3)
    t = np.arange(301) * 0.1
    for tk in t:
        decay_update(v.state, float(tk), 0.02, 1.0)
        error_update(v.state, float(tk), 0.01)
    assert_allclose(v.state[theorem1.ENV_MIN], 0.2, rtol=1e-15)  # sqrt(0.25 - 0.21): an ulp from 0.2
    assert not v.record("ok", 0.01)["vacuous"]


@pytest.mark.parametrize("errs, want", [([0.9, 0.7, 0.4, 0.3], 0.2), ([0.4, 0.3, 0.2], 0.0),
                                        ([0.4, 0.7, 0.3, 0.6], None), ([0.9, 0.6, 0.3], 0.2)])
def test_time_to_epsilon_is_one_step_after_the_last_step_outside_and_none_for_a_run_ending_outside(errs, want):
    v = Verdict(_Cert, 0.1, "mujoco", 100.0)
    for k, e in enumerate(errs):
        decay_update(v.state, 0.1 * k, 2.0, 1.0)
        error_update(v.state, 0.1 * k, e)
    got = v.record("ok", errs[0])["time_to_epsilon_s"]
    assert got == (None if want is None else pytest.approx(want, abs=1e-15))  # 0.1 k + 0.1 in floats
    assert v.record("diverged", errs[0])["time_to_epsilon_s"] is None
