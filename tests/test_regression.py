"""Closed-loop regressions on MuJoCo: the paper's Example 1 and the shipped hovercraft cases."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import runner
from mjtrack.analysis import planar_relative_equilibrium

from conftest import build, position_error, simulate

pytestmark = pytest.mark.physics


def _window(result, start):
    return result.column("t") >= start


def test_paper_case_settles_on_the_predicted_relative_equilibrium(paper_case):
    setup = build("hovercraft_unicycle")
    eq = planar_relative_equilibrium(setup.gains, setup.vehicle.model.params["m"], turn_rate=0.1)
    final = np.array([paper_case.column("e_x")[-1], paper_case.column("e_y")[-1]])
    # Linearized at the equilibrium, the slowest error mode decays at 0.079 /s, so after 150 s the
    # transient is ~7e-6 c0 with c0 a few metres (observed 2.2e-5 m; at 400 s it is 1e-12 m).
    # 1e-4 m bounds that transient; RK4's own error is ~1e-11 m.
    assert_allclose(final, eq["e"], atol=1e-4)
    assert 0.17 < np.linalg.norm(eq["e"]) < 0.175  # the neighbourhood Theorem 1 promises, in numbers
    # Once converged it stays: over the last third, |e| never leaves 1 mm of the equilibrium.
    late = _window(paper_case, 100.0)
    assert np.abs(position_error(paper_case)[late] - np.linalg.norm(eq["e"])).max() < 1e-3
    assert paper_case.status == "ok"


def test_paper_case_drives_forward(paper_case):
    # With the derived sign of delta in B the hovercraft leads with its nose (u > 0); the printed
    # sign makes it back along the circle (next test). On a 2 m circle at 0.1 rad/s the speed
    # is about 0.2 m/s.
    late = _window(paper_case, 135.0)
    assert 0.18 < paper_case.column("u")[late].mean() < 0.23


def test_printed_sign_of_delta_in_B_drives_in_reverse():
    setup = build("hovercraft_unicycle", "duration=60")
    setup.law.reproduce_printed_b_sign()  # B = [[1, -m d2], [0, m d1]] as printed in Section 5.1
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    late = _window(result, 45.0)
    assert result.column("u")[late].mean() < -0.18  # it still converges, but drives backwards


def test_final_error_falls_as_ke_rises(paper_case):
    # Theorem 1(ii): the neighbourhood shrinks as k_e rises, and each run lands on its own
    # predicted equilibrium. (Not as 1/k_e here: with K_phi and K_z2 fixed the phi-z2 coupling
    # also sets the offset, paper-notes N7.)
    m = build("hovercraft_unicycle").vehicle.model.params["m"]
    finals, predicted = [position_error(paper_case)[-1]], []
    for ke in (0.4, 0.8, 1.6):
        g = build("hovercraft_unicycle", f"controller.ke={ke}").gains
        predicted.append(np.linalg.norm(planar_relative_equilibrium(g, m, 0.1)["e"]))
    for ke in (0.8, 1.6):
        # Faster slow modes (about k_e / m) make 90 s enough for the same 1e-4 m bound.
        finals.append(position_error(simulate("hovercraft_unicycle", f"controller.ke={ke}", "duration=90"))[-1])
    assert_allclose(finals, predicted, atol=1e-4)
    assert predicted[0] > predicted[1] > predicted[2]


def test_tuned_case_meets_its_synthesized_epsilon():
    result = simulate("hovercraft_unicycle_tuned", "duration=60")
    err = position_error(result)
    # Synthesized for epsilon = 0.02 m, lambda = 0.5 /s: after 60 s the bound e^{-lambda t} c0 + eps
    # is eps to within 1e-13, so |e| must be inside 0.02 m; it is ~0.0075 m (the bound is conservative).
    assert err[-1] < 0.02
    assert err[_window(result, 40.0)].max() < 0.02


def test_setpoint_is_regulated():
    result = simulate("hovercraft_setpoint")
    err = position_error(result)
    # |delta| = 0.01 m/s with k_e = 1: the regulation offset is of order m |delta| / k_e = 0.055 m;
    # it settles at ~0.016 m. 0.03 m flags a real regression, not noise (the run is deterministic).
    assert err[-1] < 0.03
    assert err[0] > 1.5  # it started 2 m away


def test_figure8_is_tracked():
    result = simulate("hovercraft_figure8", "duration=80")
    err = position_error(result)
    assert err[_window(result, 60.0)].max() < 0.3  # steady error ~0.17 m, against a 2 m x 1 m figure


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
    # With the MJCF's +-4.5 N per fan, |u2| <= 2 * 4.5 * 0.123 = 1.107 N m: the unsaturated paper case peaks at
    # 2.43 N m, so the yaw torque saturates in the transient. Theorem 1 assumes no saturation, but here the
    # loop recovers and lands on the same relative equilibrium (the limits are inactive at steady state).
    result = simulate("hovercraft_unicycle_saturated")
    assert_allclose(result.max_abs_u2, 2 * 4.5 * 0.123, rtol=1e-9)
    assert paper_case.max_abs_u2 > 2.0
    assert abs(position_error(result)[-1] - position_error(paper_case)[-1]) < 1e-4
