"""The vector field of the paper's (1)-(2) in a plant's state y = (qpos, v, w), compiled (a template).

The scipy-integrated plants (``OdePlant``, ``ContinuousPlant``) call it at every evaluation of their
integrator: DOP853 and LSODA evaluate it hundreds of thousands of times a run, where numpy's dispatch
on 3-vectors cost more than the arithmetic. It is (1) for qpos (the layout's kinematics) and
``mjtrack.vehicles.equations``'s (2a)-(2b) for v and w, specialised to the plant's own vehicle
(``mjtrack.support.specialise``), in a steady uniform current as ``mjtrack.vehicles.dynamics.accelerations``
says: the fluid sees v_r = v - R' current, and (2a) needs -M^-1 M_RB (w x R' current) beside it.

The closed loop's right side, the law's control step and then this field, is ``mjtrack.sim.closedflow``'s.
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from ..support.geometry import quat_dot, quat_to_rot
from ..support.linalg import mv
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
