"""The vector field of the paper's (1)-(2) in a plant's state y = (qpos, v, w), compiled (a template).

The scipy-integrated plants (``OdePlant``, ``ContinuousPlant``) call it at every evaluation of their
integrator: DOP853 and LSODA evaluate it hundreds of thousands of times a run, where numpy's dispatch
on 3-vectors cost a quarter of a millisecond each. It is (1) for qpos (the layout's kinematics) and
``mjtrack.vehicles.equations``'s (2a)-(2b) for v and w, specialised to the plant's own vehicle
(``mjtrack.specialise``), in a steady uniform current as ``mjtrack.vehicles.dynamics.accelerations``
says: the fluid sees v_r = v - R' current, and (2a) needs -M^-1 M_RB (w x R' current) beside it.

``closed_loop_dot`` is ``ContinuousPlant``'s whole right side, the law's control step and then (1)-(2),
in one compiled call; its copy binds the law's imports to the controller's nominal vehicle
(``specialise.closed_loop``), and (1)-(2) to the plant's true one.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..control.kernel import unpack  # mjtrack: specialise
from ..geometry import quat_dot, quat_to_rot
from ..hotloop import control_step_of  # mjtrack: specialise
from ..linalg import mv
from ..scratch import borrowed, matrix
from ..vehicles.block import vehicle_block, vehicle_of
from ..vehicles.equations import torque_drift, v_dot  # mjtrack: specialise


@njit
def rotation(layout, qpos):
    """R from qpos: the planar layout's yaw (layout 0) or the free joint's normalised quaternion (1)."""
    if layout == 0:
        c, s = np.cos(qpos[2]), np.sin(qpos[2])
        R = np.empty((2, 2))
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
        return R
    q = qpos[3:7] / np.sqrt(qpos[3] ** 2 + qpos[4] ** 2 + qpos[5] ** 2 + qpos[6] ** 2)
    return quat_to_rot(q)


@njit
def qvel_of(layout, nq, y):
    """MuJoCo's qvel (world-frame p', body-frame w) at y, for the law's read of the state."""
    n = 2 if layout == 0 else 3
    R = rotation(layout, y[:nq])
    out = np.empty(y.shape[0] - nq)
    out[:n] = mv(R, y[nq:nq + n])
    out[n:] = y[nq + n:]
    return out


@njit
def state_dot(layout, nq, prm, M, Minv, g1, J, Jinv, G2, Mrb, current, has_current, y, u):
    """dy/dt at y under the input u = (u1, u2); ``current`` (world axes) acts where ``has_current``."""
    n = 2 if layout == 0 else 3
    qpos, v, w = y[:nq], y[nq:nq + n], y[nq + n:]
    R = rotation(layout, qpos)
    u2 = u[1:]
    if has_current:
        vc = np.empty(n)
        for i in range(n):  # R' current
            vc[i] = 0.0
            for k in range(n):
                vc[i] += R[k, i] * current[k]
        vr = v - vc
        wxvc = np.empty(n)
        if n == 3:
            wxvc[0] = w[1] * vc[2] - w[2] * vc[1]
            wxvc[1] = w[2] * vc[0] - w[0] * vc[2]
            wxvc[2] = w[0] * vc[1] - w[1] * vc[0]
        else:  # planar: w is the yaw rate about z
            wxvc[0], wxvc[1] = -w[0] * vc[1], w[0] * vc[0]
        vd = v_dot(prm, M, Minv, g1, vr, w, R, u[0]) - mv(Minv, mv(Mrb, wxvc))
        wd = mv(Jinv, torque_drift(prm, M, J, vr, w, R) + mv(G2, u2))
    else:
        vd = v_dot(prm, M, Minv, g1, v, w, R, u[0])
        wd = mv(Jinv, torque_drift(prm, M, J, v, w, R) + mv(G2, u2))
    out = np.empty(y.shape[0])
    out[:n] = mv(R, v)
    if layout == 0:
        out[n:nq] = w
    else:
        out[n:nq] = quat_dot(qpos[3:7], w)
    out[nq:nq + n] = vd
    out[nq + n:] = wd
    return out


#: ``closed_loop_dot``'s integer constants, by index: the layout, len(qpos), the inputs u2 (G2's columns),
#: the actuators, whether commands are clipped, and whether a current flows.
LAYOUT, NQ, NU2, NACT, CLIP, HAS_CURRENT = range(6)


def closed_loop_constants(vehicle, layout: int, nq: int, current, has_current: bool, A, Ainv, lo, hi,
                          clip: bool) -> tuple[np.ndarray, np.ndarray]:
    """(K, Ki): ``closed_loop_dot``'s constants, the true ``vehicle``'s block (``vehicles.block``) then G2,
    M_RB, the current and the actuator map, as one float and one int array (numba's dispatch costs per
    argument, at every one of LSODA's evaluations)."""
    Ki = np.array([layout, nq, vehicle.G2.shape[1], A.shape[1], int(clip), int(has_current)], dtype=np.int64)
    K = np.concatenate([vehicle_block(vehicle), *(np.ravel(np.asarray(a, dtype=float)) for a in
                                                  (vehicle.G2, vehicle.rigid_mass, current, A, Ainv, lo, hi))])
    return K, Ki


@njit
def closed_loop_dot(C, I, K, Ki, ref, y, ctrl, u_max):
    """dy/dt of (1)-(2) closed through the law at y, with p_d and its derivatives ``ref``: ``hotloop``'s
    control step (its clip and fixed point included) on the state y holds, then ``state_dot``; the commands go
    into ``ctrl`` and |u| into ``u_max``, as the control step's do. One compiled call per evaluation."""
    C, I, K, Ki, ref, y, ctrl, u_max = borrowed((C, I, K, Ki, ref, y, ctrl, u_max))
    layout, nq, nu2, nact = Ki[LAYOUT], Ki[NQ], Ki[NU2], Ki[NACT]
    prm, M, Minv, g1, J, Jinv, k = vehicle_of(K)
    n, nw, nin = M.shape[0], J.shape[0], 1 + nu2
    G2 = matrix(K, k, nw, nu2)
    k += nw * nu2
    Mrb = matrix(K, k, n, n)
    k += n * n
    current = K[k:k + n]
    k += n
    A, Ainv = matrix(K, k, nin, nact), matrix(K, k + nin * nact, nact, nin)
    k += 2 * nin * nact
    lo, hi = K[k:k + nact], K[k + nact:k + 2 * nact]
    u, _ = control_step_of(unpack(C, I), layout, A, Ainv, lo, hi, Ki[CLIP] != 0, ref, y[:nq], qvel_of(layout, nq, y),
                           ctrl, u_max)
    return state_dot(layout, nq, prm, M, Minv, g1, J, Jinv, G2, Mrb, current, Ki[HAS_CURRENT] != 0, y, u)
