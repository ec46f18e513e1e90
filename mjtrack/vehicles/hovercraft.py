"""The Caltech MVWT hovercraft of Section 5.1, as the paper's class (2).

Section 5.1 specialised from Section 3 (derivation in docs/paper-notes.md):

    M = m I2,  J = J,  g1 = (1, 0)',  G2 = 1,
    f_v1(v, R) = -D_v v  with D_v = d_v I2,   f_v2 = 0,   f_w = -d_w w.

Because M = m I, Gamma of eq. (4) vanishes and B = [g1, S(M delta)]
= [[1, m delta2], [0, -m delta1]] is constant; it is singular iff delta1 = 0.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..support._jit import njit
from ..support.linalg import eye_times_to
from ..errors import ConfigError
from .base import (ActuatorMap, VehicleModel, actuator_map, actuator_wrenches, check_planar_joints, mass_matrix,
                   reference_configuration, scaled)


#: (n, n_w, n_a) of ``mjtrack.vehicles.slot``: planar, yaw actuated.
DIMS = (2, 1, 1)
#: Layout of the parameter vector the compiled forces read.
PARAMS = ("m", "J", "d_v", "d_w")


@njit
def forces_v_to(fv1, fv2, prm, v, R):
    """(f_v1, f_v2) = (-d_v v, 0): viscous friction, nothing linear in w (Assumption 1)."""
    for i in range(2):
        fv1[i] = -prm[2] * v[i]
        fv2[i, 0] = 0.0


@njit
def forces_w_to(fw, prm, v, w, R):
    """f_w = -d_w w: rotational friction."""
    fw[0] = -prm[3] * w[0]


@njit
def damping_to(D, prm, v):
    """D(v) with f_v1 = -D(v) v + ...: here D_v = d_v I (Section 5.1)."""
    eye_times_to(D, prm[2] + v[0] * 0.0)


@njit
def angular_damping_to(Dw, prm, v, w):
    """D_w with f_w = -D_w w: here d_w (Section 5.1's u2 leaves -d_w z2 in place)."""
    eye_times_to(Dw, prm[3] + v[0] * 0.0)


class Hovercraft(VehicleModel):
    """Planar vehicle on slides x, y and a yaw hinge, with two fans along body x.

    Parameters
    ----------
    m, J : float
        Mass (kg) and yaw inertia (kg m^2).
    d_v, d_w : float
        Linear (N s/m) and rotational (N m s) viscous friction.
    actuators : ActuatorMap
        (F_s, F_p) -> (u1, u2) = (F_s + F_p, l (F_s - F_p)).
    """

    name = "hovercraft"
    dim = 2
    MISMATCH_KEYS = ("mass_scale", "inertia_scale", "damping_scale")
    SCALES = {"mass_scale": ("m",), "inertia_scale": ("J",), "damping_scale": ("d_v", "d_w")}

    def __init__(self, m: float, J: float, d_v: float, d_w: float, actuators: ActuatorMap):
        self.params = {"m": float(m), "J": float(J), "d_v": float(d_v), "d_w": float(d_w)}
        self.M = m * np.eye(2)
        self.J = np.array([[J]])
        self.g1 = np.array([1.0, 0.0])
        self.G2 = np.eye(1)
        self.actuated = (0,)
        self.actuators = actuators
        self.prm = np.array([self.params[k] for k in PARAMS])

    @property
    def lever_arm(self) -> float:
        """l, half the torque-per-thrust difference of the two fans (m)."""
        return float(self.actuators.A[1, 0] - self.actuators.A[1, 1]) / 2.0

    def perturbed(self, **scales):
        p = scaled(self.params, scales, self.SCALES)
        return Hovercraft(p["m"], p["J"], p["d_v"], p["d_w"], self.actuators)

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel) -> "Hovercraft":
        """Read m, J, d_v, d_w and the fan geometry from a compiled hovercraft model.

        The layout must be slide x, slide y, hinge z on one body whose origin
        is the centre of mass, which makes the joint-space mass matrix
        diag(m, m, J) and joint damping the paper's D_v and d_w.
        """
        check_planar_joints(model, "hovercraft")
        data = reference_configuration(model)
        Mq = mass_matrix(model, data)
        if not np.allclose(Mq, np.diag(np.diag(Mq)), atol=1e-12) or Mq[0, 0] != Mq[1, 1]:
            raise ConfigError("vehicle", "the hovercraft's centre of mass must sit on the yaw axis")
        damping = model.dof_damping
        if damping[0] != damping[1]:
            raise ConfigError("vehicle", "slide damping must be equal on x and y (D_v = d_v I)")
        wrench = actuator_wrenches(model, data)
        acts = actuator_map(model, wrench, 2, np.array([1.0, 0.0]), torque_rows=[0])
        return cls(Mq[0, 0], Mq[2, 2], damping[0], damping[2], acts)
