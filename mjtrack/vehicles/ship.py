"""An underactuated surface vessel (CyberShip II) as the paper's class (2), planar, with Gamma != 0.

The ship model of Pettersen and Nijmeijer (the paper's refs [18, 19]), in body axes:

    m11 u' - m22 v r + d11(u) u = tau_u
    m22 v' + m11 u r + d22(v) v = 0
    m33 r' - (m11 - m22) u v + d33(r) r = tau_r

is the class (2) with M = diag(m11, m22), J = m33, g1 = (1, 0)', G2 = 1,
f_v1 = -D(v) v with D(v) = diag(d11 + q11 |u|, d22 + q22 |v|), f_v2 = 0 and
f_w = -(d33 + q33 |r|) r: the class's own -S(w) M v and Munk moment -S(v) M v are the
Coriolis terms above (docs/paper-notes.md, S1). m11 != m22, so Gamma of eq. (4),
S(M a) - M S(a), is nonzero and B = [[1, b1], [0, -(m11 delta1 + (m11 - m22) a1)]] varies
with a = R' p_d' (S2).

|x| is written sqrt(x x), so that the law's complex step passes through.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..support._jit import njit
from ..errors import ConfigError
from ..support.linalg import eye_times_to
from .base import (VehicleModel, actuator_map, actuator_wrenches, check_planar_joints, check_surge_bound,
                   hull_hydrodynamics, mass_matrix, reference_configuration, scaled)

#: (n, n_w, n_a) of ``mjtrack.vehicles.slot``: planar, yaw actuated.
DIMS = (2, 1, 1)
#: Layout of the parameter vector the compiled forces read: linear, then quadratic damping (surge, sway, yaw).
PARAMS = ("d11", "d22", "d33", "q11", "q22", "q33")


@njit
def damping_to(D, prm, v):
    """D(v) = diag(d11 + q11 |u|, d22 + q22 |v|): f_v1 = -D(v) v."""
    D[0, 1] = D[1, 0] = v[0] * 0.0
    D[0, 0] = prm[0] + prm[3] * np.sqrt(v[0] * v[0])
    D[1, 1] = prm[1] + prm[4] * np.sqrt(v[1] * v[1])


@njit
def angular_damping_to(Dw, prm, v, w):
    """D_w = d33 + q33 |r|: f_w = -D_w r."""
    eye_times_to(Dw, prm[2] + prm[5] * np.sqrt(w[0] * w[0]) + v[0] * 0.0)


@njit
def forces_v_to(fv1, fv2, prm, v, R):
    """(f_v1, f_v2) = (-D(v) v, 0): hull damping; nothing linear in r (Assumption 1)."""
    fv1[0] = -(prm[0] + prm[3] * np.sqrt(v[0] * v[0])) * v[0]
    fv1[1] = -(prm[1] + prm[4] * np.sqrt(v[1] * v[1])) * v[1]
    fv2[0, 0] = fv2[1, 0] = 0.0


@njit
def forces_w_to(fw, prm, v, w, R):
    """f_w = -(d33 + q33 |r|) r."""
    fw[0] = -(prm[2] + prm[5] * np.sqrt(w[0] * w[0]) + v[0] * 0.0) * w[0]


class Ship(VehicleModel):
    """A planar hull on slides x, y and a yaw hinge, with a surge force and a yaw moment.

    Parameters
    ----------
    m, Iz : float
        Rigid-body mass (kg) and yaw inertia (kg m^2).
    added_mass, linear_damping, quadratic_damping : array_like (3,)
        Surge, sway and yaw: -X_u', -Y_v', -N_r'; -X_u, -Y_v, -N_r; -X_|u|u, -Y_|v|v, -N_|r|r.
    actuators : ActuatorMap
        (tau_u, tau_r) -> (u1, u2).
    """

    name = "ship"
    dim = 2
    MISMATCH_KEYS = ("mass_scale", "inertia_scale", "added_mass_scale", "damping_scale")
    SCALES = {"mass_scale": ("m",), "inertia_scale": ("Iz",), "added_mass_scale": ("added_mass",),
              "damping_scale": ("linear_damping", "quadratic_damping")}

    def __init__(self, m, Iz, added_mass, linear_damping, quadratic_damping, actuators):
        self.params = {"m": float(m), "Iz": float(Iz), "added_mass": np.asarray(added_mass, float),
                       "linear_damping": np.asarray(linear_damping, float),
                       "quadratic_damping": np.asarray(quadratic_damping, float)}
        p = self.params
        self.M = np.diag(p["m"] + p["added_mass"][:2])
        self.J = np.array([[p["Iz"] + p["added_mass"][2]]])
        self.g1 = np.array([1.0, 0.0])
        self.G2 = np.eye(1)
        self.actuated = (0,)
        self.actuators = actuators
        self.prm = np.concatenate((p["linear_damping"], p["quadratic_damping"]))

    @property
    def rigid_mass(self) -> np.ndarray:
        """m I: the hull's own mass, without the added mass."""
        return self.params["m"] * np.eye(2)

    def check_delta(self, delta, speed_max):
        """det B = -(m11 delta1 + (m11 - m22) a1) with |a1| <= |p_d'|: it cannot vanish if
        m11 |delta1| > |m11 - m22| max |p_d'| (paper-notes S2)."""
        m11, m22 = np.diag(self.M)
        check_surge_bound(self.M, delta, speed_max, abs(m11 - m22), "|m11 - m22|")

    def perturbed(self, **scales):
        p = scaled(self.params, scales, self.SCALES)
        return Ship(p["m"], p["Iz"], p["added_mass"], p["linear_damping"], p["quadratic_damping"], self.actuators)

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel) -> "Ship":
        """Read the rigid body, the hull's hydrodynamics (``mjtrack.hull.*``) and the actuators."""
        check_planar_joints(model, "ship")
        hull = hull_hydrodynamics(model)
        if hull is None:
            raise ConfigError("vehicle", "a ship needs <numeric name=\"mjtrack.hull.added_mass\"> and the two damping "
                                         "numerics (models/ship.xml)")
        if np.any(model.dof_damping != 0):
            raise ConfigError("vehicle", "a ship's damping is its hull's (mjtrack.hull.*), not joint damping, which "
                                         "acts along world axes on the slides")
        data = reference_configuration(model)
        Mq = mass_matrix(model, data)
        if not np.allclose(Mq, np.diag(np.diag(Mq)), atol=1e-12) or Mq[0, 0] != Mq[1, 1]:
            raise ConfigError("vehicle", "the ship's centre of mass must sit on the yaw axis")
        acts = actuator_map(model, actuator_wrenches(model, data), 2, np.array([1.0, 0.0]), torque_rows=[0])
        return cls(Mq[0, 0], Mq[2, 2], hull["added_mass"], hull["linear_damping"], hull["quadratic_damping"], acts)
