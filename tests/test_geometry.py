"""Skew maps, SO(2)/SO(3) helpers and attitude conversions against analytic answers."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.support.geometry import (
    euler_to_rot,
    is_rotation,
    moment_cross,
    omega_cross,
    omega_hat,
    quat_to_rot,
    rot2,
    rot_to_euler,
    rot_to_quat,
    skew,
)
from mjtrack.support.linalg import clamp, det_small, eye_times, row_dot, solve_small, surely_full_rank, sym_eigmin

rng = np.random.default_rng(20031)


def test_skew_is_the_cross_product_and_skew_symmetric():
    for _ in range(20):
        x, w = rng.normal(size=3), rng.normal(size=3)
        assert_allclose(skew(x) @ w, np.cross(x, w), atol=1e-15)
        assert_allclose(skew(x), -skew(x).T, atol=0)
        assert_allclose(skew(x) @ x, 0.0, atol=1e-15)


def test_planar_skew_is_the_plane_part_of_the_spatial_one():
    # S(x) r for planar x and scalar yaw rate r is (x2 r, -x1 r) (paper-notes N2).
    for _ in range(20):
        x, r = rng.normal(size=2), rng.normal()
        spatial = np.cross([x[0], x[1], 0.0], [0.0, 0.0, r])
        assert_allclose(skew(x) @ [r], spatial[:2], atol=1e-15)
        assert_allclose(skew(x) @ [r], [x[1] * r, -x[0] * r], atol=0)


def test_omega_cross_and_moment_cross_match_numpy_in_both_dimensions():
    w3, x3 = rng.normal(size=3), rng.normal(size=3)
    assert_allclose(omega_cross(w3, x3), np.cross(w3, x3))
    assert_allclose(omega_hat(w3) @ x3, np.cross(w3, x3))
    w1, x2, y2 = rng.normal(size=1), rng.normal(size=2), rng.normal(size=2)
    assert_allclose(omega_cross(w1, x2), np.cross([0, 0, w1[0]], [*x2, 0])[:2])
    assert_allclose(omega_hat(w1) @ x2, omega_cross(w1, x2))
    assert_allclose(moment_cross(x2, y2), [np.cross([*x2, 0], [*y2, 0])[2]])
    assert_allclose(moment_cross(w1, w1 * 3.0), [0.0])


def test_skew_rejects_other_lengths():
    with pytest.raises(ValueError, match="2- or 3-vector"):
        skew(np.zeros(4))


def test_rot2_is_in_SO2_and_its_derivative_is_R_S_w():
    th, r, h = 0.7, 0.3, 1e-6
    R = rot2(th)
    assert is_rotation(R)
    dR = (rot2(th + r * h) - rot2(th - r * h)) / (2 * h)
    assert_allclose(dR, R @ omega_hat(np.array([r])), atol=1e-9)  # (1b)


def test_quaternion_and_euler_round_trips():
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quat_to_rot(q)
        assert is_rotation(R)
        assert_allclose(rot_to_quat(R), q * np.sign(q[0]), atol=1e-12)
        rpy = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi)])
        assert_allclose(rot_to_euler(euler_to_rot(rpy)), rpy, atol=1e-12)


def test_euler_convention_is_Rz_Ry_Rx():
    r, p, y = 0.1, -0.2, 0.3
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    assert_allclose(euler_to_rot([r, p, y]), Rz @ Ry @ Rx, atol=1e-15)


def test_quaternion_matches_mujoco():
    mujoco = pytest.importorskip("mujoco")
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    assert_allclose(quat_to_rot(q), mat.reshape(3, 3), atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("dtype", [float, complex])
def test_solve_small_matches_numpy(n, dtype):
    A = rng.normal(size=(n, n)).astype(dtype)
    b = rng.normal(size=n).astype(dtype)
    if dtype is complex:
        A = A + 1j * rng.normal(size=(n, n))
    assert_allclose(solve_small(A, b), np.linalg.solve(A, b), rtol=1e-12)
    assert_allclose(det_small(A), np.linalg.det(A), rtol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_sym_eigmin_is_lapacks_smallest_eigenvalue(n):
    # The damping condition's margin (the law's damping_min) is this over |S|_F, and Theorem 1's verdict
    # reads its sign: so the closed forms are held to LAPACK to 1e-13 |S|_F (the trigonometric form loses
    # a few ulps where eigenvalues nearly coincide; 5.9e-15 was the worst of 60,000 draws), including
    # repeated eigenvalues, where that form is least accurate, and exactly on diagonal matrices.
    for k in range(400):
        A = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 3)
        S = A + A.T
        if k % 4 == 0:  # a double (and for n = 3 a triple at k % 8 == 0) eigenvalue in a random basis
            Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
            ev = np.array([1.0, 1.0, 1.0 if k % 8 == 0 else -2.0, 3.0][:n]) * rng.uniform(0.1, 10.0)
            S = Q @ np.diag(ev) @ Q.T
            S = 0.5 * (S + S.T)
        assert abs(sym_eigmin(S) - np.linalg.eigvalsh(S).min()) <= 1e-13 * np.linalg.norm(S), S
    D = np.diag([3.0, -0.0, 2.0, 1.0][:n])
    assert sym_eigmin(D) == np.diag(D).min()


@pytest.mark.parametrize("tol", [1e-9, 1e-3])
@pytest.mark.parametrize("n, m", [(2, 2), (3, 3), (3, 4)])
def test_surely_full_rank_never_certifies_what_the_svd_refuses(n, m, tol):
    # The loop's second cheap test of Assumption 2: True must imply check_rank's SVD test, sigma_min >
    # tol max(sigma_max, 1). Draws span sigma_min / sigma_max from 1 down to 1e-5 tol, for the law's
    # tol = 1e-9 and a coarse one, and scales from 1e-6 to 1e6 (below 1 the tolerance is absolute). Where
    # sigma_min is above twice the tolerance and 1e-5 sigma_max it must certify: that is what spares the
    # loop a return to Python for the SVD.
    certified = 0
    for k in range(3000):
        U = np.linalg.qr(rng.normal(size=(n, n)))[0]
        V = np.linalg.qr(rng.normal(size=(m, m)))[0][:n]
        sv = np.sort(10.0 ** rng.uniform(np.log10(tol) - 5, 0, size=n))[::-1]
        sv[0] = 1.0
        B = U @ np.diag(sv * 10.0 ** rng.uniform(-6, 6)) @ V
        s = np.linalg.svd(B, compute_uv=False)
        got = surely_full_rank(B.ravel(), n, m, tol)
        if got:
            assert s[-1] > tol * max(s[0], 1.0), (s, B)
            certified += 1
        if s[-1] / s[0] > 1e-5 and s[-1] > 2.0 * tol * max(s[0], 1.0):
            assert got, s
    assert 50 < certified < 2950  # both answers drawn, each dozens of times at least
    B = np.array([[0.0, 0.0054, 0.0, 0.0], [0.0, 0.0, 0.0054, 0.0], [1.0, 0.0, 0.0, 0.0]])  # the quadrotor's
    assert np.linalg.det(B @ B.T) < 1e-9 and surely_full_rank(B.ravel(), 3, 4, 1e-9)
    assert not surely_full_rank(np.array([1.0, np.nan, 0.0, 1.0]), 2, 2, tol)
    assert not surely_full_rank(np.array([1.0, 2.0, 2.0, 4.0]), 2, 2, tol)


def test_solve_small_raises_on_singular():
    with pytest.raises(np.linalg.LinAlgError):
        solve_small(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))


def test_clamp_holds_a_vector_to_its_box_and_says_whether_it_moved():
    # The actuators' limits on both paths (mjtrack.sim.hotloop for the law, mjtrack.sim.loop.command for the rest).
    lo, hi = np.array([-1.0, 0.0, -2.0]), np.array([1.0, 0.5, 2.0])
    x = np.array([-3.0, 0.25, 2.0])  # below, inside, on the bound: only the first moves
    assert clamp(x, lo, hi) and np.array_equal(x, [-1.0, 0.25, 2.0])
    assert not clamp(x, lo, hi) and np.array_equal(x, [-1.0, 0.25, 2.0])
    x = np.array([0.0, 0.7, 0.0])
    assert clamp(x, lo, hi) and np.array_equal(x, [0.0, 0.5, 0.0])


def test_eye_times_and_row_dot_are_numpys_in_either_dtype():
    assert_allclose(eye_times(3, 2.5), 2.5 * np.eye(3), atol=0)
    D = eye_times(2, 1.5 + 2e-30j)  # the law's complex step passes through: c's dtype, not float's
    assert D.dtype == np.complex128 and D[0, 0] == 1.5 + 2e-30j and D[0, 1] == 0 and D[1, 1] == D[0, 0]
    A, x = rng.normal(size=(3, 4)), rng.normal(size=4) + 1j * rng.normal(size=4)
    for i in range(3):
        assert row_dot(A, i, x) == sum(A[i, j] * x[j] for j in range(4))  # summed in order, as mv_to
