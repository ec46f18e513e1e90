"""The paper's class of vehicles as compiled code: each vehicle's forces under an integer kind, and (2a)-(2b).

The law (``mjtrack.control.kernel``) and the ODE plant reach a vehicle's forces through
``vehicle_forces``, ``vehicle_damping`` and ``vehicle_angular_damping``. Compiled code cannot call a
Python method, and a jitted function passed as an argument is never cached by numba and costs
about 9 us per call from Python, so each vehicle registers its compiled force functions here under
an integer kind. This switch is the one place outside a vehicle's own module that a new vehicle
touches (docs/adding-a-vehicle.md).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..geometry import moment_cross, omega_cross
from ..linalg import mv
from . import auv as _auv
from . import hovercraft as _hovercraft

#: Vehicle name -> kind used by the compiled dispatch below. A new vehicle adds one entry and one branch.
KINDS = {"hovercraft": 0, "auv": 1, "auv_diagonal": 2}


@njit
def vehicle_forces(kind, prm, v, w, R):
    """(f_v1, f_v2, f_w) of the registered vehicle ``kind``."""
    if kind == 0:
        fv1, fv2 = _hovercraft.forces_v(prm, v, R)
        return fv1, fv2, _hovercraft.forces_w(prm, v, w, R)
    if kind == 1:
        fv1, fv2 = _auv.forces_v(prm, v, R)
        return fv1, fv2, _auv.forces_w(prm, v, w, R)
    if kind == 2:
        fv1, fv2 = _auv.diagonal_forces_v(prm, v, R)
        return fv1, fv2, _auv.diagonal_forces_w(prm, v, w, R)
    raise ValueError("unknown vehicle kind")


@njit
def vehicle_damping(kind, prm, v):
    """D(v) of the registered vehicle ``kind`` (Section 5's form of h)."""
    if kind == 0:
        return _hovercraft.damping(prm, v)
    if kind == 1:
        return _auv.damping(prm, v)
    if kind == 2:
        return _auv.diagonal_damping(prm, v)
    raise ValueError("unknown vehicle kind")


@njit
def vehicle_angular_damping(kind, prm, v, w):
    """D_w(v, w) of the registered vehicle ``kind``: the damping part of f_w is -D_w w (Section 5's u2)."""
    if kind == 0:
        return _hovercraft.angular_damping(prm, v, w)
    if kind == 1:
        return _auv.angular_damping(prm, v, w)
    if kind == 2:
        return _auv.diagonal_angular_damping(prm, v, w)
    raise ValueError("unknown vehicle kind")


@njit
def torque_drift(kind, prm, M, J, v, w, R):
    """-S(v) M v - S(w) J w + f_w: the right side of (2b) without G2 u2 (N3)."""
    _, _, fw = vehicle_forces(kind, prm, v, w, R)
    return -moment_cross(v, mv(M, v)) - moment_cross(w, mv(J, w)) + fw


@njit
def v_dot(kind, prm, M, Minv, g1, v, w, R, u1):
    """dv/dt from (2a)."""
    fv1, fv2, _ = vehicle_forces(kind, prm, v, w, R)
    return mv(Minv, -omega_cross(w, mv(M, v)) + fv1 + mv(fv2, w) + g1 * u1)


# --- the same equations for Python callers (the ODE plant, the analyses) ---------------------


def vehicle_v_dot(model, v, w, R, u1):
    """dv/dt from (2a) for a vehicle model; the law's compiled copy."""
    return v_dot(KINDS[model.name], model.prm, model.M, model.inverse("M"), model.g1, v, w, R, float(u1))


def vehicle_w_dot(model, v, w, R, u2):
    """dw/dt from (2b): J^-1 (-S(v) M v - S(w) J w + f_w + G2 u2)."""
    return model.inverse("J") @ (torque_drift(KINDS[model.name], model.prm, model.M, model.J, v, w, R) + model.G2 @ u2)


def accelerations(model, v, w, R, u, current=None) -> tuple[np.ndarray, np.ndarray]:
    """(dv/dt, dw/dt) of ``model`` from (2), optionally in a steady uniform current (world axes).

    In a current the fluid forces, added-mass terms included, see the relative velocity
    v_r = v - R' current, as in MuJoCo's fluid model with ``opt.wind``; the rigid body's
    own -S(w) M_RB v sees v. Evaluating (2) at v_r therefore needs one correction,
    -M^-1 M_RB (w x R' current), and (2b) none (its -S(v) M v is the fluid's Munk moment).
    """
    u = np.asarray(u, float)
    if current is None:
        return vehicle_v_dot(model, v, w, R, u[0]), vehicle_w_dot(model, v, w, R, u[1:])
    vc = R.T @ np.asarray(current, float)[: model.dim]
    vr = v - vc
    if model.dim == 3:
        wxvc = np.cross(w, vc)
    else:  # planar: w is the yaw rate about z
        wxvc = w[0] * np.array([-vc[1], vc[0]])
    return (vehicle_v_dot(model, vr, w, R, u[0]) - model.inverse("M") @ (model.rigid_mass @ wxvc),
            vehicle_w_dot(model, vr, w, R, u[1:]))
