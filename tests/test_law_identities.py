"""The Section 3 identities, checked by finite differences along simulated trajectories.

States are sampled from MuJoCo runs of the paper's Example 1 (both forms of h and u2)
and of the AUV helix (both forms). From each, the vehicle model is integrated forward
and backward by h with the law's input held, and central differences are compared with
the paper's formulas, which the test writes out itself from Sections 3 and 5 (not from
the law's internals): e, z1, phi, V3 (9), V3' (11), and each form's extra damping.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.sim import runner
from mjtrack.control.gains import Gains, synthesize
from mjtrack.control.law import AguiarHespanha
from mjtrack.support.geometry import skew
from mjtrack.plants.base import PlanarLayout, layout_for
from mjtrack.plants.ode import OdePlant

from conftest import build, simulate

#: (scenario, overrides, sample times, h): the paper's Example 1 in Section 5.1's form (as printed) and
#: in Section 3's, the AUV with roll unactuated and the z2 weight, the quadrotor (the wide B and
#: the phi weight) and the ship (Gamma != 0), in both forms, sampled through
#: the transient and at steady state. h is the step of a five-point central difference (truncation
#: ~h^4 |x^(5)| / 30): 1e-4 for the hovercraft; the AUV's larger signals (u1 ~ 1e3 N, so integration
#: round-off / h grows as h shrinks) want 1e-3, where the truncation is still ~1e-10 relative.
_T = (0.5, 2.0, 4.0, 7.0, 11.0)
_TA = (0.5, 2.0, 5.0, 12.0, 29.0)
CASES = {
    "hovercraft-s5": ("hovercraft_unicycle", ("duration=12", "output.log_rate=10"), _T, 1e-4),
    "hovercraft-s3": ("hovercraft_unicycle_section3", ("duration=12", "output.log_rate=10"), _T, 1e-4),
    "auv-s5": ("auv_helix", ("duration=30", "output.log_rate=10"), _TA, 1e-3),
    "auv-s3": ("auv_helix", ("duration=30", "output.log_rate=10", 'controller.h_form="section3"'), _TA, 1e-3),
    # The wide B (3 x 4, minimum-norm alpha), the phi weight b and all three angular axes actuated.
    "quadrotor-s3": ("quadrotor_figure8", ("duration=12", "output.log_rate=10"), _T, 1e-4),
    "quadrotor-s5": ("quadrotor_figure8", ("duration=12", "output.log_rate=10", 'controller.h_form="section5"'), _T,
                     1e-4),
    # Gamma != 0 (M = diag(m11, m22)) on a real vehicle, with quadratic damping in Section 5's D(v).
    "ship-s3": ("ship_circle", ("duration=12", "output.log_rate=10"), _T, 1e-4),
    "ship-s5": ("ship_circle", ("duration=12", "output.log_rate=10", 'controller.h_form="section5"'), _T, 1e-4),
}


def _sample(name):
    scenario_name, overrides, times, h = CASES[name]
    setup = build(scenario_name, *overrides)
    result = simulate(scenario_name, *overrides)
    assert result.status == "ok", result.message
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
    return setup, states, h


@pytest.fixture(scope="module", params=list(CASES))
def trajectory(request):
    return _sample(request.param)


@pytest.fixture(scope="module")
def hover_trajectory():
    return _sample("hovercraft-s3")


def _neighbours(setup, law, t, qpos, qvel, H):
    """The law's output at (t, x), and the model states at t -+ 2h and t -+ h with that input held."""
    layout = layout_for(setup.vehicle.model.dim)
    st = layout.from_generalized(t, qpos, qvel)
    out = law(setup.reference(t), st.p, st.R, st.v, st.w)
    ctrl = setup.vehicle.model.actuators.commands(out.u)
    around = []
    for step in (-2 * H, -H, H, 2 * H):
        plant = OdePlant(setup.vehicle.model, layout, step, rtol=1e-13, atol=1e-15)
        plant.reset(qpos, qvel)
        plant.step(ctrl)
        s = plant.state()
        s.t = t + step
        around.append(s)
    return st, out, around


def _ddt(f, around, H):
    """d/dt at t of f along the flow: the five-point central difference, truncation O(h^4)."""
    fm2, fm1, fp1, fp2 = (f(s) for s in around)
    return (8 * (fp1 - fm1) - (fp2 - fm2)) / (12 * H)


def _errors(gains, M, ref, s):
    """(e, z1, phi) of Steps 1-3, written out: e = R'(p - p_d), z1 = v - R'p_d' + k_e M^-1 e (6)."""
    e = s.R.T @ (s.p - ref[0])
    z1 = s.v - s.R.T @ ref[1] + gains.ke * np.linalg.solve(M, e)
    return e, z1, z1 - gains.delta


def _V3(setup, law, s):
    """(9) with the weights b, c: 1/2 e'e + b/2 phi' M^2 phi + c/2 z2' J_a z2, z2 = w_act - alpha_w."""
    veh, g = setup.vehicle.model, law.gains
    ref = setup.reference(s.t)
    e, _, phi = _errors(g, veh.M, ref, s)
    act = list(veh.actuated)
    z2 = s.w[act] - law.alpha(ref, s.p, s.R, s.v, s.w)[1:]
    Mphi = veh.M @ phi
    return 0.5 * (e @ e + g.phi_weight * Mphi @ Mphi + g.z2_weight * z2 @ veh.J[np.ix_(act, act)] @ z2)


def _V3_scale(setup, law, s):
    """(9) with each difference's operands added instead of subtracted: the size of V3's round-off.

    Near steady state phi = z1 - delta and z2 = w_a - alpha_w are small differences of O(1)
    terms, so V3 (0.55 on the AUV at 29 s) carries the round-off of terms 1e6 times larger.
    """
    veh, g = setup.vehicle.model, law.gains
    ref = setup.reference(s.t)
    e = s.R.T @ (s.p - ref[0])
    act = list(veh.actuated)
    z1_size = np.abs(s.v) + np.abs(s.R.T @ ref[1]) + g.ke * np.abs(np.linalg.solve(veh.M, e)) + np.abs(g.delta)
    z2_size = np.abs(s.w[act]) + np.abs(law.alpha(ref, s.p, s.R, s.v, s.w)[1:])
    Mphi = np.abs(veh.M) @ z1_size
    return 0.5 * (e @ e + g.phi_weight * Mphi @ Mphi + g.z2_weight * z2_size @ np.abs(veh.J[np.ix_(act, act)]) @ z2_size)


def _extra_damping(veh, g, phi, s, z2, form):
    """What each form adds to -V3' beyond (11): nothing in Section 3's; b phi' M D(v) phi + c z2' D_w z2 in
    Section 5's (-D(v) phi kept out of h, -D_w z2 out of u2), with D and D_w the vehicle model's own."""
    if form == "section3":
        return 0.0
    act = list(veh.actuated)
    Dw = veh.angular_damping(veh.prm, s.v, s.w)[np.ix_(act, act)]
    return g.phi_weight * phi @ veh.M @ veh.damping(veh.prm, s.v) @ phi + g.z2_weight * z2 @ Dw @ z2


def _V3_dot(setup, g, s, z2, form):
    """(11) with the weights b, c, written out: -k_e e'M^-1 e + e'delta - b phi'K_phi phi - c z2'K_z2 z2,
    less the form's extra damping."""
    veh = setup.vehicle.model
    e, _, phi = _errors(g, veh.M, setup.reference(s.t), s)
    eleven = -g.ke * e @ np.linalg.solve(veh.M, e) + e @ g.delta - g.phi_weight * phi @ g.K_phi @ phi \
        - g.z2_weight * z2 @ g.K_z2 @ z2
    return eleven - _extra_damping(veh, g, phi, s, z2, form)


def test_z1_dynamics_match_finite_differences_and_need_pd_ddot(trajectory):
    # Step 3: M z1' = S(M z1) w + Gamma w + g1 u1 + h, with h built from p_d'' (paper-notes N1).
    setup, states, H = trajectory
    veh, g = setup.vehicle.model, setup.gains
    M, Minv = veh.M, np.linalg.inv(veh.M)
    for t, qpos, qvel in states:
        st, out, around = _neighbours(setup, setup.law, t, qpos, qvel, H)
        lhs = M @ _ddt(lambda s: _errors(g, M, setup.reference(s.t), s)[1], around, H)
        ref = setup.reference(t)
        a = st.R.T @ ref[1]
        e, z1, _ = _errors(g, M, ref, st)
        Gamma = skew(M @ a) - M @ skew(a) + veh.f_v2(st.v, st.R)
        common = skew(M @ z1) @ st.w + Gamma @ st.w + veh.g1 * out.u1 + veh.f_v1(st.v, st.R) + g.ke * z1 \
            - g.ke**2 * Minv @ e
        derived = common - M @ st.R.T @ ref[2]
        printed = common - M @ st.R.T @ ref[1]
        scale = np.linalg.norm(lhs)
        # FD truncation and integration error are ~1e-9 of |M z1'|; 1e-6 leaves margin.
        assert np.linalg.norm(lhs - derived) < 1e-6 * scale, t
        # The printed p_d' is wrong by M R'(p_d'' - p_d'), which is of the order of |M z1'| itself.
        assert np.linalg.norm(lhs - printed) > 1e-2 * scale, t


def test_V3_derivative_is_eq_11_with_each_forms_damping(trajectory):
    setup, states, H = trajectory
    law, g = setup.law, setup.gains
    form = g.h_form
    other = "section3" if form == "section5" else "section5"
    distinguished = 0
    for t, qpos, qvel in states:
        st, out, around = _neighbours(setup, law, t, qpos, qvel, H)
        fd = _ddt(lambda s: _V3(setup, law, s), around, H)
        predicted = _V3_dot(setup, g, st, out.z2, form)
        # FD truncation is ~1e-9 relative here; 1e-6 relative (or 1e-9 absolute near V3' = 0).
        assert abs(fd - predicted) < 1e-6 * abs(predicted) + 1e-9, (t, fd, predicted)
        assert abs(_V3(setup, law, st) - out.V3) <= 1e-13 * _V3_scale(setup, law, st), t  # the log's V3 is (9)
        assert abs(out.V3_dot - predicted) <= 1e-9 * abs(predicted) + 1e-12, t  # and its V3' this formula
        wrong = _V3_dot(setup, g, st, out.z2, other)
        if abs(wrong - predicted) > 1e-4 * abs(predicted):  # where the forms' V3' differ, FD tells them apart
            distinguished += 1
            assert abs(fd - wrong) > 1e-5 * abs(predicted), t
    assert distinguished >= 3, "the two forms' V3' should differ along the trajectory"


@pytest.mark.parametrize("b, c", [(1.0, 7.5), (40.0, 1.0), (0.02, 300.0)])
def test_V3_identity_holds_for_any_weights(hover_trajectory, b, c):
    # N5, N11: J_a z2' = -(b/c) B_b' M phi - K_z2 z2, M phi' has -(1/b) M^-1 e, and (11) has
    # -b phi'K_phi phi - c z2'K_z2 z2, for every b, c > 0.
    setup, states, H = hover_trajectory
    g = setup.gains
    law = AguiarHespanha(setup.vehicle.model, Gains(g.ke, g.K_phi, g.K_z2, g.delta, z2_weight=c, phi_weight=b))
    for t, qpos, qvel in states[:3]:
        st, out, around = _neighbours(setup, law, t, qpos, qvel, H)
        fd = _ddt(lambda s: _V3(setup, law, s), around, H)
        predicted = _V3_dot(setup, law.gains, st, out.z2, "section3")
        assert abs(fd - predicted) < 1e-6 * abs(predicted) + 1e-9, t


def test_printed_sign_of_delta_in_B_breaks_eq_7(hover_trajectory):
    # Section 5.1 prints B = [[1, -m d2], [0, m d1]]; the derivation gives [[1, m d2], [0, -m d1]].
    setup, states, H = hover_trajectory
    printed = AguiarHespanha(setup.vehicle.model, setup.gains).reproduce_printed_b_sign()
    m, d = setup.vehicle.model.params["m"], setup.gains.delta
    st0 = PlanarLayout.from_generalized(*states[0])
    out0 = setup.law(setup.reference(states[0][0]), st0.p, st0.R, st0.v, st0.w)
    assert_allclose(out0.B, [[1.0, m * d[1]], [0.0, -m * d[0]]], atol=1e-15)
    worst = 0.0
    for t, qpos, qvel in states:
        st, out, around = _neighbours(setup, printed, t, qpos, qvel, H)
        fd = _ddt(lambda s: _V3(setup, printed, s), around, H)
        predicted = _V3_dot(setup, setup.gains, st, out.z2, "section3")
        worst = max(worst, abs(fd - predicted) / abs(predicted))
    assert worst > 0.1  # tens of percent off, against < 1e-6 with the derived sign


def test_alpha_dot_matches_a_central_difference_along_the_flow(trajectory):
    setup, states, H = trajectory
    law = setup.law
    for t, qpos, qvel in states:
        st, out, around = _neighbours(setup, law, t, qpos, qvel, H)
        fd = _ddt(lambda s: law.alpha(setup.reference(s.t), s.p, s.R, s.v, s.w), around, H)
        assert_allclose(out.alpha_dot, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max(), err_msg=f"t = {t}")


def test_alpha_dot_at_rest_matches_a_forward_difference_along_the_flow():
    # At v = 0 MuJoCo's drag has |v| A(v/|v|): a kink, so only the one-sided derivative exists, and
    # the law's complex step met MuJoCo's mjMINVAL floor there (issue 20: u1' 29 % low, the first
    # 5 ms of yaw torque 4 % low). The AUV in Section 5's form, started at rest as its scenario is.
    setup = build("auv_helix")
    veh, law, H = setup.vehicle.model, setup.law, 1e-4
    layout = layout_for(3)
    qpos, qvel = np.r_[15.0, 5.0, 0.0, 1.0, 0.0, 0.0, 0.0], np.zeros(6)
    st = layout.from_generalized(0.0, qpos, qvel)
    out = law(setup.reference(0.0), st.p, st.R, st.v, st.w)
    f = [law.alpha(setup.reference(0.0), st.p, st.R, st.v, st.w)]
    for k in (1, 2):
        plant = OdePlant(veh, layout, k * H, rtol=1e-13, atol=1e-15)
        plant.reset(qpos, qvel)
        plant.step(veh.actuators.commands(out.u))
        s = plant.state()
        f.append(law.alpha(setup.reference(k * H), s.p, s.R, s.v, s.w))
    fd = (-3 * f[0] + 4 * f[1] - f[2]) / (2 * H)  # truncation O(h^2): ~3e-9 of |fd| at h = 1e-4
    assert_allclose(out.alpha_dot, fd, rtol=0, atol=1e-7 * np.abs(fd).max())


def _random_state(rng, dim):
    if dim == 2:
        th = rng.uniform(-np.pi, np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        return rng.normal(size=2) * 3, R, rng.normal(size=2) * 0.3, rng.normal(size=1) * 0.3
    from scipy.spatial.transform import Rotation

    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    return rng.normal(size=3) * 10, R, np.array([1.2, 0.0, 0.0]) + rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.1


@pytest.mark.parametrize("case", list(CASES))
def test_u1_and_u2_are_the_printed_formulas_at_random_states(case):
    # (8) and (10) written out from Section 3, and for the hovercraft Section 5.1's printed h and u2,
    # against the compiled law at random states (alpha-dot is the law's: the test above checks it).
    scenario_name, overrides, _, _ = CASES[case]
    setup = build(scenario_name, *overrides)
    veh, g, law = setup.vehicle.model, setup.gains, setup.law
    M, Minv, J, b, c = veh.M, np.linalg.inv(veh.M), veh.J, g.phi_weight, g.z2_weight
    n, act = veh.dim, list(veh.actuated)
    unact = [i for i in range(veh.nw) if i not in act]
    rng = np.random.default_rng(11)
    for k in range(25):
        p, R, v, w = _random_state(rng, n)
        ref = setup.reference(rng.uniform(0, 100))
        out = law(ref, p, R, v, w)
        a = R.T @ ref[1]
        e = R.T @ (p - ref[0])
        z1 = v - a + g.ke * Minv @ e
        phi = z1 - g.delta
        Bw = skew(M @ g.delta) + skew(M @ a) - M @ skew(a) + veh.f_v2(v, R)  # S(M delta) + Gamma, every column
        h = veh.f_v1(v, R) - M @ R.T @ ref[2] + g.ke * z1 - g.ke**2 * Minv @ e + Bw[:, unact] @ w[unact]
        if g.h_form == "section5":
            if veh.name == "hovercraft":  # Section 5.1's printed h, literally (M = m I, D_v = d_v I)
                m, dv = veh.params["m"], veh.params["d_v"]
                h_printed = -dv * (g.delta + a - g.ke / m * e) - M @ R.T @ ref[2] + g.ke * z1 - g.ke**2 / m * e
                assert_allclose(h + dv * phi, h_printed, rtol=1e-12, atol=1e-12)
            h = h + veh.damping(veh.prm, v) @ phi
        B = np.column_stack((veh.g1, Bw[:, act]))
        rhs = -h - Minv @ e / b - Minv @ g.K_phi @ phi
        # Square B: the inverse; wide B (a quadrotor's 3 x 4): the minimum-norm B'(B B')^-1 (Section 3).
        alpha = np.linalg.solve(B, rhs) if B.shape[0] == B.shape[1] else B.T @ np.linalg.solve(B @ B.T, rhs)
        assert_allclose(out.u1, alpha[0], rtol=1e-9, err_msg=f"{case} u1, sample {k}")  # (8)
        z2 = w[act] - alpha[1:]
        Bb = B[:, 1:]
        drift = veh.f_w(v, w, R)
        if n == 3:
            drift = drift - np.cross(v, M @ v) - np.cross(w, J @ w)
        else:  # planar: the Munk moment -(v x M v)_z = (m11 - m22) u v, zero only when M = m I
            drift = drift - np.array([v[0] * (M @ v)[1] - v[1] * (M @ v)[0]])
        if g.h_form == "section5":
            z2w = np.zeros(veh.nw)
            z2w[act] = z2
            drift = drift + veh.angular_damping(veh.prm, v, w) @ z2w
        Ja = J[np.ix_(act, act)]
        # (10) solved for u2: J_a z2' = -(b/c) B_b' M phi - K_z2 z2 on the actuated axes.
        want = out.alpha_dot[1:] - np.linalg.solve(Ja, Bb.T @ M @ phi * (b / c) + g.K_z2 @ z2) \
            - np.linalg.solve(J, drift)[act]
        u2 = np.linalg.solve(np.linalg.solve(J, veh.G2)[act], want)
        assert_allclose(out.u2, u2, rtol=1e-9, atol=1e-9 * np.abs(u2).max(), err_msg=f"{case} u2, sample {k}")
        if veh.name == "hovercraft" and g.h_form == "section5":  # Section 5.1's printed u2, literally (c = 1)
            d_w, Jz, kz2 = veh.params["d_w"], veh.params["J"], g.K_z2[0, 0]
            printed = -Bb[:, 0] @ M @ phi + d_w * alpha[1] + Jz * out.alpha_dot[1] - kz2 * z2[0]
            assert_allclose(out.u2[0], printed, rtol=1e-9, atol=1e-12)


def test_synthesized_gains_certify_the_requested_ball():
    # Proof of Theorem 1(ii), checked by an independent bound: with (11) written out,
    # V3' + lambda V3 = -e'(k_e M^-1 - lambda/2 I) e + e'delta - phi'(K_phi - lambda/2 M^2) phi
    #                  - c z2'(K_z2 - lambda/2 J_a) z2,
    # whose maximum over all states is (1/4) delta'(k_e M^-1 - lambda/2 I)^-1 delta =: q when the last two
    # forms are >= 0. Then V3 -> q / lambda and |e|^2 / 2 <= V3, so the certified radius is sqrt(2 q / lambda).
    M, Ja = np.diag([5.5, 7.0]), np.array([[0.047]])
    delta, eps, lam, c = np.array([-0.05, 0.02]), 0.05, 0.4, 3.0
    g = synthesize(eps, lam, delta, M, Ja, z2_weight=c)
    Q = g.ke * np.linalg.inv(M) - lam / 2 * np.eye(2)
    assert np.linalg.eigvalsh(Q).min() > 0
    assert np.linalg.eigvalsh(g.K_phi - lam / 2 * M @ M).min() >= -1e-12
    assert np.linalg.eigvalsh(g.K_z2 - lam / 2 * Ja).min() >= -1e-12
    q = 0.25 * delta @ np.linalg.solve(Q, delta)
    assert np.sqrt(2 * q / lam) <= eps * (1 + 1e-12)
    # And the bound is attained in the e-direction: it is not vacuous.
    e_star = 0.5 * np.linalg.solve(Q, delta)
    assert_allclose(-e_star @ Q @ e_star + e_star @ delta, q)
    # Halving k_e breaks the certificate: the test can fail.
    Q_half = g.ke / 2 * np.linalg.inv(M) - lam / 2 * np.eye(2)
    assert np.linalg.eigvalsh(Q_half).min() <= 0 or np.sqrt(0.5 * delta @ np.linalg.solve(Q_half, delta) / lam) > eps


def test_wide_B_alpha_is_the_minimum_norm_solution():
    # Section 3 with more inputs than dimensions: alpha = B'(BB')^-1 (...). The quadrotor's three actuated
    # angular axes make B 3 x 4; compare with numpy's pseudo-inverse. (It was a synthetic AUV with G2 = I:
    # the law is now compiled for its forces module's DIMS, which fix the AUV's actuated axes at two.)
    setup = build("quadrotor_helix")
    veh = setup.vehicle.model
    g = setup.gains
    wide = AguiarHespanha(veh, Gains(g.ke, g.K_phi, np.eye(3) * g.K_z2[0, 0], g.delta, g.z2_weight, "section3"))
    rng = np.random.default_rng(3)
    for _ in range(10):
        p, R, v, w = _random_state(rng, 3)
        ref = setup.reference(rng.uniform(0, 100))
        out = wide(ref, p, R, v, w)
        assert out.B.shape == (3, 4)
        e = R.T @ (p - ref[0])
        a = R.T @ ref[1]
        Minv = np.linalg.inv(veh.M)
        z1 = v - a + g.ke * Minv @ e
        phi = z1 - g.delta
        h = veh.f_v1(v, R) - veh.M @ R.T @ ref[2] + g.ke * z1 - g.ke**2 * Minv @ e
        rhs = -h - Minv @ e - Minv @ g.K_phi @ phi
        assert_allclose(out.alpha, np.linalg.pinv(out.B) @ rhs, rtol=1e-9, atol=1e-12 * np.abs(out.alpha).max())
        # The rank pre-check is scale-free: |det(B B')| / max(1, max|B_ij|)^(2n) for a wide B.
        scale = max(1.0, np.abs(out.B).max())
        assert_allclose(out.info[wide.index("rank")], abs(np.linalg.det(out.B @ out.B.T)) / scale**6, rtol=1e-9)


def test_u2_must_not_drive_an_unactuated_axis():
    import copy

    from mjtrack.errors import ConfigError

    veh = copy.copy(build("auv_helix").vehicle.model)
    veh.G2 = np.array([[0.3, 0.0], [1.0, 0.0], [0.0, 1.0]])  # pitch torque leaks into roll
    with pytest.raises(ConfigError, match="unactuated axis"):
        AguiarHespanha(veh, build("auv_helix").gains)


@pytest.mark.parametrize("name, forces, message", [
    ("Zeppelin", "mjtrack.support.geometry", "zeppelin.*lacks forces_v"),
    # The law is compiled with its forces module's DIMS as constants: the hovercraft's model, (2, 1, 1), on
    # the AUV's forces, (3, 3, 2), would run a law that reads past its arrays.
    ("Skewed", "mjtrack.vehicles.auv", r"Skewed has \(n, n_w, n_a\) = \(2, 1, 1\).*mjtrack.vehicles.auv declares "
                                       r"DIMS = \(3, 3, 2\)")])
def test_a_vehicle_model_without_compiled_forces_that_fit_it_is_a_config_error(name, forces, message):
    from mjtrack.errors import ConfigError

    setup = build("hovercraft_unicycle")
    veh = setup.vehicle.model
    cls = type(name, (type(veh),), {"name": name.lower(), "forces_module": forces})
    bad = cls.__new__(cls)
    bad.__dict__.update(veh.__dict__)
    with pytest.raises(ConfigError, match=message):
        AguiarHespanha(bad, setup.gains)


def test_compiled_law_matches_the_same_source_run_as_python(hover_trajectory):

    # One source, two executions: numba's compiled kernel and the interpreter (MJTRACK_NO_JIT=1).
    import json
    import os
    import subprocess
    import sys

    setup, states, _ = hover_trajectory
    t, qpos, qvel = states[1]
    st = PlanarLayout.from_generalized(t, qpos, qvel)
    compiled = setup.law(setup.reference(t), st.p, st.R, st.v, st.w)
    code = (
        "import json, sys, numpy as np\n"
        "sys.path.insert(0, 'tests')\n"
        "from conftest import build\n"
        "from mjtrack.plants.base import PlanarLayout\n"
        f"s = build({setup.name!r})\n"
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


def test_V3_under_saturation_follows_the_applied_input():
    # paper-notes N8. With the fans' limits on, the applied u differs from the law's, and alpha-dot is taken
    # along the applied u1 (a fixed point of the clip map, mjtrack.sim.hotloop). Then, written out,
    #   V3' = (11) - extra damping + phi' M g1 (u1_applied - u1) + c z2' J_a (J^-1 G2 (u2_applied - u2))_a,
    # which is (11) itself wherever the fans are inside their limits. Along the saturated transient of
    # hovercraft_unicycle_saturated (both fans at +-4.5 N for t < 0.11 s).
    from mjtrack.support import specialise

    overrides = ("duration=3", "output.log_rate=1000")
    setup = build("hovercraft_unicycle_saturated", *overrides)
    result = simulate("hovercraft_unicycle_saturated", *overrides)
    veh, g, law = setup.vehicle.model, setup.gains, setup.law
    acts = veh.actuators
    lo, hi, clip = setup.command_limits()
    assert clip
    Ainv = acts.commands(np.eye(2))
    C, I = law.packed
    H = 1e-5
    saturated = 0
    for t in (0.02, 0.05, 0.08, 1.0, 2.5):
        i = int(np.argmin(np.abs(result.column("t") - t)))
        qpos = np.array([result.column(f"qpos_{j}")[i] for j in range(3)])
        st = PlanarLayout.from_generalized(t, qpos, np.zeros(3))
        v = np.array([result.column("u")[i], result.column("v")[i]])
        w = np.array([result.column("r")[i]])
        qvel = np.concatenate((st.R @ v, w))
        st = PlanarLayout.from_generalized(t, qpos, qvel)
        ref = setup.reference(t)
        ctrl = np.zeros(2)
        control_step = specialise.control_step(law.vehicle)
        applied, info = control_step(C, I, 0, acts.A, Ainv, lo, hi, True, ref, qpos, qvel, ctrl, np.zeros(2))
        commanded = law(ref, st.p, st.R, st.v, st.w, u1_flow=applied[0])  # the law at the same fixed point
        assert_allclose(info, commanded.info, rtol=1e-12, atol=1e-300)
        du = applied - commanded.u
        around = []
        for step in (-2 * H, -H, H, 2 * H):
            plant = OdePlant(veh, PlanarLayout, step, rtol=1e-13, atol=1e-15)
            plant.reset(qpos, qvel)
            plant.step(ctrl)
            s = plant.state()
            s.t = t + step
            around.append(s)
        fd = _ddt(lambda s: _V3(setup, law, s), around, H)
        z2 = commanded.z2
        _, _, phi = _errors(g, veh.M, ref, st)
        plain = _V3_dot(setup, g, st, z2, g.h_form)
        act = list(veh.actuated)
        correction = phi @ veh.M @ veh.g1 * du[0] + \
            g.z2_weight * z2 @ veh.J[np.ix_(act, act)] @ np.linalg.solve(veh.J, veh.G2 @ du[1:])[act]
        predicted = plain + correction
        assert abs(fd - predicted) < 1e-6 * abs(predicted) + 1e-9, (t, fd, predicted)
        if np.abs(du).max() > 1e-6:
            saturated += 1
            assert abs(fd - plain) > 1e-3 * abs(predicted), t  # (11) alone is wrong while saturated
        else:
            assert abs(correction) < 1e-12
    assert saturated == 3


@pytest.mark.parametrize("name", ["hovercraft_unicycle", "auv_helix"])
def test_the_laws_outputs_outlive_its_stack_frame(name):
    # law_of takes its work arrays from its own stack frame (mjtrack.support.scratch). u and info must be arrays
    # of their own: were either a view of that memory, the next call, reusing the frame, would overwrite it.
    setup = build(name)
    layout = layout_for(setup.vehicle.model.dim)
    st = layout.from_generalized(0.0, setup.qpos0, setup.qvel0)
    u, info = setup.law.step(setup.reference(0.0), st.p, st.R, st.v, st.w)
    kept = u.copy(), info.copy()
    other = layout.from_generalized(0.5, setup.qpos0, setup.qvel0 + 0.3)
    u2, info2 = setup.law.step(setup.reference(0.5), other.p, other.R, other.v, other.w)
    assert not np.array_equal(info2, kept[1])  # the second call computed something else...
    np.testing.assert_array_equal(u, kept[0])  # ...and left the first call's outputs as they were
    np.testing.assert_array_equal(info, kept[1])


@pytest.mark.parametrize("name", ["hovercraft", "auv", "quadrotor", "ship"])
def test_every_vehicles_law_works_on_its_stack(name):
    # Past scratch.CAPACITY, law_of takes its work from the heap instead: the same numbers, slower, and
    # silently so. Each shipped vehicle's three work arrays fit (the quadrotor's, the largest, take 167).
    from mjtrack import vehicles
    from mjtrack.control import kernel

    model = vehicles.load(name).model
    assert kernel.fits_stack(model.dim, model.J.shape[0], len(model.actuated))


def _allocations():
    """numba's count of heap allocations so far in this process (conftest.py turns the count on)."""
    from numba.core.runtime import rtsys

    return rtsys.get_allocation_stats().alloc


def _law_allocations_per_call(name: str) -> float:
    """Heap allocations per call of the shipped case ``name``'s compiled law, less what passing its seven
    arrays in from Python costs (a compiled no-op with the same arguments)."""
    from numba import njit

    @njit
    def nothing(C, I, ref, p, R, v, w):
        pass

    def per_call(f, *args):
        f(*args)
        before = _allocations()
        for _ in range(50):
            f(*args)
        return (_allocations() - before) / 50

    setup = build(name)
    plant = runner.make_plant(setup, "mujoco")
    plant.reset(setup.qpos0, setup.qvel0)
    st = plant.state()
    args = (*setup.law.packed, np.ascontiguousarray(setup.reference.table(np.array([0.0]))[0]), st.p, st.R, st.v,
            st.w)
    return per_call(setup.law.kernel.law, *args) - per_call(nothing, *args)


@pytest.mark.physics  # a short run of each vehicle
def test_the_law_allocates_nothing_but_its_two_outputs():
    # Every temporary of an evaluation, the vehicle's forces among them (the slot's functions write into the
    # law's stack frame), is on the stack: the heap gives only u and info, which leave the call. A force
    # function that returns a new array again would show here, on its own vehicle.
    cases = ["hovercraft_unicycle", "auv_helix", "quadrotor_helix", "ship_circle"]
    got = {c: _law_allocations_per_call(c) for c in cases}
    assert list(got.values()) == [2.0] * len(cases), got


def _loop_allocations_per_step(name: str) -> float:
    """Heap allocations per step of the shipped case ``name``'s closed loop: over the extra 2 s of a 3 s
    run against a 1 s one, a row logged each second."""
    def allocations(seconds):
        setup = build(name, f"duration={seconds}", "output.log_rate=1")
        before = _allocations()
        assert runner.run(setup, runner.make_plant(setup, "mujoco")).status == "ok"
        return _allocations() - before, round(seconds / setup.timestep)

    allocations(0.1)  # compiled (or loaded) before anything is counted
    (a1, k1), (a2, k2) = allocations(1.0), allocations(3.0)
    return (a2 - a1) / (k2 - k1)


@pytest.mark.physics  # 2 s of runs on each of five cases
def test_a_closed_loop_step_allocates_nothing():
    # The loop's law writes u and info into the run's own arrays, the saturated commands' fixed point
    # (auv_setpoint) works on the stack, the AUV's added-mass completion (four calls a step under RK4) on
    # scalars, and Assumption 2's test stays compiled where |det B| is small at full rank (the quadrotor).
    # What a run allocates beyond that is per segment (the arrays passed in from Python: some thirty) and
    # per logged row (here one a second): over the extra 2 s of a 3 s run against a 1 s one, well under
    # 0.1 a step. An evaluation that allocated u and info again would give 2 a step, the old completion 8,
    # and a return to Python for the SVD some thirty.
    cases = ["hovercraft_unicycle", "auv_helix", "auv_setpoint", "quadrotor_helix", "ship_circle"]
    got = {c: _loop_allocations_per_step(c) for c in cases}
    assert all(x < 0.1 for x in got.values()), got


@pytest.mark.parametrize("name", ["hovercraft_unicycle", "auv_helix", "quadrotor_helix"])
def test_the_laws_info_is_written_where_its_one_declaration_says(name):
    # kernel.INFO is the one declaration of info's layout: the compiled writer, the kernel's size and the
    # law's slices are made from it. Each part is checked here against what it must hold, by name.
    from mjtrack.control import kernel

    setup = build(name)
    law, n, na = setup.law, setup.vehicle.model.dim, len(setup.vehicle.model.actuated)
    rng = np.random.default_rng(3)
    plant = runner.make_plant(setup, "mujoco")
    plant.reset(setup.qpos0, setup.qvel0)
    st = plant.state()
    ref = np.ascontiguousarray(setup.reference.table(np.array([0.7]))[0])
    p = st.p + rng.normal(scale=0.3, size=n)
    u, info = law.kernel.law(*law.packed, ref, p, st.R, st.v, st.w)
    layout = kernel.info_layout(n, na)
    assert [name for name, _ in kernel.INFO] == list(layout) and len(info) == law.info_size == law.kernel.INFO_SIZE
    part = {k: info[a:b] for k, (a, b) in layout.items()}
    e = st.R.T @ (p - ref[0])
    assert_allclose(part["e"], e, rtol=0, atol=1e-12)
    assert part["error"][0] == pytest.approx(np.linalg.norm(e), abs=1e-12)
    assert part["health"][0] == pytest.approx(u.sum() + np.linalg.norm(e), abs=1e-9)
    assert part["alpha"][0] == u[0]  # unsaturated, u1 is alpha_1 (8)
    assert_allclose(part["phi"], part["z1"] - setup.gains.delta, atol=1e-12)  # phi = z1 - delta (Step 1)
    assert part["B"].shape == (n * (1 + na),) and law.slice_of("B") == layout["B"]
    assert part["V3"][0] == pytest.approx(float(law.V3(part["e"], part["phi"], part["z2"])), rel=1e-12)


@pytest.mark.parametrize("name", ["hovercraft_unicycle", "quadrotor_helix"])
def test_the_laws_work_arrays_are_sliced_where_their_one_declaration_says(name):
    # kernel.WORK is the one declaration of the law's three work arrays: work_sizes' lengths and the vehicle's
    # copy's offsets are made from it, and _alpha's views sit where it says, with the shapes the law gives them
    # (the quadrotor's n = 3 and m = 4 tell an n from an m, its B being wide).
    from mjtrack.control import kernel

    setup = build(name)
    law, model = setup.law, setup.vehicle.model
    n, nw, na = model.dim, model.J.shape[0], len(model.actuated)
    m = 1 + na
    layout = kernel.work_layout(n, nw, na)
    for array, parts in kernel.WORK.items():  # each array tiled by its parts, in order, without a gap
        k = 0
        for part, _ in parts:
            at = layout[array][part]
            assert at[0] == k, (array, part)
            k = at[1] if len(at) == 2 else at[0] + at[1] * at[2]
        assert layout[array]["size"] == k
    assert layout["complex"]["alpha"] == (0, layout["alpha"]["size"])  # the complex step's _alpha work
    assert kernel.work_sizes(n, nw, na) == law.kernel._SIZES == tuple(layout[a]["size"] for a in kernel.WORK)
    for array, prefix in (("alpha", "_W_"), ("real", "_L_"), ("complex", "_C_")):  # the copy's constants, by name
        for part, _ in kernel.WORK[array][1 if array == "complex" else 0:]:
            assert getattr(law.kernel, prefix + part.upper()) == layout[array][part], part
    plant = runner.make_plant(setup, "mujoco")
    plant.reset(setup.qpos0, setup.qvel0)
    st = plant.state()
    ref = np.ascontiguousarray(setup.reference.table(np.array([0.7]))[0])
    F, work = law._F, np.full(layout["alpha"]["size"], np.nan)
    e, z1, phi, B, alpha, _, fv1, fv2, Dv = law.kernel._alpha(*F[:2], *F[3:14], ref, st.p, st.R, st.v, st.w, work)
    shapes = {"e": (n,), "z1": (n,), "phi": (n,), "B": (n, m), "alpha": (m,), "fv1": (n,), "fv2": (n, nw),
              "Dv": (n, n)}
    for part, view in zip(shapes, (e, z1, phi, B, alpha, fv1, fv2, Dv)):
        start = (view.ctypes.data - work.ctypes.data) // work.itemsize
        assert view.shape == shapes[part] and start == layout["alpha"][part][0], part
    assert_allclose(e, st.R.T @ (st.p - ref[0]), rtol=0, atol=1e-12)  # and each holds what its name says
    assert_allclose(B[:, 0], F[9], rtol=0, atol=0)  # B's first column is g1
    u, info = law.kernel.law(*law.packed, ref, st.p, st.R, st.v, st.w)
    assert_allclose(alpha, info[slice(*law.slice_of("alpha"))], rtol=0, atol=0)
