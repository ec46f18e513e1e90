"""The compiled body of the Section 3 law (the notation is explained in ``law.py``).

Everything here is numba-compiled and cached on disk (``mjtrack._jit``). One
evaluation computes e, z1, phi, B and alpha, then alpha-dot by a complex step
along the model's flow, then u1 (8) and u2 (10). The vehicle's forces, and the
class's equations of motion (2a)-(2b), belong to the vehicle layer: the law
imports them, and the vehicles never import the law.

This module is a template (``mjtrack.specialise``): the imports marked
``# mjtrack: specialise`` are bound to one vehicle's forces, so each vehicle gets
its own compiled law with its forces inlined, and no switch over vehicles exists.
``law.AguiarHespanha`` holds the specialised copy; ``pack`` and ``TAIL`` are
plain Python and the same in every copy.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..geometry import omega_hat, skew
from ..linalg import det_small, mm, mtv, mv, solve_small, sym_eigmin
from ..vehicles.equations import torque_drift, v_dot_with  # mjtrack: specialise
from ..vehicles.slot import angular_damping, damping, forces_v  # mjtrack: specialise

#: Complex-step size: only the first-order term is used, so any tiny h is exact to round-off.
H = 1e-30


@njit(inline=True)  # called twice (real, complex) by law_of only: no code of its own
def _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split, ref, p, R, v, w):
    """e, z1, phi, B and alpha at one state (Steps 1-3), and the forces f_v1, f_v2 there; real or complex."""
    e = mtv(R, p - ref[0])
    a = mtv(R, ref[1])
    z1 = v - a + mv(keMinv, e)
    phi = z1 - delta
    fv1, fv2 = forces_v(prm, v, R)
    Bw = Smd + fv2
    if gamma_kin:  # S(M a) - M S(a), zero whenever M is a multiple of I
        Bw = Bw + skew(mv(M, a)) - mm(M, skew(a))
    # -h - (1/b) M^-1 e - M^-1 K_phi phi, with h = f_v1 - M R'p_d'' + k_e z1 - k_e^2 M^-1 e (N1, N11).
    rhs = mv(M, mtv(R, ref[2])) - fv1 - ke * z1 + mv(Ce, e) - mv(MKphi, phi)
    for j in unact:  # unactuated angular rates stay states: their column of B moves into h
        rhs = rhs - Bw[:, j] * w[j]
    if split:  # Section 5's h keeps -D(v) phi out of h: it stays in V2' as -phi' M D phi (paper-notes H2)
        rhs = rhs - mv(damping(prm, v), phi)
    n, na = M.shape[0], act.shape[0]
    B = np.full((n, 1 + na), Bw[0, 0] * 0.0)
    B[:, 0] = g1
    for c in range(na):
        B[:, 1 + c] = Bw[:, act[c]]
    if n == 1 + na:
        d = det_small(B)
        alpha = solve_small(B, rhs) if d != 0 else np.full(1 + na, np.nan + rhs[0] * 0.0)
    else:  # more inputs than dimensions: the minimum-norm alpha of Section 3
        BBt = mm(B, B.T.copy())
        d = det_small(BBt)
        alpha = mtv(B, solve_small(BBt, rhs)) if d != 0 else np.full(1 + na, np.nan + rhs[0] * 0.0)
    return e, z1, phi, B, alpha, d, fv1, fv2


@njit
def _psd_margin(A):
    """The smallest eigenvalue of sym(A) over its Frobenius norm (0 for A = 0): >= 0 iff sym(A) >= 0."""
    S = 0.5 * (A + A.T)
    norm = np.sqrt((S * S).sum())
    if norm == 0.0:
        return 0.0
    return sym_eigmin(S) / norm


#: The law's constants by name, in the order ``unpack`` returns them.
FIELDS = ("prm", "M", "Minv", "keMinv", "Ce", "MKphi", "Smd", "delta", "ke", "g1", "act", "unact", "gamma_kin",
          "split", "J", "Jinv", "Ja", "Jainv", "b", "c", "Kz2", "Pinv", "rank_tol")
_FLOATS = ("prm", "M", "Minv", "keMinv", "Ce", "MKphi", "Smd", "delta", "g1", "ke", "J", "Jinv", "Ja", "Jainv", "Kz2",
           "b", "c", "Pinv", "rank_tol")


def pack(fields: dict) -> tuple[np.ndarray, np.ndarray]:
    """The law's constants (a dict over ``FIELDS``) as one float and one int array.

    numba's dispatch costs ~0.15 us per argument, so two arrays beat twenty-three. ``unpack``
    is the inverse inside compiled code; ``unpack(*pack(f))`` returns f's values in
    ``FIELDS`` order (tests/test_law_identities.py checks the round trip).
    """
    if set(fields) != set(FIELDS):
        raise ValueError(f"pack needs exactly {FIELDS}")
    f = fields
    ints = np.array([f["M"].shape[0], f["J"].shape[0], f["act"].shape[0], f["Pinv"].shape[0], int(f["gamma_kin"]),
                     f["unact"].shape[0], f["prm"].shape[0], int(f["split"]), *f["act"], *f["unact"]], dtype=np.int64)
    floats = np.concatenate([np.ravel(f[k]).astype(float) for k in _FLOATS])
    return floats, ints


def no_law() -> tuple[np.ndarray, np.ndarray]:
    """(C, I) of a law of dimension zero: what a run without the law passes, so ``unpack`` stays in bounds."""
    empty = np.zeros((0, 0))
    fields = {k: empty for k in FIELDS}
    fields.update(prm=np.zeros(0), delta=np.zeros(0), g1=np.zeros(0), act=np.zeros(0, dtype=np.int64),
                  unact=np.zeros(0, dtype=np.int64), ke=0.0, b=0.0, c=0.0, rank_tol=0.0, gamma_kin=False, split=False)
    return pack(fields)


@njit
def unpack(C, I):
    n, nw, na, m2, gamma_kin, nu, np_ = I[0], I[1], I[2], I[3], I[4] != 0, I[5], I[6]
    split = I[7] != 0
    act, unact = I[8: 8 + na], I[8 + na: 8 + na + nu]
    k = 0
    prm = C[k: k + np_]
    k += np_
    nn = n * n  # then M, M^-1, k_e M^-1, (k_e^2 - 1) M^-1, M^-1 K_phi
    M = C[k: k + nn].reshape((n, n))
    Minv = C[k + nn: k + 2 * nn].reshape((n, n))
    keMinv = C[k + 2 * nn: k + 3 * nn].reshape((n, n))
    Ce = C[k + 3 * nn: k + 4 * nn].reshape((n, n))
    MKphi = C[k + 4 * nn: k + 5 * nn].reshape((n, n))
    k += 5 * nn
    Smd = C[k: k + n * nw].reshape((n, nw))
    k += n * nw
    delta, g1 = C[k: k + n], C[k + n: k + 2 * n]
    k += 2 * n
    ke = C[k]
    k += 1
    J, Jinv = C[k: k + nw * nw].reshape((nw, nw)), C[k + nw * nw: k + 2 * nw * nw].reshape((nw, nw))
    k += 2 * nw * nw
    Ja = C[k: k + na * na].reshape((na, na))
    Jainv = C[k + na * na: k + 2 * na * na].reshape((na, na))
    Kz2 = C[k + 2 * na * na: k + 3 * na * na].reshape((na, na))
    k += 3 * na * na
    b, c = C[k], C[k + 1]
    k += 2
    Pinv = C[k: k + m2 * na].reshape((m2, na))
    rank_tol = C[k + m2 * na]
    return (prm, M, Minv, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split,
            J, Jinv, Ja, Jainv, b, c, Kz2, Pinv, rank_tol)


#: Entries after the packed internals in ``info``.
TAIL = ("rank", "error", "health", "extra_damping", "damping_min", "V3")


@njit
def law(C, I, ref, p, R, v, w):
    """u = [u1, u2] by (8) and (10), and the internals packed into one vector.

    alpha-dot is taken along the flow with the input u1 = alpha_1 (8); ``law_along``
    takes it along another u1, the one the actuators deliver under saturation.

    Returns
    -------
    u : ndarray (1 + m2,)
    info : ndarray
        e, z1, phi (n each), z2 (n_a), alpha, alpha-dot (1 + n_a each), B row-major, then
        ``rank`` = |det B| / max(1, max |B_ij|)^(1 + n_a) (B B' when B is wide), ``error`` = |e|
        = |p - p_d|, ``health``, a sum that is finite iff u and e are, ``extra_damping``, what
        Section 5's form adds to -V3' beyond (11): b phi' M D(v) phi + c z2' D_w,a z2 (0 in
        Section 3's form), ``damping_min``, the smallest eigenvalue over its norm of sym(M D(v)) and of
        sym(D_w) on the actuated axes, which Section 5's form needs >= 0 (``mjtrack.theorem1``; +inf in
        Section 3's form, which keeps no damping), and ``V3`` of (9) with the phi weight b and the z2 weight c.
    """
    return law_along(C, I, ref, p, R, v, w, np.nan)


@njit
def law_along(C, I, ref, p, R, v, w, u1_flow):
    """``law`` with alpha-dot along the flow driven by ``u1_flow`` (NaN: by alpha_1 itself)."""
    return law_of(unpack(C, I), ref, p, R, v, w, u1_flow)


@njit
def law_of(F, ref, p, R, v, w, u1_flow):
    """``law_along`` from the constants already unpacked, ``F = unpack(C, I)``: the compiled loop
    unpacks once per segment, not once per step."""
    (prm, M, Minv, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split,
     J, Jinv, Ja, Jainv, b, c, Kz2, Pinv, rank_tol) = F
    e, z1, phi, B, alpha, d, fv1, fv2 = _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact,
                                               gamma_kin, split, ref, p, R, v, w)
    u1 = alpha[0]  # (8)
    u1f = u1 if np.isnan(u1_flow) else u1_flow  # the u1 driving the flow that alpha-dot follows

    # alpha-dot along the flow (N7): alpha(x + i h x', t + i h) = alpha + i h alpha-dot + O(h^2),
    # with p_d at t + i h expanded to first order by the reference's own derivatives.
    hi = 1j * H
    w_c = w + 0j
    drift_torque = torque_drift(prm, M, J, v, w, R)  # the right side of (2b) without G2 u2: used twice
    if unact.shape[0] > 0:
        wdot = mv(Jinv, drift_torque)  # u2 does not reach w_unact (checked)
        for j in unact:
            w_c[j] += hi * wdot[j]
    vdot = v_dot_with(M, Minv, g1, v, w, fv1, fv2, u1f)
    alpha_c = _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split,
                     ref[:3] + hi * ref[1:4], p + hi * mv(R, v), R + hi * mm(R, omega_hat(w)), v + hi * vdot, w_c)[4]
    alpha_dot = alpha_c.imag / H

    na = act.shape[0]
    z2 = np.empty(na)
    for i in range(na):
        z2[i] = w[act[i]] - alpha[1 + i]
    Mphi = mv(M, phi)
    # (10) on the actuated rows: J_a z2' = -(b/c) Bb' M phi - K_z2 z2 (N5, N11), plus what (10) cancels.
    wdot_act = alpha_dot[1:] - mv(Jainv, mtv(B[:, 1:].copy(), Mphi) * (b / c) + mv(Kz2, z2))
    extra, damping_min = 0.0, np.inf
    if split:  # Section 5's u2 cancels f_w but for -D_w z2, which stays as damping (paper-notes H2, A10)
        Dw = angular_damping(prm, v, w)
        z2w = np.zeros(w.shape[0])
        for i in range(na):
            z2w[act[i]] = z2[i]
        drift_torque = drift_torque + mv(Dw, z2w)
        Dv = damping(prm, v)
        extra = b * (Mphi @ mv(Dv, phi)) + c * (z2w @ mv(Dw, z2w))
        Dwa = np.empty((na, na))
        for i in range(na):
            for j in range(na):
                Dwa[i, j] = Dw[act[i], act[j]]
        damping_min = min(_psd_margin(mm(M, Dv)), _psd_margin(Dwa))
    drift = mv(Jinv, drift_torque)
    for i in range(na):
        wdot_act[i] -= drift[act[i]]
    u2 = mv(Pinv, wdot_act)

    u = np.empty(1 + u2.shape[0])
    u[0] = u1
    u[1:] = u2
    n = M.shape[0]
    info = np.empty(3 * n + na + 2 * (1 + na) + B.size + len(TAIL))
    k = 0
    for part in (e, z1, phi, z2, alpha, alpha_dot, B.ravel()):
        info[k: k + part.shape[0]] = part
        k += part.shape[0]
    scale = max(1.0, np.abs(B).max())
    # det B scales as scale^n; det(B B') of a wide B as scale^(2n).
    info[k] = abs(d) / scale ** (n if B.shape[1] == n else 2 * n)
    info[k + 1] = np.sqrt(e @ e)
    info[k + 2] = u.sum() + info[k + 1]
    info[k + 3] = extra
    info[k + 4] = damping_min
    info[k + 5] = 0.5 * (e @ e + b * (Mphi @ Mphi) + c * (z2 @ mv(Ja, z2)))
    return u, info
