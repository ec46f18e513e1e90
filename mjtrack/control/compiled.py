"""The shipped baselines' control laws, compiled: one source for the loop and for Python.

``mjtrack.control.lookahead``, ``geometric`` and ``los`` document each law and its published
source; their ``compute`` methods call the functions here, and the compiled loop
(``mjtrack.sim.loop``) calls the same functions at its control steps without returning to Python.
A baseline run is then as fast as the paper's law, and both paths compute the same numbers.

Each law reads one float vector ``P``, packed in Python by ``pack``: the vehicle's nominal
model (``vehicle_block``) followed by the law's own constants, and writes its state, if it has
any (the LOS loops' integrators), into ``X``. ``step(kind, P, X, t, ref, p, R, v, w)`` is the
dispatch over ``KINDS``. A controller offers this path through the protocol's optional
``kernel(model, ref0) -> (kind, P, X)`` (``mjtrack.control.protocol``).

This module is a template (``mjtrack.support.specialise``): the baselines ask the vehicle's own
compiled forces and equations of motion, (2a)-(2b), for the accelerations they feed forward.
Every scalar division here is guarded: numba raises ZeroDivisionError where numpy gives inf.
"""

from __future__ import annotations

import math

import numpy as np

from ..support._jit import njit
from ..support.geometry import cross3
from ..support.linalg import det_small, dot, mm, mtv, mv, solve_small
from ..support.scratch import borrowed, matrix
from ..vehicles.block import vehicle_block, vehicle_of
from ..vehicles.equations import forces_v, torque_drift, v_dot  # mjtrack: specialise

#: ``step``'s kinds, by ``controller.type`` (0 is no compiled controller: the law, or Python's).
KINDS = {"lookahead": 1, "geometric-se3": 2, "los-pid": 3}
LOOKAHEAD, GEOMETRIC, LOS = 1, 2, 3
#: Below this path speed (m/s) the path has no direction (``los.STILL``).
STILL = 1e-6
#: Below this surge (m/s) the sideslip and angle of attack are taken as zero (``los.MOVING``).
MOVING = 0.1


def for_model(model):
    """This template specialised to ``model``'s vehicle: its ``step`` is the compiled dispatch."""
    from ..support import specialise

    return specialise.for_vehicle(specialise.BASELINES, model)


def pack(model, *constants) -> np.ndarray:
    """``P`` for a law: the vehicle block, then ``constants`` (numbers and arrays, flattened in order)."""
    return np.concatenate([vehicle_block(model), *(np.ravel(np.asarray(c, dtype=float)) for c in constants)])


@njit
def lookahead(P, t, ref, p, R, v, w):
    """``LookAhead.compute``: P's constants are b, k_p, k_d, the number of inputs m and the input map
    B (2 x m) of h'' in the body frame; u solves B u = rhs (least norm when m > 2)."""
    prm, M, Minv, g1, J, Jinv, k = vehicle_of(P)
    b, kp, kd, m = P[k], P[k + 1], P[k + 2], int(P[k + 3])
    B = matrix(P, k + 4, 2, m)
    r = w[0]
    q = np.empty(2)
    q[0], q[1] = v[0], v[1] + b * r  # v + b w e2
    h = p + b * R[:, 0]
    a = ref[2] + kd * (ref[1] - mv(R, q)) + kp * (ref[0] - h)
    a_v = v_dot(prm, M, Minv, g1, v, w, R, 0.0)  # the accelerations at zero input, (2a)-(2b)
    a_w = mv(Jinv, torque_drift(prm, M, J, v, w, R))
    rhs = mtv(R, a) - a_v
    rhs[0] += r * q[1]
    rhs[1] -= r * q[0] + b * a_w[0]
    if m == 2:
        return solve_small(B, rhs) if det_small(B) != 0.0 else np.full(2, np.nan)
    BBt = mm(B, B.T.copy())
    return mtv(B, solve_small(BBt, rhs)) if det_small(BBt) != 0.0 else np.full(m, np.nan)


@njit
def _unit(x, x_dot):
    """(x / |x|, its time derivative); NaN for x = 0."""
    n = math.sqrt(dot(x, x))
    if n == 0.0:
        return np.full(3, np.nan), np.full(3, np.nan)
    u = x / n
    return u, (x_dot - u * dot(u, x_dot)) / n


@njit
def _vee(S):
    out = np.empty(3)
    out[0], out[1], out[2] = S[2, 1], S[0, 2], S[1, 0]
    return out


@njit
def _columns(a, b, c):
    out = np.empty((3, 3))
    out[:, 0], out[:, 1], out[:, 2] = a, b, c
    return out


@njit
def geometric(P, t, ref, p, R, v, w):
    """``GeometricSE3.compute``: P's constants are k_x, k_v, k_R, k_w, m and the acceleration at rest (3)."""
    prm, M, Minv, g1, J, Jinv, k = vehicle_of(P)
    kx, kv, kR, kw, m = P[k], P[k + 1], P[k + 2], P[k + 3], P[k + 4]
    rest = P[k + 5: k + 8]
    e1 = np.zeros(3)
    e1[0] = 1.0
    e_x, e_v = p - ref[0], mv(R, v) - ref[1]
    F = m * (-kx * e_x - kv * e_v - rest + ref[2])
    u1 = dot(F, R[:, 2])
    # dF/dt along the flow: de_v/dt = a - p_d'' with a the model's acceleration under this u1 (world frame)
    a = mv(R, v_dot(prm, M, Minv, g1, v, w, R, u1) + cross3(w, v))
    F_dot = m * (-kx * e_v - kv * (a - ref[2]) + ref[3])
    b3, b3_dot = _unit(F, F_dot)
    b2, b2_dot = _unit(cross3(b3, e1), cross3(b3_dot, e1))
    b1, b1_dot = cross3(b2, b3), cross3(b2_dot, b3) + cross3(b2, b3_dot)
    Rd = _columns(b1, b2, b3)
    RdT = Rd.T.copy()
    w_d = _vee(mm(RdT, _columns(b1_dot, b2_dot, b3_dot)))
    e_R = 0.5 * _vee(mm(RdT, R) - mm(R.T.copy(), Rd))
    w_dr = mtv(R, mv(Rd, w_d))  # w_d seen in the body frame
    u2 = -mv(J, kR * e_R + kw * (w - w_dr)) + cross3(w, mv(J, w)) - mv(J, cross3(w, w_dr))
    u = np.empty(4)
    u[0] = u1
    u[1:] = u2
    return u


@njit
def _ssa(angle):
    """The smallest signed angle, in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit
def path_frame(ref, p):
    """``los.path_frame``: (R_p, pi_h, pi_v, pi_h', pi_v')."""
    d1, d2 = ref[1], ref[2]
    horizontal = math.hypot(d1[0], d1[1])
    if math.hypot(horizontal, d1[2]) < STILL:
        d1, d2 = ref[0] - p, np.zeros(3)
        horizontal = math.hypot(d1[0], d1[1])
    pi_h, pi_v = math.atan2(d1[1], d1[0]), math.atan2(d1[2], horizontal)
    if horizontal > STILL:
        pi_h_dot = (d1[0] * d2[1] - d1[1] * d2[0]) / horizontal ** 2
        horizontal_dot = (d1[0] * d2[0] + d1[1] * d2[1]) / horizontal
    else:
        pi_h_dot = horizontal_dot = 0.0
    speed2 = horizontal ** 2 + d1[2] ** 2
    pi_v_dot = (d2[2] * horizontal - d1[2] * horizontal_dot) / speed2 if speed2 > STILL ** 2 else 0.0
    ch, sh, cv, sv = math.cos(pi_h), math.sin(pi_h), math.cos(pi_v), math.sin(pi_v)
    R_p = np.empty((3, 3))
    R_p[0, 0], R_p[0, 1], R_p[0, 2] = ch * cv, -sh, -ch * sv
    R_p[1, 0], R_p[1, 1], R_p[1, 2] = sh * cv, ch, -sh * sv
    R_p[2, 0], R_p[2, 1], R_p[2, 2] = sv, 0.0, cv
    return R_p, pi_h, pi_v, pi_h_dot, pi_v_dot


@njit
def los_guidance(G, ref, p, v):
    """The LOS loops' references at this state and U, the speed they regulate: (u_d, u_d', U, theta_d,
    theta_d', psi_d, psi_d', (s, e, h)), for the guidance constants G = (Delta_h, Delta_v, U_a, Delta_s),
    which ``los``'s P holds after its vehicle block."""
    look_h, look_v, approach, along_d = G[0], G[1], G[2], G[3]
    R_p, pi_h, pi_v, pi_h_dot, pi_v_dot = path_frame(ref, p)
    seh = mtv(R_p, p - ref[0])
    s, e, h = seh[0], seh[1], seh[2]
    speed = math.sqrt(dot(ref[1], ref[1]))
    speed_dot = dot(ref[1], ref[2]) / speed if speed > STILL else 0.0
    u_d = speed - approach * s / math.hypot(s, along_d)
    forward = v[0] > MOVING  # beta and alpha_a mean nothing at rest
    beta = math.atan2(v[1], v[0]) if forward else 0.0
    alpha_a = math.atan2(v[2], v[0]) if forward else 0.0
    chi_d = pi_h - math.atan(e / look_h)
    gamma_d = pi_v - math.atan(h / look_v)
    along = math.copysign(math.sqrt(dot(v, v)), v[0])  # the speed, signed by the surge
    return u_d, speed_dot, along, -(gamma_d - alpha_a), -pi_v_dot, chi_d - beta, pi_h_dot, seh


@njit
def los(P, X, t, ref, p, R, v, w):
    """``LosPid.compute``: P's constants are Delta_h, Delta_v, U_a, Delta_s, the speed and angle bands,
    m11 and the gains (3 x 3, rows (Kp, Kd, Ki) of surge, pitch, yaw); X is (t of the last call,
    NaN before the first; the three integrals)."""
    prm, M, Minv, g1, J, Jinv, k = vehicle_of(P)
    speed_band, angle_band, m11 = P[k + 4], P[k + 5], P[k + 6]
    g = matrix(P, k + 7, 3, 3)
    dt = 0.0 if math.isnan(X[0]) else t - X[0]
    X[0] = t
    u_d, u_d_dot, along, theta_d, theta_d_dot, psi_d, psi_d_dot, _ = los_guidance(P[k:k + 4], ref, p, v)
    # geometry.rot_to_euler's ZYX angles in libm's scalar math
    phi, theta, psi = math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))), \
        math.atan2(R[1, 0], R[0, 0])
    q, r = w[1], w[2]  # ZYX Euler rates from the body rates (q, r)
    theta_dot = q * math.cos(phi) - r * math.sin(phi)
    psi_dot = (q * math.sin(phi) + r * math.cos(phi)) / max(math.cos(theta), 1e-3)
    err = np.empty(3)
    err[0], err[1], err[2] = along - u_d, _ssa(theta - theta_d), _ssa(psi - psi_d)
    err_dot = np.empty(3)
    err_dot[0], err_dot[1], err_dot[2] = 0.0, theta_dot - theta_d_dot, psi_dot - psi_d_dot
    tau = np.empty(3)
    for i in range(3):
        band = speed_band if i == 0 else angle_band
        X[1 + i] += dt * (err[i] if abs(err[i]) < band else 0.0)
        tau[i] = -g[i, 0] * err[i] - g[i, 1] * err_dot[i] - g[i, 2] * X[1 + i]
    v_d = np.zeros(3)
    v_d[0] = u_d
    tau[0] += m11 * u_d_dot - forces_v(prm, v_d, R)[0][0]
    return tau


@njit
def step(kind, P, X, t, ref, p, R, v, w):
    """The generalised inputs [u1, u2] of the baseline ``kind`` (``KINDS``) at one control step."""
    P, X, ref, p, R, v, w = borrowed((P, X, ref, p, R, v, w))  # held by the caller: no reference counts
    if kind == LOOKAHEAD:
        return lookahead(P, t, ref, p, R, v, w)
    if kind == GEOMETRIC:
        return geometric(P, t, ref, p, R, v, w)
    return los(P, X, t, ref, p, R, v, w)
