"""The ellipsoid AUV of Section 5.2 as the paper's class (2), read from the compiled MJCF.

Section 5.2 specialised from Section 3 (docs/paper-notes.md, A-notes), in MuJoCo's z-up frame:

    M = m I + M_A,   J = J_RB + J_A             (M_A, J_A = rho * geom_fluid[6:12])
    g1 = e1 (tau_u),  G2 = [e2, e3] (tau_q, tau_r);  roll is not actuated
    f_v1(v, R) = Kutta lift + drag(v) + R'(0, 0, B - W)
    f_v2(v, R) = -C_M rho V S(v)                 (Magnus lift, w x v, linear in w: Assumption 1)
    f_w(v, w, R) = -drag_ang(w) w + S(r_B) R'(0, 0, B)

The added-mass Coriolis and Munk terms are the class's own -S(w) M v and
-S(v) M v - S(w) J w with the full M and J, so they are not in f.

Hydrodynamics ``"mujoco"`` (the matched case) evaluates MuJoCo's own
ellipsoid-model formulas (``mj_viscousForces`` in engine_passive.c), line for
line, in complex-safe form: |x| is written sqrt(x.x) and MuJoCo's
max(mjMINVAL, .) compares real parts, so the law's complex step passes through.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..support._jit import njit
from ..errors import ConfigError
from ..support.linalg import eye_times_to
from .base import (VehicleModel, actuator_map, actuator_wrenches, check_surge_bound, mass_matrix,
                   reference_configuration, scaled)

#: (n, n_w, n_a) of ``mjtrack.vehicles.slot``: pitch and yaw actuated, roll not.
DIMS = (3, 3, 2)
#: Layout of the parameter vector the compiled forces read.
PARAMS = ("rho", "mu", "a", "b", "c", "C_blunt", "C_slender", "C_angular", "C_kutta", "C_magnus",
          "W", "B", "r_Bx", "r_By", "r_Bz")
MINVAL = 1e-15  # MuJoCo's mjMINVAL


@njit
def _floor(x):
    """MuJoCo's max(mjMINVAL, x), comparing real parts, except at the complex step's own h^2 term.

    The floored quantities are sums of squares of v. A real one is never negative, so a negative
    real part is the law's complex step v + i h v' at v = 0 exactly: -h^2 (...), below the floor
    only through the step. There MuJoCo's max is at a kink (|v| A(v/|v|)), and flooring would
    freeze the projected area and drop its share of alpha-dot (issue 20: u1' 29 % low at rest,
    against a forward difference over 1e-6 to 1e-4 s), so the value passes unfloored. Elsewhere, and
    for every real input (every value the law returns), this is MuJoCo's floor exactly.
    """
    if x.real > MINVAL or x.real < 0.0:
        return x
    return x * 0.0 + MINVAL


@njit
def _drag_coefficient(prm, v):
    """MuJoCo's linear-plus-quadratic drag coefficient: the force is -coef(v) v."""
    rho, mu, a, b, c = prm[0], prm[1], prm[2], prm[3], prm[4]
    Cb, Cs = prm[5], prm[6]
    d_max, d_min = max(a, b, c), min(a, b, c)
    d_mid = a + b + c - d_max - d_min
    A_max = np.pi * d_max * d_mid
    bc, ca, ab = b * c, c * a, a * b
    proj_denom = bc ** 4 * v[0] ** 2 + ca ** 4 * v[1] ** 2 + ab ** 4 * v[2] ** 2
    proj_num = (bc * v[0]) ** 2 + (ca * v[1]) ** 2 + (ab * v[2]) ** 2
    A_proj = np.pi * np.sqrt(proj_denom / _floor(proj_num))
    speed = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    return mu * 3.0 * np.pi * (2.0 / 3.0 * (a + b + c)) + rho * speed * (A_proj * Cb + Cs * (A_max - A_proj))


@njit
def damping_to(D, prm, v):
    """D(v) = coef(v) I: MuJoCo's drag acts along -v (the Kutta lift, orthogonal to v, is not damping)."""
    eye_times_to(D, _drag_coefficient(prm, v))


@njit
def forces_v_to(fv1, fv2, prm, v, R):
    """(f_v1, f_v2): Kutta lift, linear-plus-quadratic drag and net weight; Magnus lift as a matrix on w."""
    rho, a, b, c = prm[0], prm[2], prm[3], prm[4]
    Ck, Cm = prm[8], prm[9]
    W, B = prm[10], prm[11]
    volume = 4.0 / 3.0 * np.pi * a * b * c
    bc, ca, ab = b * c, c * a, a * b
    proj_denom = bc ** 4 * v[0] ** 2 + ca ** 4 * v[1] ** 2 + ab ** 4 * v[2] ** 2
    proj_num = (bc * v[0]) ** 2 + (ca * v[1]) ** 2 + (ab * v[2]) ** 2
    A_proj = np.pi * np.sqrt(proj_denom / _floor(proj_num))
    speed = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    n0, n1, n2 = bc ** 2 * v[0], ca ** 2 * v[1], ab ** 2 * v[2]  # MuJoCo's normal of the projected area
    cos_alpha = proj_num / _floor(speed * proj_denom)
    # Kutta lift ((norm x v) s) x v, drag -coef(v) v and the net weight in body axes, z up: R'(0, 0, B - W).
    # Written in scalars (the law takes this twice a call); the sums run as cross3's and numpy's would.
    s = Ck * rho * cos_alpha * A_proj
    k0, k1, k2 = (n1 * v[2] - n2 * v[1]) * s, (n2 * v[0] - n0 * v[2]) * s, (n0 * v[1] - n1 * v[0]) * s
    drag = _drag_coefficient(prm, v)
    fv1[0] = k1 * v[2] - k2 * v[1] - drag * v[0] + (B - W) * R[2, 0]
    fv1[1] = k2 * v[0] - k0 * v[2] - drag * v[1] + (B - W) * R[2, 1]
    fv1[2] = k0 * v[1] - k1 * v[0] - drag * v[2] + (B - W) * R[2, 2]
    # Magnus: C_M rho V (w x v) = -C_M rho V S(v) w.
    k = Cm * rho * volume
    fv2[0, 0] = fv2[1, 1] = fv2[2, 2] = v[0] * 0.0
    fv2[0, 1], fv2[0, 2] = k * v[2], -k * v[1]
    fv2[1, 0], fv2[1, 2] = -k * v[2], k * v[0]
    fv2[2, 0], fv2[2, 1] = k * v[1], -k * v[0]


@njit
def _angular_drag_coefficient(prm, w):
    """MuJoCo's linear-plus-quadratic angular drag coefficient: the torque is -coef(w) w."""
    rho, mu, a, b, c = prm[0], prm[1], prm[2], prm[3], prm[4]
    Cs, Ca = prm[6], prm[7]
    d_max, d_min = max(a, b, c), min(a, b, c)
    d_mid = a + b + c - d_max - d_min
    I_max = 8.0 / 15.0 * np.pi * d_mid * d_max ** 4
    # each axis' moment, from its own semi-axis and the larger of the other two
    I0 = 8.0 / 15.0 * np.pi * a * max(b, c) ** 4
    I1 = 8.0 / 15.0 * np.pi * b * max(c, a) ** 4
    I2 = 8.0 / 15.0 * np.pi * c * max(a, b) ** 4
    m0 = w[0] * (Ca * I0 + Cs * (I_max - I0))
    m1 = w[1] * (Ca * I1 + Cs * (I_max - I1))
    m2 = w[2] * (Ca * I2 + Cs * (I_max - I2))
    D = 2.0 / 3.0 * (a + b + c)
    return mu * np.pi * D ** 3 + rho * np.sqrt(m0 ** 2 + m1 ** 2 + m2 ** 2)


@njit
def forces_w_to(fw, prm, v, w, R):
    """f_w: angular drag (MuJoCo's linear-plus-quadratic form) and the buoyancy restoring moment."""
    coef = _angular_drag_coefficient(prm, w)
    b0, b1, b2 = buoyancy_moment(prm, R)
    z = v[0] * 0.0
    fw[0] = -coef * w[0] + b0 + z
    fw[1] = -coef * w[1] + b1 + z
    fw[2] = -coef * w[2] + b2 + z


@njit
def buoyancy_moment(prm, R):
    """S(r_B) R'(0, 0, B), the buoyancy's restoring moment, as three scalars (no array)."""
    u0, u1, u2 = R[2, 0] * prm[11], R[2, 1] * prm[11], R[2, 2] * prm[11]  # R'(0, 0, B)
    r0, r1, r2 = prm[12], prm[13], prm[14]  # r_B
    return r1 * u2 - r2 * u1, r2 * u0 - r0 * u2, r0 * u1 - r1 * u0


@njit
def angular_damping_to(Dw, prm, v, w):
    """D_w(w) = coef(w) I, the damping part of f_w (Section 5's u2 leaves -D_w z2 in place)."""
    eye_times_to(Dw, _angular_drag_coefficient(prm, w) + v[0] * 0.0)


class Auv(VehicleModel):
    """Free-floating ellipsoid with surge force and pitch and yaw torques.

    Parameters
    ----------
    m : float
        Rigid-body mass (kg), buoyancy body included.
    J_RB, M_A, J_A : ndarray (3,)
        Principal rigid inertia, added masses and added inertias (body axes).
    hydro : dict
        rho, mu, semi-axes a, b, c and MuJoCo's five fluid coefficients.
    W, B : float
        Weight and buoyancy (N); r_B the centre of buoyancy in body axes (m).
    actuators : ActuatorMap
    """

    name = "auv"
    dim = 3
    MISMATCH_KEYS = ("mass_scale", "inertia_scale", "added_mass_scale", "drag_scale", "buoyancy_scale")
    SCALES = {"mass_scale": ("m", "W"), "inertia_scale": ("J_RB",), "added_mass_scale": ("M_A", "J_A"),
               "drag_scale": ("C_blunt", "C_slender", "C_angular", "C_kutta", "C_magnus", "mu"),
               "buoyancy_scale": ("B",)}

    def __init__(self, m, J_RB, M_A, J_A, hydro: dict, W, B, r_B, actuators):
        self.params = {"m": float(m), "J_RB": np.asarray(J_RB, float), "M_A": np.asarray(M_A, float),
                       "J_A": np.asarray(J_A, float), **{k: float(v) for k, v in hydro.items()},
                       "W": float(W), "B": float(B), "r_B": np.asarray(r_B, float)}
        p = self.params
        self.M = np.diag(p["m"] + p["M_A"])
        self.J = np.diag(p["J_RB"] + p["J_A"])
        self.g1 = np.array([1.0, 0.0, 0.0])
        self.G2 = np.eye(3)[:, 1:]
        self.actuated = (1, 2)
        self.actuators = actuators
        self.prm = np.array([p[k] for k in PARAMS[:12]] + list(p["r_B"]))

    @property
    def rigid_mass(self) -> np.ndarray:
        """m I: the hull's own mass, without the fluid's added mass M_A."""
        return self.params["m"] * np.eye(3)

    #: controller.model.hydrodynamics of this model: MuJoCo's own formulas, matched. Other models of the
    #: same hull declare ``variant_of`` (``mjtrack.vehicles.hydrodynamics``).
    hydrodynamics = "mujoco"

    def check_delta(self, delta, speed_max):
        """Section 5.2's bound, with its absolute values restored (paper-notes A2):
        m11 |delta1| > |a1| max(|m11 - m22|, |m11 - m33|), with |a1| <= |p_d'|."""
        m11, m22, m33 = np.diag(self.M)
        check_surge_bound(self.M, delta, speed_max, max(abs(m11 - m22), abs(m11 - m33)), "max(|m11 - m22|, |m11 - m33|)")

    def perturbed(self, **scales):
        p = scaled(self.params, scales, self.SCALES)
        hydro = {k: p[k] for k in PARAMS[:10]}
        return Auv(p["m"], p["J_RB"], p["M_A"], p["J_A"], hydro, p["W"], p["B"], p["r_B"], self.actuators)

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel) -> "Auv":
        """Read mass, inertia, added mass, hydrodynamics and buoyancy from a compiled AUV model."""
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if model.njnt != 1 or len(free) != 1 or model.nv != 6:
            raise ConfigError("vehicle", "an AUV needs exactly one free joint")
        body = int(model.jnt_bodyid[free[0]])
        data = reference_configuration(model)
        Mq = mass_matrix(model, data)
        if np.abs(Mq[:3, 3:]).max() > 1e-9 * Mq[0, 0] or not np.allclose(Mq[:3, :3], Mq[0, 0] * np.eye(3)):
            raise ConfigError("vehicle", "the AUV's body origin must be its centre of mass")
        J_RB = np.diag(Mq[3:, 3:])
        if np.abs(Mq[3:, 3:] - np.diag(J_RB)).max() > 1e-9 * J_RB.max():
            raise ConfigError("vehicle", "the AUV's body axes must be principal axes of inertia")
        hulls = [g for g in range(model.ngeom) if model.geom_fluid[g, 0] > 0]
        if len(hulls) != 1 or model.geom_bodyid[hulls[0]] != body or model.geom_type[hulls[0]] != mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            raise ConfigError("vehicle", "the AUV needs exactly one fluidshape=\"ellipsoid\" ellipsoid geom, on its free body")
        g = hulls[0]
        if np.abs(model.geom_pos[g]).max() > 1e-12 or np.abs(model.geom_quat[g] - [1, 0, 0, 0]).max() > 1e-12:
            raise ConfigError("vehicle", "the hull ellipsoid must be centred on the body origin and aligned with it")
        rho, fl = model.opt.density, model.geom_fluid[g]
        gvec = model.opt.gravity
        if np.abs(gvec[:2]).max() > 0 or gvec[2] >= 0:
            raise ConfigError("vehicle", "the AUV model expects gravity along -z")
        grav = -gvec[2]
        a, b, c = model.geom_size[g]
        hydro = {"rho": rho, "mu": model.opt.viscosity, "a": a, "b": b, "c": c, "C_blunt": fl[1], "C_slender": fl[2],
                 "C_angular": fl[3], "C_kutta": fl[4], "C_magnus": fl[5]}
        # Buoyancy: the gravcomp of the vehicle's bodies, acting at each body's CoM.
        bodies = [i for i in range(model.nbody) if model.body_rootid[i] == body]
        B = sum(model.body_mass[i] * model.body_gravcomp[i] * grav for i in bodies)
        if B > 0:
            r_B = sum(model.body_mass[i] * model.body_gravcomp[i] * grav * (data.xipos[i] - data.xpos[body])
                      for i in bodies) / B
        else:
            r_B = np.zeros(3)
        W = model.body_subtreemass[body] * grav
        acts = actuator_map(model, actuator_wrenches(model, data), 3, np.array([1.0, 0.0, 0.0]), torque_rows=[1, 2])
        return cls(Mq[0, 0], J_RB, rho * fl[6:9], rho * fl[9:12], hydro, W, B, r_B, acts)
