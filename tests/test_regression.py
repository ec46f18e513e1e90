"""Closed-loop regressions on MuJoCo: the paper's Example 1 and the shipped hovercraft cases."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.sim import runner
from mjtrack.verdict.analysis import planar_relative_equilibrium

from conftest import build, position_error, simulate, summary_of
from test_docs import check_results_row

pytestmark = pytest.mark.physics


def _window(result, start):
    return result.column("t") >= start


def _equilibrium(name, *overrides, turn_rate=0.1):
    setup = build(name, *overrides)
    p = setup.vehicle.model.params
    eq = planar_relative_equilibrium(setup.gains, p["m"], turn_rate, p["d_v"], p["d_w"], p["J"])
    by_model = planar_relative_equilibrium(setup.gains, setup.vehicle.model, turn_rate)
    assert_allclose(by_model["e"], eq["e"], rtol=1e-15)  # the model's own numbers, the same solve
    return eq


@pytest.fixture(scope="module")
def section3_case():
    """Section 3's general law on Example 1, for its full 150 s."""
    return simulate("hovercraft_unicycle_section3")


def _transient_bound(eq, t, c0=3.0):
    # Linearized at the equilibrium the slowest error mode decays at eq["slowest_rate"]; a start c0 <= 3 m
    # away (the run starts 1.02 m off, with heading and velocity errors) leaves c0 exp(-rate t); RK4's own
    # error is ~1e-11 m. A factor 10 covers the nonlinear part of the transient.
    return 10.0 * c0 * np.exp(-eq["slowest_rate"] * t) + 1e-9


@pytest.mark.parametrize("form, expected", [("section5", 0.3431), ("section3", 0.1719)])
def test_each_form_settles_on_its_predicted_relative_equilibrium(paper_case, section3_case, form, expected):
    # paper-notes N6 and H2: Section 5.1's printed law (the paper's case) keeps -D_v phi and -d_w z2 as
    # damping and settles twice as far off as Section 3's general law, which cancels them.
    result = paper_case if form == "section5" else section3_case
    eq = _equilibrium("hovercraft_unicycle", f"controller.h_form=\"{form}\"")
    final = np.array([result.column("e_x")[-1], result.column("e_y")[-1]])
    tol = _transient_bound(eq, 150.0)
    assert tol < 1e-3  # sharp enough to tell the forms (0.17 m apart) apart by two orders of magnitude
    assert_allclose(final, eq["e"], atol=tol)
    assert abs(np.linalg.norm(eq["e"]) - expected) < 5e-5  # the numbers in README and paper-notes
    late = _window(result, 100.0)  # once converged it stays: within 1 mm over the last third
    assert np.abs(position_error(result)[late] - np.linalg.norm(eq["e"])).max() < 1e-3
    assert result.status == "ok"
    name = "hovercraft_unicycle" if form == "section5" else "hovercraft_unicycle_section3"
    assert not check_results_row(name, summary_of(name, result))  # the README's row (tests/test_docs.py)


@pytest.mark.parametrize("form, surge", [("section5", 0.177), ("section3", 0.207)])
def test_paper_case_drives_forward(paper_case, section3_case, form, surge):
    # With the derived sign of delta in B the hovercraft leads with its nose (u > 0); the printed
    # sign makes it back along the circle (next test). The steady surge is the equilibrium's: the
    # reference speed 0.2 m/s at the vehicle's radius, plus phi + delta; measured 0.1772 and 0.2071.
    result = paper_case if form == "section5" else section3_case
    late = _window(result, 135.0)
    assert abs(result.column("u")[late].mean() - surge) < 1e-3


def test_printed_sign_of_delta_in_B_drives_in_reverse():
    setup = build("hovercraft_unicycle", "duration=60")
    setup.law.reproduce_printed_b_sign()  # B = [[1, -m d2], [0, m d1]] as printed in Section 5.1
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    late = _window(result, 45.0)
    assert result.column("u")[late].mean() < -0.18  # it still converges, but drives backwards


def test_final_error_falls_as_ke_rises(section3_case):
    # Theorem 1(ii): the neighbourhood shrinks as k_e rises, and each run lands on its own
    # predicted equilibrium. (Not as 1/k_e here: with K_phi and K_z2 fixed the phi-z2 coupling
    # also sets the offset, paper-notes N6.) Section 3's form, as in the paper-notes table.
    finals, predicted = [position_error(section3_case)[-1]], []
    for ke in (0.4, 0.8, 1.6):
        predicted.append(_equilibrium("hovercraft_unicycle_section3", f"controller.ke={ke}"))
    for ke in (0.8, 1.6):
        finals.append(position_error(simulate("hovercraft_unicycle_section3", f"controller.ke={ke}",
                                              "duration=90"))[-1])
    tols = [_transient_bound(eq, t) for eq, t in zip(predicted, (150.0, 90.0, 90.0))]
    assert max(tols) < 1e-3
    for f, eq, tol in zip(finals, predicted, tols):
        assert abs(f - np.linalg.norm(eq["e"])) < tol
    norms = [np.linalg.norm(eq["e"]) for eq in predicted]
    assert norms[0] > norms[1] > norms[2]


def test_tuned_case_meets_its_synthesized_epsilon():
    result = simulate("hovercraft_unicycle_tuned", "duration=60")
    err = position_error(result)
    # Synthesized for epsilon = 0.02 m, lambda = 0.5 /s: after 60 s the bound e^{-lambda t} c0 + eps
    # is eps to within 1e-13, so |e| must be inside 0.02 m, and it lands on its own equilibrium.
    eq = _equilibrium("hovercraft_unicycle_tuned")
    assert err[-1] < 0.02
    assert err[_window(result, 40.0)].max() < 0.02
    assert abs(err[-1] - np.linalg.norm(eq["e"])) < _transient_bound(eq, 60.0)


def test_setpoint_is_regulated_to_its_predicted_offset():
    # Regulation is the relative equilibrium with turn rate 0 (Remark 1): |e| = 0.014667 m here.
    result = simulate("hovercraft_setpoint", "duration=150")
    eq = _equilibrium("hovercraft_setpoint", turn_rate=0.0)
    err = position_error(result)
    assert err[0] > 1.5  # it started 2 m away
    assert abs(err[-1] - np.linalg.norm(eq["e"])) < _transient_bound(eq, 150.0)


def test_figure8_on_mujoco_matches_the_continuous_time_loop():
    # No closed form on a figure eight; the independent prediction is the same law closed in continuous
    # time (--plant continuous, no zero-order hold, LSODA). A 1 ms hold shifts the path by O(dt) times
    # the error rates (~0.1 m/s): 1e-3 m bounds it with margin (observed 1.4e-4 m).
    a = simulate("hovercraft_figure8", "duration=80")
    b = simulate("hovercraft_figure8", "duration=80", plant="continuous")
    ea, eb = position_error(a), position_error(b)
    assert np.abs(ea - eb).max() < 1e-3
    assert ea[_window(a, 60.0)].max() < 0.25  # and it tracks: ~0.197 m against a 2 m x 1 m figure


def test_runs_are_bit_identical():
    a = simulate("hovercraft_unicycle", "duration=3")
    b = simulate("hovercraft_unicycle", "duration=3")
    assert np.array_equal(a.log, b.log)
    assert (a.status, a.steps, a.max_position_error, a.max_abs_u1, a.max_abs_u2) == \
        (b.status, b.steps, b.max_position_error, b.max_abs_u1, b.max_abs_u2)


def test_divergence_stops_the_run_with_a_message():
    result = simulate("hovercraft_unicycle", "limits.max_position_error=0.5", "duration=20")
    assert result.status == "diverged"
    assert "max_position_error" in result.message
    assert result.column("t")[-1] < 1.0  # it started 1.02 m away: stopped at once, not at the end
    assert len(result.log) >= 1


def test_saturated_fans_reach_the_same_equilibrium(paper_case):
    # With the MJCF's +-4.5 N per fan, |u2| <= 2 * 4.5 * 0.123 = 1.107 N m: the unsaturated paper case peaks
    # above 2 N m, so the yaw torque saturates in the transient. Theorem 1 assumes no saturation, but here the
    # loop recovers and lands on the same relative equilibrium (the limits are inactive at steady state).
    result = simulate("hovercraft_unicycle_saturated")
    assert not check_results_row("hovercraft_unicycle_saturated", summary_of("hovercraft_unicycle_saturated", result))
    assert_allclose(result.max_abs_u2, 2 * 4.5 * 0.123, rtol=1e-9)
    assert paper_case.max_abs_u2 > 2.0
    eq = _equilibrium("hovercraft_unicycle_saturated")
    assert abs(position_error(result)[-1] - np.linalg.norm(eq["e"])) < _transient_bound(eq, 150.0)
