"""The vehicle model the controller knows: the paper's class (1)-(2).

    M v'  = -S(w) M v + f_v1(v, R) + f_v2(v, R) w + g1 u1            (2a, Assumption 1)
    J w'  = -S(v) M v - S(w) J w + f_w(v, w, R) + G2 u2               (2b)

(2b) as printed writes -S(v) J w for the first term; the Munk moment is
-S(v) M v, as the AUV example and law (10) use (docs/paper-notes.md, N3).

A vehicle supplies M, J, g1, G2, the forces f_v1, f_v2, f_w, which angular
axes are actuated, and the actuator map. Every number comes from the compiled
MuJoCo model, so the MJCF is the one source of truth; a scenario may perturb
the controller's copy for mismatch studies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..support import specialise
from ..errors import ConfigError
from ..support.validate import number


@dataclass(frozen=True)
class ActuatorMap:
    """Maps actuator commands c to the paper's inputs: [u1, u2] = A c.

    A is square and invertible, so ``commands(u1, u2) = A^-1 [u1, u2]``.
    """

    A: np.ndarray
    names: tuple[str, ...]
    _Ainv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if self.A.shape[0] != self.A.shape[1] or abs(np.linalg.det(self.A)) < 1e-12:
            raise ConfigError("vehicle", f"actuators {self.names} do not map one-to-one onto (u1, u2)")
        object.__setattr__(self, "_Ainv", np.linalg.inv(self.A))

    def commands(self, u: np.ndarray) -> np.ndarray:
        """Actuator commands for the stacked input u = [u1, u2...]."""
        return self._Ainv @ u

    def inputs(self, c: np.ndarray) -> np.ndarray:
        """The stacked input [u1, u2...] produced by actuator commands c."""
        return self.A @ c


class VehicleModel:
    """A vehicle of the paper's class. Subclasses set the attributes and forces.

    Attributes
    ----------
    dim : int
        n, the dimension of the position (2 planar, 3 spatial).
    M : ndarray (n, n)
        Mass matrix, added mass included.
    J : ndarray (n_w, n_w)
        Inertia matrix, added inertia included (n_w = 1 planar, 3 spatial).
    g1 : ndarray (n,)
        Direction of the force input u1.
    G2 : ndarray (n_w, m2)
        How the torque inputs u2 enter (2b).
    actuated : tuple of int
        Angular-velocity components that serve as virtual controls in mu (Section 3).
        The others (AUV roll) stay states, and their terms leave B.
    actuators : ActuatorMap
    params : dict
        The nominal parameters, by name, for reports and mismatch scaling.
    """

    name = "vehicle"
    #: The hydrodynamics this model's forces are (``mjtrack.vehicles.hydrodynamics``); None: no choice.
    hydrodynamics: str | None = None
    dim: int
    M: np.ndarray
    J: np.ndarray
    g1: np.ndarray
    G2: np.ndarray
    actuated: tuple[int, ...]
    actuators: ActuatorMap
    params: dict

    #: Scenario keys under ``[controller.model]`` that scale the controller's copy.
    MISMATCH_KEYS: tuple[str, ...] = ()

    #: The parameter vector the compiled force functions read.
    prm: np.ndarray

    @property
    def forces_module(self) -> str:
        """The module whose compiled forces (the four of ``mjtrack.vehicles.slot``) this model
        has; the law is compiled for them (``mjtrack.support.specialise``). Default: the class's module."""
        return type(self).__module__

    @property
    def forces(self):
        """The model's compiled forces as new arrays: ``mjtrack.vehicles.equations`` specialised to
        ``forces_module``, whose ``forces_v``, ``forces_w``, ``damping`` and ``angular_damping`` call
        the module's own (the slot's, which write into given arrays) and accept complex v and w."""
        return specialise.for_vehicle(specialise.EQUATIONS, self)

    forces_v = property(lambda self: self.forces.forces_v, doc="forces_v(prm, v, R) -> (f_v1, f_v2)")
    forces_w = property(lambda self: self.forces.forces_w, doc="forces_w(prm, v, w, R) -> f_w")
    damping = property(lambda self: self.forces.damping, doc="damping(prm, v) -> D(v), Section 5's form")
    angular_damping = property(lambda self: self.forces.angular_damping,
                               doc="angular_damping(prm, v, w) -> D_w, Section 5's form")

    def f_v1(self, v, R):
        """Force terms independent of w (Assumption 1), body frame."""
        return self.forces_v(self.prm, v, R)[0]

    def f_v2(self, v, R):
        """The (n, n_w) matrix of force terms linear in w (Assumption 1)."""
        return self.forces_v(self.prm, v, R)[1]

    def f_w(self, v, w, R):
        """Remaining torques, body frame."""
        return self.forces_w(self.prm, v, w, R)

    def check_delta(self, delta: np.ndarray, speed_max: float) -> None:
        """Raise ConfigError naming the bound when delta violates a sufficient condition for Assumption 2.

        ``speed_max`` bounds |p_d'| over the run. The default knows no closed-form bound; the law still
        checks the rank of B at the start and at every step.
        """

    def perturbed(self, **scales: float) -> "VehicleModel":
        """A copy whose parameters are scaled, e.g. ``perturbed(mass_scale=1.2)``."""
        raise NotImplementedError

    @property
    def nw(self) -> int:
        return self.J.shape[0]

    @property
    def rigid_mass(self) -> np.ndarray:
        """The rigid-body part of M (all of it unless the vehicle moves a fluid with it)."""
        return self.M

    def inverse(self, name: str) -> np.ndarray:
        """M^-1 or J^-1 (``name`` "M" or "J"), computed once."""
        cache = self.__dict__.setdefault("_inverses", {})
        if name not in cache:
            cache[name] = np.linalg.inv(getattr(self, name))
        return cache[name]

    def describe(self) -> dict:
        """Nominal parameters as plain floats, for summaries."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.params.items()}


#: Accepted range of a model-mismatch factor ``controller.model.*_scale``.
SCALE_RANGE = (1e-3, 1e3)


def check_scale(key: str, factor) -> float:
    """A mismatch factor as a float, or ConfigError naming ``controller.model.<key>``."""
    lo, hi = SCALE_RANGE
    return number(f"controller.model.{key}", factor, lo, hi, "a positive number")


def scaled(params: dict, scales: dict, mapping: dict[str, tuple[str, ...]]) -> dict:
    """Copy ``params`` with each ``<key>_scale`` in ``scales`` applied to the fields it names."""
    out = dict(params)
    for key, factor in scales.items():
        if key not in mapping:
            raise ConfigError(f"controller.model.{key}", f"unknown key (accepted: {', '.join(mapping)})")
        check_scale(key, factor)
        for name in mapping[key]:
            out[name] = out[name] * float(factor)
    return out


def check_surge_bound(M: np.ndarray, delta: np.ndarray, speed_max: float, spread: float, spread_text: str) -> None:
    """ConfigError unless m11 |delta1| > max|p_d'| ``spread``: the rank bound of a vehicle whose det B,
    m11 delta1 plus Gamma's terms in a1 = (R' p_d')_1, could otherwise vanish (AUV A2, ship S2)."""
    m11 = M[0, 0]
    need = speed_max * spread
    if not m11 * abs(delta[0]) > need:
        raise ConfigError("controller.delta", f"violates the rank bound m11 |delta1| > max|p_d'| {spread_text}: "
                                              f"{m11 * abs(delta[0]):.4g} <= {need:.4g} kg m/s; |delta1| must exceed "
                                              f"{need / m11:.4g} m/s")


# --- reading the compiled MJCF -----------------------------------------------------------------


def reference_configuration(model: mujoco.MjModel) -> mujoco.MjData:
    """MjData at qpos0 (world-aligned body frame), with kinematics and inertia computed."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return data


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The dense joint-space mass matrix at the state in ``data``."""
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


def check_planar_joints(model: mujoco.MjModel, vehicle: str) -> None:
    """ConfigError unless the joints are slide x, slide y, hinge z, in that order (the planar layout)."""
    if model.nv != 3 or list(model.jnt_type) != [mujoco.mjtJoint.mjJNT_SLIDE] * 2 + [mujoco.mjtJoint.mjJNT_HINGE]:
        raise ConfigError("vehicle", f"a {vehicle} needs joints slide x, slide y, hinge z, in that order")
    if not np.allclose(model.jnt_axis, np.eye(3)):
        raise ConfigError("vehicle", f"{vehicle} joint axes must be x, y, z")


def custom_numeric(model: mujoco.MjModel, name: str, size: int) -> np.ndarray | None:
    """The MJCF's ``<custom><numeric name=... data=.../>`` of ``size`` numbers, None if absent."""
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if nid < 0:
        return None
    adr, n = model.numeric_adr[nid], model.numeric_size[nid]
    if n != size:
        raise ConfigError("vehicle", f"the MJCF's numeric {name} needs {size} numbers, has {n}")
    return model.numeric_data[adr: adr + n].copy()


#: A planar hull's hydrodynamics in body axes (surge, sway, yaw), as ``<numeric name="mjtrack.hull.<key>">``:
#: added mass (kg, kg, kg m^2) and linear and quadratic damping coefficients, all >= 0.
HULL = ("added_mass", "linear_damping", "quadratic_damping")


def hull_hydrodynamics(model: mujoco.MjModel) -> dict[str, np.ndarray] | None:
    """The MJCF's ``mjtrack.hull.*`` numerics (a surface vessel's hydrodynamics), None if it has none.

    MuJoCo has no model of a hull moving on the surface; the planar completion
    (``mjtrack.plants.added_mass``) applies these in the plant and the nominal model reads them.
    """
    found = {k: custom_numeric(model, f"mjtrack.hull.{k}", 3) for k in HULL}
    if all(v is None for v in found.values()):
        return None
    missing = [k for k, v in found.items() if v is None]
    if missing:
        raise ConfigError("vehicle", f"the MJCF gives some mjtrack.hull numerics but lacks mjtrack.hull.{missing[0]}")
    bad = [k for k, v in found.items() if not (np.isfinite(v).all() and (v >= 0).all())]
    if bad:
        raise ConfigError("vehicle", f"mjtrack.hull.{bad[0]} must be 3 finite numbers >= 0, got {found[bad[0]].tolist()}")
    return found


def actuator_wrenches(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Generalized force per unit command of each actuator, shape (nu, nv).

    Evaluated at the reference configuration, where body and world axes
    coincide, the rows are the body-frame force and torque of each actuator,
    with lever arms from the site positions and gears folded in.
    """
    out = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(out, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    gain = model.actuator_gainprm[:, 0]
    if np.any(model.actuator_biasprm[:, :3] != 0) or np.any(model.actuator_dyntype != 0):
        raise ConfigError("vehicle", "actuators must be plain motors (no bias, no activation dynamics)")
    return out * gain[:, None]


def actuator_map(model: mujoco.MjModel, wrench: np.ndarray, dim: int, g1: np.ndarray,
                 torque_rows: list[int]) -> ActuatorMap:
    """Build the map [u1, u2] = A c from per-actuator wrenches (rows: force n, then torque).

    u1 is the force along g1; u2 the torques on ``torque_rows``. Any other
    wrench component an actuator produces would lie outside the paper's
    class, so it is refused.
    """
    force, torque = wrench[:, :dim], wrench[:, dim:]
    along = force @ g1
    lateral = force - np.outer(along, g1)
    used = np.zeros(torque.shape[1], dtype=bool)
    used[torque_rows] = True
    if np.abs(lateral).max(initial=0) > 1e-12 or np.abs(torque[:, ~used]).max(initial=0) > 1e-12:
        raise ConfigError("vehicle", "an actuator pushes outside span(g1) or torques an unactuated axis")
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"act{i}" for i in range(model.nu))
    # The one place the log's names are made: ctrl_<name> is a log.csv column, read by its name, so two
    # actuators of one name (an unnamed actuator 0 is "act0") would make ctrl[1] read actuator 0.
    for i, n in enumerate(names):
        if "," in n:
            why = f"actuator {i}'s name {n!r} holds a comma, which a log.csv column name cannot"
        elif n in names[:i]:
            why = f"actuators {names.index(n)} and {i} are both named {n!r} (an unnamed actuator i is act<i>)"
        else:
            continue
        raise ConfigError("vehicle", f"{why}: give each actuator a distinct name; it logs as the column ctrl_<name>")
    return ActuatorMap(np.vstack([along, torque[:, torque_rows].T]), names)

