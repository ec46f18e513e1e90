"""A quadrotor as the paper's class (2): collective thrust along body z, three body torques.

Section 3 specialised (docs/paper-notes.md, Q-notes), in MuJoCo's z-up frame:

    M = m I3,  J (3 x 3, from the MJCF),  g1 = e3,  G2 = I3;  every angular axis is actuated
    f_v1(v, R) = -d_v v - m g R' e3,   f_v2 = 0,   f_w = -d_w w

M = m I makes Gamma of eq. (4) vanish, so B = [e3, m S(delta)] is a constant 3 x 4 matrix: the
wide B of Section 3, with alpha = B'(B B')^-1 (...). B is full rank iff e3 is outside the range
of S(delta), the plane orthogonal to delta, that is iff delta3 != 0: delta must have a component
along the thrust axis, as the hovercraft's delta lies along its thrust axis.

The drag is MuJoCo's inertia-box fluid model (``mj_inertiaBoxFluidModel`` in engine_passive.c):
its Stokes terms are linear and isotropic, -3 pi d mu v and -pi d^3 mu w, with d the mean side of
the body's equivalent inertia box. Its quadratic terms (``opt.density`` > 0, as in Menagerie's
Crazyflie at 1.225 kg/m^3) are not in the nominal model: a mismatch the law must tolerate.

Thrust: the unsaturated paper setting lets u1 and the rotor thrusts take either sign, a model
assumption; real rotors cannot push, and ``actuator_limits = true`` keeps them in [0, max].
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..support._jit import njit
from ..errors import ConfigError
from ..support.linalg import eye_times_to
from .base import VehicleModel, actuator_map, actuator_wrenches, mass_matrix, reference_configuration, scaled

#: (n, n_w, n_a) of ``mjtrack.vehicles.slot``: every axis actuated.
DIMS = (3, 3, 3)
#: Layout of the parameter vector the compiled forces read.
PARAMS = ("m", "g", "d_v", "d_w")


@njit
def forces_v_to(fv1, fv2, prm, v, R):
    """(f_v1, f_v2) = (-d_v v - m g R'e3, 0): Stokes drag and weight; nothing linear in w."""
    for i in range(3):
        fv1[i] = -prm[2] * v[i] - (prm[0] * prm[1]) * R[2, i]
        for j in range(3):
            fv2[i, j] = 0.0


@njit
def forces_w_to(fw, prm, v, w, R):
    """f_w = -d_w w: the Stokes drag torque."""
    for i in range(3):
        fw[i] = -prm[3] * w[i] + v[0] * 0.0


@njit
def damping_to(D, prm, v):
    """D(v) = d_v I (Section 5's form of h keeps -d_v phi as damping)."""
    eye_times_to(D, prm[2] + v[0] * 0.0)


@njit
def angular_damping_to(Dw, prm, v, w):
    """D_w = d_w I."""
    eye_times_to(Dw, prm[3] + v[0] * 0.0)


def stokes_drag(mass: float, inertia: np.ndarray, viscosity: float) -> tuple[float, float]:
    """(d_v, d_w) of MuJoCo's inertia-box model for a body of ``mass`` and principal ``inertia``.

    The equivalent box has sides sqrt(6 (I_j + I_k - I_i) / m); d is their mean, and the Stokes
    force and torque are -3 pi d mu v and -pi d^3 mu w (``tests/test_quadrotor.py`` checks both
    against MuJoCo's qfrc_fluid).
    """
    I = np.asarray(inertia, float)
    box = np.sqrt(np.maximum(1e-15, I.sum() - 2.0 * I) / mass * 6.0)
    d = box.mean()
    return 3.0 * np.pi * d * viscosity, np.pi * d**3 * viscosity


class Quadrotor(VehicleModel):
    """A rigid body on a free joint with a thrust along body z and three body torques.

    Parameters
    ----------
    m : float
        Mass (kg).
    J : ndarray (3, 3)
        Inertia about the centre of mass, body axes (kg m^2).
    g : float
        Gravity (m/s^2), along -z.
    d_v, d_w : float
        Linear (N s/m) and rotational (N m s) drag.
    actuators : ActuatorMap
        Rotor thrusts (or thrust and moment commands) -> (u1, u2).
    """

    name = "quadrotor"
    dim = 3
    MISMATCH_KEYS = ("mass_scale", "inertia_scale", "drag_scale")
    SCALES = {"mass_scale": ("m",), "inertia_scale": ("J",), "drag_scale": ("d_v", "d_w")}

    def __init__(self, m, J, g, d_v, d_w, actuators):
        self.params = {"m": float(m), "J": np.asarray(J, float), "g": float(g), "d_v": float(d_v), "d_w": float(d_w)}
        self.M = self.params["m"] * np.eye(3)
        self.J = self.params["J"].copy()
        self.g1 = np.array([0.0, 0.0, 1.0])
        self.G2 = np.eye(3)
        self.actuated = (0, 1, 2)
        self.actuators = actuators
        self.prm = np.array([self.params[k] for k in PARAMS])

    def check_delta(self, delta, speed_max):
        """B = [e3, m S(delta)] is full rank iff delta3 != 0 (exact: B is constant)."""
        if delta[2] == 0.0:
            raise ConfigError("controller.delta", "B = [e3, m S(delta)] is singular: delta needs a component along "
                                                  f"the thrust axis e3 (delta3 != 0), got {list(map(float, delta))}")

    def perturbed(self, **scales):
        p = scaled(self.params, scales, self.SCALES)
        return Quadrotor(p["m"], p["J"], p["g"], p["d_v"], p["d_w"], self.actuators)

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel) -> "Quadrotor":
        """Read m, J, gravity, the Stokes drag and the actuator layout from a compiled quadrotor model.

        Any actuator layout works whose wrenches are thrust along body z and body torques and
        map one-to-one onto (u1, u2): four rotors at sites, or Menagerie's Crazyflie 2 (one
        body-thrust motor and three moment motors at one site, negative gears).
        """
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if model.njnt != 1 or len(free) != 1 or model.nv != 6:
            raise ConfigError("vehicle", "a quadrotor needs exactly one free joint and no other joints")
        body = int(model.jnt_bodyid[free[0]])
        if [i for i in range(model.nbody) if model.body_rootid[i] == body] != [body]:
            raise ConfigError("vehicle", "a quadrotor must be one rigid body (child bodies would each get their own drag)")
        data = reference_configuration(model)
        Mq = mass_matrix(model, data)
        m = Mq[0, 0]
        if np.abs(Mq[:3, 3:]).max() > 1e-9 * m or not np.allclose(Mq[:3, :3], m * np.eye(3)):
            raise ConfigError("vehicle", "the quadrotor's body origin must be its centre of mass")
        J = Mq[3:, 3:]
        gvec = model.opt.gravity
        if np.abs(gvec[:2]).max() > 0 or gvec[2] > 0 or model.body_gravcomp[body] != 0:
            raise ConfigError("vehicle", "the quadrotor model expects gravity along -z (or none) and no gravcomp")
        if np.any(model.geom_fluid[:, 0] > 0):
            raise ConfigError("vehicle", 'fluidshape="ellipsoid" is not in the quadrotor\'s nominal model (its drag is '
                                         "MuJoCo's inertia-box model)")
        # The Stokes terms are isotropic, so the inertia box's orientation (body_iquat) does not matter.
        d_v, d_w = stokes_drag(m, model.body_inertia[body], model.opt.viscosity)
        wrench = actuator_wrenches(model, data)
        if model.nu != 4:
            raise ConfigError("vehicle", f"a quadrotor needs 4 actuators that map onto (thrust along body z, 3 body "
                                         f"torques); this MJCF has {model.nu}")
        acts = actuator_map(model, wrench, 3, np.array([0.0, 0.0, 1.0]), torque_rows=[0, 1, 2])
        return cls(m, J, -gvec[2], d_v, d_w, acts)
