"""The class's equations of motion (2a)-(2b) for Python callers (the ODE plant, the analyses).

Each call runs the compiled (2a)-(2b) of ``mjtrack.vehicles.equations`` specialised to the
model's own forces module (``VehicleModel.forces``), so the plant and the law share one source.
"""

from __future__ import annotations

import numpy as np


def vehicle_v_dot(model, v, w, R, u1):
    """dv/dt from (2a) for a vehicle model; the law's compiled copy."""
    return model.forces.v_dot(model.prm, model.M, model.inverse("M"), model.g1, v, w, R, float(u1))


def vehicle_w_dot(model, v, w, R, u2):
    """dw/dt from (2b): J^-1 (-S(v) M v - S(w) J w + f_w + G2 u2)."""
    return model.inverse("J") @ (model.forces.torque_drift(model.prm, model.M, model.J, v, w, R) + model.G2 @ u2)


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
