"""The class's equations of motion (2a)-(2b), compiled: a template specialised per vehicle.

    M v'  = -S(w) M v + f_v1(v, R) + f_v2(v, R) w + g1 u1            (2a)
    J w'  = -S(v) M v - S(w) J w + f_w(v, w, R) + G2 u2               (2b, the Munk term as N3 reads it)

The vehicle's forces come from ``mjtrack.vehicles.slot``; ``mjtrack.support.specialise`` binds them to one
vehicle's module. Python callers use ``mjtrack.vehicles.dynamics``, and the forces as new arrays
(``forces_v``, ``forces_w``, ``damping``, ``angular_damping``: ``VehicleModel.forces`` is this
module specialised to the model), where the slot's write into given ones.
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from ..support.linalg import row_dot
from .slot import DIMS, angular_damping_to, damping_to, forces_v_to, forces_w_to  # mjtrack: specialise


@njit
def forces_v(prm, v, R):
    """(f_v1, f_v2) as new arrays, in the dtype of v and R (``forces_v_to``)."""
    n, nw, _ = DIMS
    z = v[0] * R[0, 0] * 0.0
    fv1, fv2 = np.full(n, z), np.full((n, nw), z)
    forces_v_to(fv1, fv2, prm, v, R)
    return fv1, fv2


@njit
def forces_w(prm, v, w, R):
    """f_w as a new array, in the dtype of v, w and R (``forces_w_to``)."""
    fw = np.full(DIMS[1], v[0] * w[0] * R[0, 0] * 0.0)
    forces_w_to(fw, prm, v, w, R)
    return fw


@njit
def damping(prm, v):
    """D(v) as a new array, in v's dtype (``damping_to``)."""
    D = np.full((DIMS[0], DIMS[0]), v[0] * 0.0)
    damping_to(D, prm, v)
    return D


@njit
def angular_damping(prm, v, w):
    """D_w as a new array, in the dtype of v and w (``angular_damping_to``)."""
    Dw = np.full((DIMS[1], DIMS[1]), v[0] * w[0] * 0.0)
    angular_damping_to(Dw, prm, v, w)
    return Dw


@njit
def torque_drift(prm, M, J, v, w, R):
    """-S(v) M v - S(w) J w + f_w: the right side of (2b) without G2 u2 (N3)."""
    return torque_drift_to(np.full(w.shape[0], v[0] * w[0] * 0.0), prm, M, J, v, w, R)


@njit
def torque_drift_to(out, prm, M, J, v, w, R):
    """``torque_drift`` written into ``out``, which holds f_w first: no allocation.

    The sums run in the order ``linalg.mv`` and ``geometry.cross3`` take, so the two agree to the bit.
    """
    forces_w_to(out, prm, v, w, R)  # f_w, each entry read once below where it is replaced
    if v.shape[0] == 2:  # v x M v is a moment about z; two planar rates are parallel, so w x J w = 0
        a0, a1 = row_dot(M, 0, v), row_dot(M, 1, v)
        out[0] = -(v[0] * a1 - v[1] * a0) + out[0]
        return out
    a0, a1, a2 = row_dot(M, 0, v), row_dot(M, 1, v), row_dot(M, 2, v)
    b0, b1, b2 = row_dot(J, 0, w), row_dot(J, 1, w), row_dot(J, 2, w)
    out[0] = -(v[1] * a2 - v[2] * a1) - (w[1] * b2 - w[2] * b1) + out[0]
    out[1] = -(v[2] * a0 - v[0] * a2) - (w[2] * b0 - w[0] * b2) + out[1]
    out[2] = -(v[0] * a1 - v[1] * a0) - (w[0] * b1 - w[1] * b0) + out[2]
    return out


@njit
def v_dot(prm, M, Minv, g1, v, w, R, u1):
    """dv/dt from (2a)."""
    fv1, fv2 = forces_v(prm, v, R)
    return v_dot_with(M, Minv, g1, v, w, fv1, fv2, u1)


@njit
def v_dot_with(M, Minv, g1, v, w, fv1, fv2, u1):
    """dv/dt from (2a) with the forces f_v1, f_v2 at (v, R) already evaluated (the law has them)."""
    return v_dot_to(np.full(v.shape[0], v[0] * w[0] * 0.0), M, Minv, g1, v, w, fv1, fv2, u1)


@njit
def v_dot_to(out, M, Minv, g1, v, w, fv1, fv2, u1):
    """``v_dot_with`` written into ``out``, without temporaries (the law's complex step takes it every call).

    M^-1 (-S(w) M v + f_v1 + f_v2 w + g1 u1), summed in ``v_dot_with``'s former order, to the bit.
    """
    if v.shape[0] == 2:  # S(w) x = (-w x1, w x0) for a planar rate
        a0, a1 = row_dot(M, 0, v), row_dot(M, 1, v)
        f0 = w[0] * a1 + fv1[0] + row_dot(fv2, 0, w) + g1[0] * u1
        f1 = -(w[0] * a0) + fv1[1] + row_dot(fv2, 1, w) + g1[1] * u1
        out[0] = Minv[0, 0] * f0 + Minv[0, 1] * f1
        out[1] = Minv[1, 0] * f0 + Minv[1, 1] * f1
        return out
    a0, a1, a2 = row_dot(M, 0, v), row_dot(M, 1, v), row_dot(M, 2, v)
    f0 = -(w[1] * a2 - w[2] * a1) + fv1[0] + row_dot(fv2, 0, w) + g1[0] * u1
    f1 = -(w[2] * a0 - w[0] * a2) + fv1[1] + row_dot(fv2, 1, w) + g1[1] * u1
    f2 = -(w[0] * a1 - w[1] * a0) + fv1[2] + row_dot(fv2, 2, w) + g1[2] * u1
    for i in range(3):
        out[i] = Minv[i, 0] * f0 + Minv[i, 1] * f1 + Minv[i, 2] * f2
    return out
