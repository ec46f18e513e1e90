"""The Section 3 identities, checked by finite differences along simulated trajectories.

States are sampled from a MuJoCo run of the paper's Example 1. From each, the
vehicle model is integrated forward and backward by h with the law's input
held, and central differences are compared with the paper's formulas, which
the test writes out itself from Section 3 (not from the law's internals).
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.control.gains import Gains, synthesize
from mjtrack.control.law import AguiarHespanha
from mjtrack.geometry import skew
from mjtrack.plants.base import PlanarLayout, layout_for
from mjtrack.plants.ode import OdePlant

from conftest import build, simulate

H = 1e-4  # central-difference step: truncation ~h^2 |x'''| / 6, about 1e-9 of the signals here


#: (scenario, overrides, sample times): the paper's Example 1, and the AUV with roll unactuated,
#: Section 5's form of h and the z2 weight, sampled through its transient and at steady state.
CASES = {
    "hovercraft": ("hovercraft_unicycle", ("duration=12", "output.log_rate=10"), (0.5, 2.0, 4.0, 7.0, 11.0)),
    "auv": ("auv_helix", ("duration=30", "output.log_rate=10"), (0.5, 2.0, 5.0, 12.0, 29.0)),
}


def _sample(name):
    scenario_name, overrides, times = CASES[name]
    setup = build(scenario_name, *overrides)
    result = simulate(scenario_name, *overrides)
    layout = layout_for(setup.vehicle.model.dim)
    dim = setup.vehicle.model.dim
    nq = sum(c.startswith("qpos_") for c in result.columns)
    rows = [i for i, t in enumerate(result.column("t")) if round(t, 9) in times]
    states = []
    for i in rows:
        qpos = np.array([result.column(f"qpos_{j}")[i] for j in range(nq)])
        v = np.array([result.column(c)[i] for c in ("u", "v", "w")[:dim]])
        w = np.array([result.column(c)[i] for c in (("r",) if dim == 2 else ("p", "q", "r"))])
        R = layout.from_generalized(0.0, qpos, np.zeros(6)).R
        states.append((result.column("t")[i], qpos, np.concatenate((R @ v, w))))
    assert len(states) == len(times)
    return setup, states


@pytest.fixture(scope="module", params=list(CASES))
def trajectory(request):
    return _sample(request.param)


@pytest.fixture(scope="module")
def hover_trajectory():
    return _sample("hovercraft")


def _neighbours(setup, law, t, qpos, qvel, du=None):
    """The law's output at (t, x), and the model states at t - h and t + h with that input held.

    ``du(out)``, if given, is added to the input before it is held.
    """
    layout = layout_for(setup.vehicle.model.dim)
    st = layout.from_generalized(t, qpos, qvel)
    out = law(setup.reference(t), st.p, st.R, st.v, st.w)
    u = out.u if du is None else out.u + du(out)
    ctrl = setup.vehicle.model.actuators.commands(u)
    around = []
    for step in (-H, H):
        plant = OdePlant(setup.vehicle.model, layout, step, rtol=1e-13, atol=1e-15)
        plant.reset(qpos, qvel)
        plant.step(ctrl)
        s = plant.state()
        s.t = t + step
        around.append(s)
    return st, out, around


def _z1(setup, s):
    g, M = setup.gains, setup.vehicle.model.M
    ref = setup.reference(s.t)
    return s.v - s.R.T @ ref[1] + g.ke * np.linalg.solve(M, s.R.T @ (s.p - ref[0]))


def test_z1_dynamics_match_finite_differences_and_need_pd_ddot(trajectory):
    # Step 3: M z1' = S(M z1) w + Gamma w + g1 u1 + h, with h built from p_d'' (paper-notes N1).
    setup, states = trajectory
    veh, g = setup.vehicle.model, setup.gains
    M, Minv = veh.M, np.linalg.inv(veh.M)
    for t, qpos, qvel in states:
        st, out, (lo, hi) = _neighbours(setup, setup.law, t, qpos, qvel)
        lhs = M @ (_z1(setup, hi) - _z1(setup, lo)) / (2 * H)
        ref = setup.reference(t)
        a = st.R.T @ ref[1]
        e = st.R.T @ (st.p - ref[0])
        z1 = _z1(setup, st)
        Gamma = skew(M @ a) - M @ skew(a) + veh.f_v2(st.v, st.R)
        common = skew(M @ z1) @ st.w + Gamma @ st.w + veh.g1 * out.u1 + veh.f_v1(st.v, st.R) + g.ke * z1 \
            - g.ke**2 * Minv @ e
        derived = common - M @ st.R.T @ ref[2]
        printed = common - M @ st.R.T @ ref[1]
        scale = np.linalg.norm(lhs)
        # FD truncation and integration error are ~1e-9 of |M z1'|; 1e-6 leaves margin.
        assert np.linalg.norm(lhs - derived) < 1e-6 * scale
        # The printed p_d' is wrong by M R'(p_d'' - p_d'), which is of the order of |M z1'| itself.
        assert np.linalg.norm(lhs - printed) > 1e-2 * scale


def test_V3_derivative_is_eq_11(trajectory):
    setup, states = trajectory
    law = setup.law
    for t, qpos, qvel in states:
        st, out, (lo, hi) = _neighbours(setup, law, t, qpos, qvel)
        V = [law(setup.reference(s.t), s.p, s.R, s.v, s.w).V3 for s in (lo, hi)]
        fd = (V[1] - V[0]) / (2 * H)
        # FD truncation is ~1e-9 relative here; 1e-6 relative (or 1e-9 absolute near V3' = 0).
        assert abs(fd - out.V3_dot) < 1e-6 * abs(out.V3_dot) + 1e-9, (t, fd, out.V3_dot)


def test_V3_identity_holds_for_any_z2_weight(hover_trajectory):
    setup, states = hover_trajectory
    g = setup.gains
    law = AguiarHespanha(setup.vehicle.model, Gains(g.ke, g.K_phi, g.K_z2, g.delta, z2_weight=7.5))
    for t, qpos, qvel in states[:3]:
        st, out, (lo, hi) = _neighbours(setup, law, t, qpos, qvel)
        V = [law(setup.reference(s.t), s.p, s.R, s.v, s.w).V3 for s in (lo, hi)]
        fd = (V[1] - V[0]) / (2 * H)
        assert abs(fd - out.V3_dot) < 1e-6 * abs(out.V3_dot) + 1e-9


def test_printed_sign_of_delta_in_B_breaks_eq_7(hover_trajectory):
    # Section 5.1 prints B = [[1, -m d2], [0, m d1]]; the derivation gives [[1, m d2], [0, -m d1]].
    setup, states = hover_trajectory
    printed = AguiarHespanha(setup.vehicle.model, setup.gains).reproduce_printed_b_sign()
    m, d = setup.vehicle.model.params["m"], setup.gains.delta
    st0 = PlanarLayout.from_generalized(*states[0])
    out0 = setup.law(setup.reference(states[0][0]), st0.p, st0.R, st0.v, st0.w)
    assert_allclose(out0.B, [[1.0, m * d[1]], [0.0, -m * d[0]]], atol=1e-15)
    worst = 0.0
    for t, qpos, qvel in states:
        st, out, (lo, hi) = _neighbours(setup, printed, t, qpos, qvel)
        V = [printed(setup.reference(s.t), s.p, s.R, s.v, s.w).V3 for s in (lo, hi)]
        fd = (V[1] - V[0]) / (2 * H)
        worst = max(worst, abs(fd - out.V3_dot) / abs(out.V3_dot))
    assert worst > 0.1  # tens of percent off, against < 1e-6 with the derived sign


def test_section_5_1_u2_is_a_valid_variant_with_extra_damping(hover_trajectory):
    # Section 5.1 prints u2 = -Bb'M phi + d_w alpha_2 + J alpha_2' - k_z2 z2, i.e. (10) with
    # d_w alpha_2 in place of -f_w = d_w w; since w = alpha_2 + z2 that removes d_w z2 from u2, and
    # its printed V3' = (11) - d_w z2^2 follows (paper-notes N4).
    setup, states = hover_trajectory
    d_w = setup.vehicle.model.params["d_w"]
    distinguished = 0
    for t, qpos, qvel in states:
        st, out, (lo, hi) = _neighbours(setup, setup.law, t, qpos, qvel, du=lambda o: np.r_[0.0, -d_w * o.z2])
        V = [setup.law(setup.reference(s.t), s.p, s.R, s.v, s.w).V3 for s in (lo, hi)]
        fd = (V[1] - V[0]) / (2 * H)
        printed = out.V3_dot - d_w * out.z2[0] ** 2
        assert abs(fd - printed) < 1e-6 * abs(printed) + 1e-9
        if abs(out.z2[0]) > 1e-2:  # where z2 is not small, the variant is distinguishable from (11)
            assert abs(fd - out.V3_dot) > 1e-4 * abs(printed)
            distinguished += 1
    assert distinguished >= 1


def test_alpha_dot_matches_a_central_difference_along_the_flow(trajectory):
    setup, states = trajectory
    law = setup.law
    for t, qpos, qvel in states:
        st, out, (lo, hi) = _neighbours(setup, law, t, qpos, qvel)
        a = [law.alpha(setup.reference(s.t), s.p, s.R, s.v, s.w) for s in (lo, hi)]
        fd = (a[1] - a[0]) / (2 * H)
        assert_allclose(out.alpha_dot, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


def test_u1_is_alpha_1_and_z2_is_w_minus_alpha_w(hover_trajectory):
    setup, states = hover_trajectory
    st = PlanarLayout.from_generalized(*states[2])
    out = setup.law(setup.reference(states[2][0]), st.p, st.R, st.v, st.w)
    assert out.u1 == out.alpha[0]  # (8)
    assert_allclose(out.z2, st.w - out.alpha[1:], atol=0)


def test_synthesized_gains_certify_eq_14():
    # Proof of Theorem 1(ii): with these gains, (11) <= -lambda V3 + |delta|^2 / (2 gamma) for every state.
    M, Ja = 5.5 * np.eye(2), np.array([[0.047]])
    delta, eps, lam, c = np.array([-0.05, 0.02]), 0.05, 0.4, 3.0
    g = synthesize(eps, lam, delta, M, Ja, z2_weight=c)
    gamma = np.linalg.norm(delta) ** 2 / (eps**2 * lam)
    assert np.linalg.eigvalsh(g.ke * np.linalg.inv(M) - gamma / 2 * np.eye(2)).min() >= lam / 2 - 1e-12
    law = AguiarHespanha(setup_vehicle(M[0, 0], Ja[0, 0]), g)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        e, phi, z2 = rng.normal(size=2) * rng.uniform(0, 3), rng.normal(size=2), rng.normal(size=1)
        V3, V3_dot = law.V3(e, phi, z2), law.V3_dot(e, phi, z2)
        assert V3_dot <= -lam * V3 + np.linalg.norm(delta) ** 2 / (2 * gamma) + 1e-12
    # The limit ball radius |delta| / sqrt(lambda gamma) is the requested epsilon.
    assert_allclose(np.linalg.norm(delta) / np.sqrt(lam * gamma), eps)


def setup_vehicle(m, J):
    from mjtrack.vehicles.base import ActuatorMap
    from mjtrack.vehicles.hovercraft import Hovercraft

    return Hovercraft(m, J, 4.5, 0.41, ActuatorMap(np.array([[1.0, 1.0], [0.123, -0.123]]), ("s", "p")))


def test_compiled_law_matches_the_same_source_run_as_python(hover_trajectory):
    # One source, two executions: numba's compiled kernel and the interpreter (MJTRACK_NO_JIT=1).
    import json
    import os
    import subprocess
    import sys

    setup, states = hover_trajectory
    t, qpos, qvel = states[1]
    st = PlanarLayout.from_generalized(t, qpos, qvel)
    compiled = setup.law(setup.reference(t), st.p, st.R, st.v, st.w)
    code = (
        "import json, sys, numpy as np\n"
        "sys.path.insert(0, 'tests')\n"
        "from conftest import build\n"
        "from mjtrack.plants.base import PlanarLayout\n"
        f"s = build('hovercraft_unicycle')\n"
        f"st = PlanarLayout.from_generalized({t!r}, np.array({qpos.tolist()!r}), np.array({qvel.tolist()!r}))\n"
        f"out = s.law(s.reference({t!r}), st.p, st.R, st.v, st.w)\n"
        "print(json.dumps([out.u.tolist(), out.alpha_dot.tolist()]))\n"
    )
    env = {**os.environ, "MJTRACK_NO_JIT": "1"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          cwd=str(__import__("conftest").ROOT), check=True)
    u, alpha_dot = json.loads(proc.stdout)
    # Same arithmetic in a possibly different order: agreement to round-off, not bit for bit.
    assert_allclose(u, compiled.u, rtol=1e-12)
    assert_allclose(alpha_dot, compiled.alpha_dot, rtol=1e-10)
