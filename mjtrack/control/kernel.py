"""The compiled body of the Section 3 law (the notation is explained in ``law.py``).

Everything here is numba-compiled and cached on disk (``mjtrack.support._jit``). One
evaluation computes e, z1, phi, B and alpha, then alpha-dot by a complex step
along the model's flow, then u1 (8) and u2 (10). The vehicle's forces, and the
class's equations of motion (2a)-(2b), belong to the vehicle layer: the law
imports them, and the vehicles never import the law.

This module is a template (``mjtrack.support.specialise``): the imports marked
``# mjtrack: specialise`` are bound to one vehicle's forces, so each vehicle gets
its own compiled law with its forces inlined, and no switch over vehicles exists.
``law.AguiarHespanha`` holds the specialised copy; ``pack`` and ``TAIL`` are
plain Python and the same in every copy.
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from ..support.geometry import omega_hat_to, skew_to
from ..support.linalg import det_small, dot, mm_to, mtv_to, mv_to, solve_small_to, sym_eigmin
from ..support.scratch import CAPACITY, borrowed, buffer, matrix
from ..vehicles.equations import torque_drift_to, v_dot_to  # mjtrack: specialise
from ..vehicles.slot import DIMS, angular_damping_to, damping_to, forces_v_to  # mjtrack: specialise

#: Complex-step size: only the first-order term is used, so any tiny h is exact to round-off.
H = 1e-30


#: The law's three work arrays by name, in order, each part with its shape in terms of n (p's), n_w (w's), n_a
#: (the actuated angular axes') and m = 1 + n_a ("n*nw": an n x n_w matrix, row-major): the one declaration of
#: their layouts, from which the offsets ``_alpha`` and ``law_into`` slice by and the lengths ``work_sizes`` gives
#: are made (``work_layout``). ``_alpha``'s (of the evaluation's dtype): e, a = R'p_d', z1, phi, the right side of
#: (3) and two temporaries, B_w, a skew matrix, B, alpha, B B' (for a wide B), the forces f_v1, f_v2 and D(v).
ALPHA_WORK = (("e", "n"), ("a", "n"), ("z1", "n"), ("phi", "n"), ("rhs", "n"), ("t1", "n"), ("t2", "n"),
              ("Bw", "n*nw"), ("Sx", "n*nw"), ("B", "n*m"), ("alpha", "m"), ("BBt", "n*n"), ("fv1", "n"),
              ("fv2", "n*nw"), ("Dv", "n*n"))
#: ``law_into``'s real temporaries: R v, alpha-dot, z2, M phi, three on the actuated axes, three on w, D_w,a,
#: M D, S(w), R S(w), v', (2b)'s drift torque and D_w.
REAL_WORK = (("Rv", "n"), ("alpha_dot", "m"), ("z2", "na"), ("Mphi", "n"), ("tA", "na"), ("tB", "na"),
             ("wdot_act", "na"), ("z2w", "nw"), ("tw", "nw"), ("drift", "nw"), ("Dwa", "na*na"), ("MDv", "n*n"),
             ("Sw", "n*n"), ("Rw", "n*n"), ("vdot", "n"), ("torque", "nw"), ("Dw", "nw*nw"))
#: ``law_into``'s complex one: ``_alpha``'s work for the complex step, then the state it steps to.
COMPLEX_WORK = (("alpha", "alpha_work"), ("ref_c", "3*n"), ("R_c", "n*n"), ("p_c", "n"), ("w_c", "nw"), ("v_c", "n"))
WORK = {"alpha": ALPHA_WORK, "real": REAL_WORK, "complex": COMPLEX_WORK}


def _shape(of: str, sizes: dict[str, int]) -> tuple[int, ...]:
    """The shape a layout's size expression names: its factors, each a size's name or a number."""
    return tuple(int(f) if f.isdigit() else sizes[f] for f in of.split("*"))


def work_layout(n: int, nw: int, na: int) -> dict[str, dict[str, tuple[int, ...]]]:
    """array -> name -> where each part of the law's work arrays (``WORK``) sits: (start, stop) for a vector,
    (start, rows, cols) for a matrix; and array -> its length under the name "size"."""
    sizes = {"n": n, "nw": nw, "na": na, "m": 1 + na}
    out = {}
    for array, parts in WORK.items():
        where, k = {}, 0
        for name, of in parts:
            shape = _shape(of, sizes)
            length = int(np.prod(shape))
            where[name] = (k, k + length) if len(shape) == 1 else (k, *shape)
            k += length
        where["size"] = k
        sizes[f"{array}_work"] = k  # what a later array holds of this one (the complex step's _alpha work)
        out[array] = where
    return out


def work_sizes(n: int, nw: int, na: int) -> tuple[int, int, int]:
    """``law_of``'s three work arrays' lengths (``WORK``): ``_alpha``'s (real), the real temporaries, and the
    complex one (``_alpha``'s, then the complex step's state)."""
    layout = work_layout(n, nw, na)
    return layout["alpha"]["size"], layout["real"]["size"], layout["complex"]["size"]


def fits_stack(n: int, nw: int, na: int) -> bool:
    """Whether ``law_of``'s work arrays fit two ``scratch.buffer``s (else they come from the heap)."""
    size, n_l, n_c = work_sizes(n, nw, na)
    return size + n_l <= CAPACITY and n_c <= CAPACITY


# The work arrays' layouts as constants of the vehicle's copy, by name, as ``_LAYOUT`` below for info: each a
# (start, stop) or (start, rows, cols) that ``_vec`` and ``_mat`` slice by; the unbound template's are zeros.
_DIMS = DIMS if DIMS is not None else (0, 0, 0)
_WORK = work_layout(*_DIMS)
_SIZES = work_sizes(*_DIMS)
_FITS = fits_stack(*_DIMS)
(_W_E, _W_A, _W_Z1, _W_PHI, _W_RHS, _W_T1, _W_T2, _W_BW, _W_SX, _W_B, _W_ALPHA, _W_BBT, _W_FV1, _W_FV2, _W_DV) = (
    _WORK["alpha"][k] for k in ("e", "a", "z1", "phi", "rhs", "t1", "t2", "Bw", "Sx", "B", "alpha", "BBt", "fv1",
                                "fv2", "Dv"))
(_L_RV, _L_ALPHA_DOT, _L_Z2, _L_MPHI, _L_TA, _L_TB, _L_WDOT_ACT, _L_Z2W, _L_TW, _L_DRIFT, _L_DWA, _L_MDV, _L_SW,
 _L_RW, _L_VDOT, _L_TORQUE, _L_DW) = (_WORK["real"][k] for k in ("Rv", "alpha_dot", "z2", "Mphi", "tA", "tB",
                                                                  "wdot_act", "z2w", "tw", "drift", "Dwa", "MDv", "Sw",
                                                                  "Rw", "vdot", "torque", "Dw"))
_C_REF_C, _C_R_C, _C_P_C, _C_W_C, _C_V_C = (_WORK["complex"][k] for k in ("ref_c", "R_c", "p_c", "w_c", "v_c"))


@njit(inline=True)
def _vec(buf, at):
    """The vector part of a work array at ``at`` = (start, stop)."""
    return buf[at[0]:at[1]]


@njit(inline=True)
def _mat(buf, at):
    """The matrix part of a work array at ``at`` = (start, rows, cols)."""
    return matrix(buf, at[0], at[1], at[2])


@njit(inline=True)  # called twice (real, complex) by law_of only: no code of its own
def _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split, ref, p, R, v, w, work):
    """e, z1, phi, B and alpha at one state (Steps 1-3), and the forces f_v1, f_v2 and (with ``split``) D(v)
    there; real or complex.

    The vectors and matrices returned are views of ``work`` (``ALPHA_WORK``, of the evaluation's
    dtype): the law takes its work once per call, from its stack frame (``mjtrack.support.scratch``), not once
    per product.
    """
    n, nw, na = DIMS  # constants of the vehicle's copy: the loops over them unroll
    m = 1 + na
    e, a, z1, phi = _vec(work, _W_E), _vec(work, _W_A), _vec(work, _W_Z1), _vec(work, _W_PHI)
    rhs, t1, t2 = _vec(work, _W_RHS), _vec(work, _W_T1), _vec(work, _W_T2)
    Bw, Sx, B, alpha = _mat(work, _W_BW), _mat(work, _W_SX), _mat(work, _W_B), _vec(work, _W_ALPHA)
    fv1, fv2, Dv = _vec(work, _W_FV1), _mat(work, _W_FV2), _mat(work, _W_DV)
    for i in range(n):
        t1[i] = p[i] - ref[0, i]
    mtv_to(e, R, t1)
    mtv_to(a, R, ref[1])
    mv_to(t1, keMinv, e)
    for i in range(n):
        z1[i] = v[i] - a[i] + t1[i]
        phi[i] = z1[i] - delta[i]
    forces_v_to(fv1, fv2, prm, v, R)
    for i in range(n):
        for j in range(nw):
            Bw[i, j] = Smd[i, j] + fv2[i, j]
    if gamma_kin:  # + S(M a) - M S(a), zero whenever M is a multiple of I
        skew_to(Sx, mv_to(t1, M, a))
        for i in range(n):
            for j in range(nw):
                Bw[i, j] += Sx[i, j]
        skew_to(Sx, a)
        for i in range(n):
            for j in range(nw):
                s = 0.0
                for r in range(n):
                    s += M[i, r] * Sx[r, j]
                Bw[i, j] -= s
    # -h - (1/b) M^-1 e - M^-1 K_phi phi, with h = f_v1 - M R'p_d'' + k_e z1 - k_e^2 M^-1 e (N1, N11).
    mtv_to(t1, R, ref[2])
    mv_to(rhs, M, t1)
    mv_to(t1, Ce, e)
    mv_to(t2, MKphi, phi)
    for i in range(n):
        rhs[i] = rhs[i] - fv1[i] - ke * z1[i] + t1[i] - t2[i]
    for j in unact:  # unactuated angular rates stay states: their column of B moves into h
        for i in range(n):
            rhs[i] = rhs[i] - Bw[i, j] * w[j]
    if split:  # Section 5's h keeps -D(v) phi out of h: it stays in V2' as -phi' M D phi (paper-notes H2)
        damping_to(Dv, prm, v)
        mv_to(t1, Dv, phi)
        for i in range(n):
            rhs[i] = rhs[i] - t1[i]
    for i in range(n):
        B[i, 0] = g1[i]
        for c in range(na):
            B[i, 1 + c] = Bw[i, act[c]]
    if n == m:
        d = det_small(B)
        if d != 0:
            solve_small_to(alpha, B, rhs, d)
        else:
            alpha[:] = np.nan
    else:  # more inputs than dimensions: the minimum-norm alpha of Section 3
        BBt = mm_to(_mat(work, _W_BBT), B, B.T)
        d = det_small(BBt)
        if d != 0:
            mtv_to(alpha, B, solve_small_to(t1, BBt, rhs, d))
        else:
            alpha[:] = np.nan
    return e, z1, phi, B, alpha, d, fv1, fv2, Dv


@njit
def _psd_margin(A):
    """The smallest eigenvalue of sym(A) over its Frobenius norm (0 for A = 0): >= 0 iff sym(A) >= 0.

    A, a temporary of the law's, is overwritten by sym(A): no array of its own.
    """
    n = A.shape[0]
    ss = 0.0
    for i in range(n):
        for j in range(i, n):
            A[i, j] = A[j, i] = 0.5 * (A[i, j] + A[j, i])
            ss += A[i, j] * A[i, j] * (1.0 if i == j else 2.0)
    norm = np.sqrt(ss)
    if norm == 0.0:
        return 0.0
    return sym_eigmin(A) / norm


#: The law's constants by name, in the order ``unpack`` returns them.
FIELDS = ("prm", "M", "Minv", "keMinv", "Ce", "MKphi", "Smd", "delta", "ke", "g1", "act", "unact", "gamma_kin",
          "split", "J", "Jinv", "Ja", "Jainv", "b", "c", "Kz2", "Pinv", "rank_tol")
_FLOATS = ("prm", "M", "Minv", "keMinv", "Ce", "MKphi", "Smd", "delta", "g1", "ke", "J", "Jinv", "Ja", "Jainv", "Kz2",
           "b", "c", "Pinv", "rank_tol")
_PINV = FIELDS.index("Pinv")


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
#: The law's ``info`` by name, in the order ``law_into`` writes it, each with its size in terms of n (p's) and
#: n_a (the actuated angular axes'), m = 1 + n_a: the one declaration of that layout. The writer's offsets, the
#: kernel's size, ``AguiarHespanha.slice_of`` and the loop's indices are all made from it (``info_layout``).
INFO = (("e", "n"), ("z1", "n"), ("phi", "n"), ("z2", "na"), ("alpha", "m"), ("alpha_dot", "m"), ("B", "n*m"),
        *((name, "1") for name in TAIL))


def info_layout(n: int, na: int) -> dict[str, tuple[int, int]]:
    """name -> (start, stop) of each part of ``info`` (``INFO``) for a vehicle with p in R^n and n_a actuated
    angular axes."""
    sizes = {"n": n, "na": na, "m": 1 + na}
    out, k = {}, 0
    for name, of in INFO:
        length = int(np.prod(_shape(of, sizes)))
        out[name] = (k, k + length)
        k += length
    return out


# The layout's offsets as constants of the vehicle's copy (numba freezes a module's integers when it compiles),
# by name; the unbound template (DIMS None) has none to compile.
_LAYOUT = info_layout(DIMS[0], DIMS[2]) if DIMS is not None else {name: (0, 0) for name, _ in INFO}
_AT = {name: start for name, (start, _) in _LAYOUT.items()}
INFO_SIZE = max(stop for _, stop in _LAYOUT.values())
_E, _Z1, _PHI, _Z2, _ALPHA, _ALPHA_DOT, _B = (_AT[k] for k in ("e", "z1", "phi", "z2", "alpha", "alpha_dot", "B"))
_RANK, _ERROR, _HEALTH, _EXTRA, _DAMPING_MIN, _V3 = (_AT[k] for k in TAIL)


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
        sym(D_w) on the actuated axes, which Section 5's form needs >= 0 (``mjtrack.verdict.theorem1``; +inf in
        Section 3's form, which keeps no damping), and ``V3`` of (9) with the phi weight b and the z2 weight c.
    """
    return law_along(C, I, ref, p, R, v, w, np.nan)


@njit
def law_along(C, I, ref, p, R, v, w, u1_flow):
    """``law`` with alpha-dot along the flow driven by ``u1_flow`` (NaN: by alpha_1 itself)."""
    return law_of(unpack(C, I), ref, p, R, v, w, u1_flow)


@njit
def outputs(F):
    """New (u, info) arrays of the sizes ``law_into`` writes, for the law with the constants ``F``."""
    return np.empty(1 + F[_PINV].shape[0]), np.empty(INFO_SIZE)  # u2: a row of P^-1 each


@njit
def law_of(F, ref, p, R, v, w, u1_flow):
    """``law_along`` from the constants already unpacked, ``F = unpack(C, I)``: the compiled loop
    unpacks once per segment, not once per step."""
    u, info = outputs(F)
    law_into(F, ref, p, R, v, w, u1_flow, u, info)
    return u, info


@njit
def law_into(F, ref, p, R, v, w, u1_flow, u, info):
    """``law_of`` written into ``u`` and ``info``, arrays of their sizes the caller owns (the compiled loop's:
    no heap at all)."""
    # The caller holds F and the state for this call: views of them without reference counts (mjtrack.support.scratch).
    (prm, M, Minv, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split,
     J, Jinv, Ja, Jainv, b, c, Kz2, Pinv, rank_tol) = borrowed(F)
    ref, p, R, v, w, u, info = borrowed((ref, p, R, v, w, u, info))
    n, nw, na = DIMS  # as in _alpha; specialise checked them against the model
    m = 1 + na
    size, n_l, n_c = _SIZES
    if _FITS:  # on this call's stack: no heap, no reference counts
        real, cwork = buffer(np.float64), buffer(np.complex128)
        work, lw, cwork = real[:size], real[size:size + n_l], cwork[:n_c]
    else:
        work, lw, cwork = np.empty(size), np.empty(n_l), np.empty(n_c, dtype=np.complex128)
    e, z1, phi, B, alpha, d, fv1, fv2, Dv = _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact,
                                                   gamma_kin, split, ref, p, R, v, w, work)
    u1 = alpha[0]  # (8)
    u1f = u1 if np.isnan(u1_flow) else u1_flow  # the u1 driving the flow that alpha-dot follows

    # alpha-dot along the flow (N7): alpha(x + i h x', t + i h) = alpha + i h alpha-dot + O(h^2),
    # with p_d at t + i h expanded to first order by the reference's own derivatives.
    hi = 1j * H
    ref_c, R_c, p_c, w_c, v_c = _mat(cwork, _C_REF_C), _mat(cwork, _C_R_C), _vec(cwork, _C_P_C), _vec(cwork, _C_W_C), \
        _vec(cwork, _C_V_C)
    Rv, alpha_dot, z2, Mphi = _vec(lw, _L_RV), _vec(lw, _L_ALPHA_DOT), _vec(lw, _L_Z2), _vec(lw, _L_MPHI)
    tA, tB, wdot_act = _vec(lw, _L_TA), _vec(lw, _L_TB), _vec(lw, _L_WDOT_ACT)
    z2w, tw, drift = _vec(lw, _L_Z2W), _vec(lw, _L_TW), _vec(lw, _L_DRIFT)
    Dwa, MDv, Sw, Rw = _mat(lw, _L_DWA), _mat(lw, _L_MDV), _mat(lw, _L_SW), _mat(lw, _L_RW)
    vdot, torque, Dw = _vec(lw, _L_VDOT), _vec(lw, _L_TORQUE), _mat(lw, _L_DW)
    for r in range(3):
        for i in range(n):
            ref_c[r, i] = ref[r, i] + hi * ref[r + 1, i]
    mv_to(Rv, R, v)
    mm_to(Rw, R, omega_hat_to(Sw, w))
    for i in range(n):
        p_c[i] = p[i] + hi * Rv[i]
        for j in range(n):
            R_c[i, j] = R[i, j] + hi * Rw[i, j]
    for i in range(nw):
        w_c[i] = w[i] + 0j
    drift_torque = torque_drift_to(torque, prm, M, J, v, w, R)  # the right side of (2b) without G2 u2: used twice
    if unact.shape[0] > 0:
        mv_to(tw, Jinv, drift_torque)  # u2 does not reach w_unact (checked)
        for j in unact:
            w_c[j] += hi * tw[j]
    v_dot_to(vdot, M, Minv, g1, v, w, fv1, fv2, u1f)
    for i in range(n):
        v_c[i] = v[i] + hi * vdot[i]
    alpha_c = _alpha(prm, M, keMinv, Ce, MKphi, Smd, delta, ke, g1, act, unact, gamma_kin, split,
                     ref_c, p_c, R_c, v_c, w_c, cwork)[4]
    for i in range(m):
        alpha_dot[i] = alpha_c[i].imag / H

    for i in range(na):
        z2[i] = w[act[i]] - alpha[1 + i]
    mv_to(Mphi, M, phi)
    # (10) on the actuated rows: J_a z2' = -(b/c) Bb' M phi - K_z2 z2 (N5, N11), plus what (10) cancels.
    for i in range(na):
        s = 0.0
        for r in range(n):
            s += B[r, 1 + i] * Mphi[r]
        tA[i] = s * (b / c)
    mv_to(tB, Kz2, z2)
    for i in range(na):
        tA[i] = tA[i] + tB[i]
    mv_to(tB, Jainv, tA)
    for i in range(na):
        wdot_act[i] = alpha_dot[1 + i] - tB[i]
    extra, damping_min = 0.0, np.inf
    if split:  # Section 5's u2 cancels f_w but for -D_w z2, which stays as damping (paper-notes H2, A10)
        angular_damping_to(Dw, prm, v, w)
        z2w[:] = 0.0
        for i in range(na):
            z2w[act[i]] = z2[i]
        mv_to(tw, Dw, z2w)
        for i in range(nw):
            drift_torque[i] = drift_torque[i] + tw[i]
        mv_to(Rv, Dv, phi)  # R v is spent: D(v) phi, D(v) as _alpha's real pass took it
        extra = b * dot(Mphi, Rv) + c * dot(z2w, tw)
        for i in range(na):
            for j in range(na):
                Dwa[i, j] = Dw[act[i], act[j]]
        mm_to(MDv, M, Dv)
        damping_min = min(_psd_margin(MDv), _psd_margin(Dwa))
    mv_to(drift, Jinv, drift_torque)
    for i in range(na):
        wdot_act[i] -= drift[act[i]]

    u[0] = u1
    mv_to(u[1:], Pinv, wdot_act)
    # each part where INFO puts it, element by element: a slice's assignment costs more than these few stores
    for i in range(n):
        info[_E + i], info[_Z1 + i], info[_PHI + i] = e[i], z1[i], phi[i]
    for i in range(na):
        info[_Z2 + i] = z2[i]
    for i in range(m):
        info[_ALPHA + i], info[_ALPHA_DOT + i] = alpha[i], alpha_dot[i]
    scale = 1.0
    for i in range(n):
        for j in range(m):
            info[_B + i * m + j] = B[i, j]
            scale = max(scale, abs(B[i, j]))
    # det B scales as scale^n; det(B B') of a wide B as scale^(2n).
    info[_RANK] = abs(d) / scale ** (n if m == n else 2 * n)
    info[_ERROR] = np.sqrt(dot(e, e))
    info[_HEALTH] = u.sum() + info[_ERROR]
    info[_EXTRA] = extra
    info[_DAMPING_MIN] = damping_min
    mv_to(tB, Ja, z2)
    info[_V3] = 0.5 * (dot(e, e) + b * dot(Mphi, Mphi) + c * dot(z2, tB))
