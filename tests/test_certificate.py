"""Theorem 1's certificate (13)-(15), checked by hand and by brute force, and the bound along runs."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.control.certificate import certify
from mjtrack.control.gains import Gains, synthesize
from mjtrack.verdict.theorem1 import SLACK

from conftest import build, simulate

M_HOVER, J_HOVER = 5.5 * np.eye(2), np.array([[0.047]])


def _paper_gains(**kw) -> Gains:
    base = dict(ke=0.4, K_phi=2.0 * np.eye(2), K_z2=np.array([[2.0]]), delta=np.array([-0.05, 0.0]))
    return Gains(**{**base, **kw})


def test_paper_hovercraft_gains_by_hand():
    # a = 2 k_e / m = 0.8 / 5.5; lambda_phi = 2 * 2 / 5.5^2 = 0.132 and lambda_z2 = 2 * 2 / 0.047 = 85
    # are both above a/2, so gamma = lambda = a/2 and epsilon = |delta| / (a/2) = 0.05 * 5.5 / 0.4.
    cert = certify(_paper_gains(), M_HOVER, J_HOVER)
    a = 0.8 / 5.5
    assert_allclose([cert.rate, cert.gamma], [a / 2, a / 2], rtol=1e-15)
    assert_allclose(cert.epsilon, 0.6875, rtol=1e-14)


def test_a_weak_phi_gain_binds_lambda_by_hand():
    # K_phi = 0.01 I: lambda_phi = 2 * 0.01 / 5.5^2 < a/2, so lambda = lambda_phi and gamma = a - lambda_phi.
    cert = certify(_paper_gains(K_phi=0.01 * np.eye(2)), M_HOVER, J_HOVER)
    lam, a = 0.02 / 30.25, 0.8 / 5.5
    assert_allclose([cert.rate, cert.gamma], [lam, a - lam], rtol=1e-14)
    assert_allclose(cert.epsilon, 0.05 / math.sqrt(lam * (a - lam)), rtol=1e-14)


@pytest.mark.parametrize("K_phi, K_z2", [(2.0, 2.0), (0.01, 2.0), (2.0, 1e-4), (0.05, 0.001)])
def test_the_optimum_beats_every_gamma_on_a_grid(K_phi, K_z2):
    g = _paper_gains(K_phi=K_phi * np.eye(2), K_z2=np.array([[K_z2]]))
    cert = certify(g, M_HOVER, J_HOVER)
    a = 2 * g.ke / 5.5
    lam_b = min(2 * K_phi / 5.5**2, 2 * K_z2 / 0.047)
    gammas = np.linspace(1e-6, a, 200001)[:-1]
    lam = np.minimum(a - gammas, lam_b)  # the largest lambda (14) allows at each gamma
    assert cert.epsilon <= np.sqrt(0.05**2 / (lam * gammas)).min() * (1 + 1e-12)  # no grid point beats it
    # and it is the objective's maximum: consistent at its gamma, and not beaten on either side of it
    f = lambda gm: min(a - gm, lam_b) * gm  # noqa: E731  (lambda gamma, which epsilon^2 divides)
    # a - (a - lambda_b) cancels: round-off up to (a / lambda_b) x 1e-16 ~ 2e-14 here, so 1e-12
    assert_allclose(f(cert.gamma), cert.rate * cert.gamma, rtol=1e-12)
    assert_allclose(cert.epsilon, 0.05 / math.sqrt(f(cert.gamma)), rtol=1e-12)
    assert all(f(cert.gamma * (1 + s)) <= f(cert.gamma) for s in (-1e-9, 1e-9, -1e-4, 1e-4))


@pytest.mark.parametrize("eps, rate", [(0.1, 0.5), (2.0, 0.2), (0.5, 5.0)])
def test_synthesized_gains_certify_at_least_their_targets(eps, rate):
    M, Ja = np.diag([6600.0, 9000.0, 9000.0]), np.diag([1e4, 2e4])
    delta = np.array([-1.2073, 0.0, 0.0])
    cert = certify(synthesize(eps, rate, delta, M, Ja), M, Ja)
    gamma = 1.2073**2 / (eps**2 * rate)
    # Theorem 1(ii)'s construction; the optimum over gamma can only do better (AM-GM when gamma < rate).
    assert cert.epsilon <= eps * (1 + 1e-12)
    if gamma >= rate:
        assert_allclose([cert.epsilon, cert.rate], [eps, rate], rtol=1e-12)


def test_no_delta_means_no_ball():
    cert = certify(_paper_gains(delta=np.zeros(2)), M_HOVER, J_HOVER)
    assert cert.epsilon == 0.0 and cert.rate > 0


def test_summary_carries_the_certificate_of_the_nominal_model():
    s = build("hovercraft_unicycle", "controller.model.mass_scale=1.2")
    assert_allclose(s.certificate.epsilon, 0.05 / (0.4 / (5.5 * 1.2)), rtol=1e-12)


@pytest.mark.physics
@pytest.mark.parametrize("name, most", [("hovercraft_unicycle", 1e-3), ("auv_helix", 2e-3)])
def test_the_zero_order_hold_moves_v3_by_a_measured_fraction_of_its_bound(name, most):
    # Held input (the ODE plant) against the law inside an adaptive integrator (continuous time), over
    # the transient: the V3 gap relative to the bound's V3 level. A finding, not a tolerance: 6.0e-4
    # (hovercraft, 1 ms) and 1.3e-3 (AUV, 5 ms) measured, and the verdict's slack (round-off) is far under
    # it. Theorem 1 holds on the continuous loop, and each verdict names its plant.
    a = simulate(name, "duration=20.0", plant="ode")
    b = simulate(name, "duration=20.0", plant="continuous")
    cert = build(name).certificate
    n = min(len(a.log), len(b.log))
    t, va, vb = a.column("t")[:n], a.column("V3")[:n], b.column("V3")[:n]
    level = va[0] * np.exp(-cert.rate * t) + cert.v3_limit
    gap = np.nanmax(np.abs(va - vb) / level)
    assert 1e3 * SLACK < gap < most
    assert (a.theorem1["plant"], b.theorem1["plant"]) == ("ode", "continuous")
    assert b.theorem1["holds"] is True
