"""The added-mass completion: the inertia MuJoCo's ellipsoid fluid model leaves out.

MuJoCo computes an ellipsoid's virtual (added) masses and inertias
(``geom_fluid[6:12]``, not yet multiplied by the density) and applies the
velocity-dependent added-mass forces, but not the acceleration-dependent ones:
``engine_passive.c`` calls ``mj_addedMassForces`` with NULL accelerations,
"disabled due to dependency on qacc". An AUV in native MuJoCo therefore has the
wrong inertia. For one free body whose origin is its centre of mass, with the
hull ellipsoid centred there and aligned with the body, Kirchhoff's equations

    (m I + M_A) v'   = (M v) × w + f,      (J + J_A) w' = (J w) × w + (M v) × v + tau

are restored exactly by two additions, made inside every ``mj_forward``
(after the mass matrix is built, before accelerations are solved for):

* ``blockdiag(R M_A R', J_A)`` added to the free joint's block of the sparse
  mass matrix ``d.M``, then ``mj_factorM``: MuJoCo's free-joint translation is
  in world axes and its rotation in body axes;
* the force ``R M_A (w × v_b)`` in ``qfrc_applied``: the world-frame
  acceleration is R (v_b' + w × v_b), so the block above also adds
  M_A (w × v_b), which must be given back.

The hook is MuJoCo's control callback, which runs inside ``mj_forward``, so it
serves every integrator, RK4 included (``mj_step2`` alone would run Euler).
That callback is process-global, and MuJoCo's compiler runs ``mj_forward`` too
(a model loaded while a Python callback is set fails to compile), so the
completion installs it only around the plant's own ``mj_step``/``mj_forward``
(``with completion.installed(): ...``) and removes it straight after.

In the compiled loop (``mjtrack.sim.loop``), which calls ``mj_step`` from machine code, the
callback is a numba ``cfunc`` instead, installed in libmujoco's ``mjcb_control`` for the
run's duration (``with completion.stepping(): ...``) and restored after it: it finds
mjData's arrays through the pointers ``plants/engine.field_offsets`` locates, and runs
the same compiled completion as the Python callback, with no Python on the way. Where
that is not available (``MJTRACK_NO_JIT=1``, or a MuJoCo whose layout the offsets search
does not cover) ``stepping`` installs the Python callback.

**A planar hull** (a surface vessel on slides x, y and a yaw hinge) is the second
layout. Native MuJoCo cannot give it a body-frame anisotropic mass at all: its
slides move along world axes, so their mass block is m I whatever the heading, and
joint damping acts along world axes too. MuJoCo has no hydrodynamic model of a
surface hull either. ``PlanarHullCompletion`` adds, from the MJCF's ``mjtrack.hull.*``
numerics, ``R diag(a11, a22) R'`` to the slides' block and a33 to the hinge, and as
forces (body axes, rotated to world) what the added mass and the hull's damping give
beyond that block: ``(a22 - a11) r (v, u) - D(v) v`` on the slides and the Munk
moment ``(a11 - a22) u v - d33(r) r`` on the hinge. With them MuJoCo integrates
Pettersen and Nijmeijer's ship model exactly; without damping, energy and world
momentum are conserved (tests/test_ship.py).
"""

from __future__ import annotations

from contextlib import contextmanager

import mujoco
import numpy as np

from ..support._jit import JIT, njit
from ..errors import ConfigError
from ..vehicles.base import check_planar_joints, hull_hydrodynamics
from . import engine

@njit
def _complete(Mcsr, index, xmat, qvel, dof, MA, JA, qfrc_applied):
    # Scalars, not small arrays: this runs inside each of RK4's four mj_forward calls, where two heap
    # arrays and a reshape cost more than the arithmetic (docs/speed.md).
    x, q0, q1, q2 = xmat, qvel[dof], qvel[dof + 1], qvel[dof + 2]
    vb0 = x[0] * q0 + x[3] * q1 + x[6] * q2  # v_b = R' v_world, R = xmat row-major
    vb1 = x[1] * q0 + x[4] * q1 + x[7] * q2
    vb2 = x[2] * q0 + x[5] * q1 + x[8] * q2
    w0, w1, w2 = qvel[dof + 3], qvel[dof + 4], qvel[dof + 5]
    for i in range(3):
        for j in range(i + 1):  # the sparse matrix stores the lower triangle
            Mcsr[index[i, j]] += x[3 * i] * MA[0] * x[3 * j] + x[3 * i + 1] * MA[1] * x[3 * j + 1] + \
                x[3 * i + 2] * MA[2] * x[3 * j + 2]
        Mcsr[index[3 + i, 3 + i]] += JA[i]
    # M_A (w x v_b), back in world axes.
    c0 = MA[0] * (w1 * vb2 - w2 * vb1)
    c1 = MA[1] * (w2 * vb0 - w0 * vb2)
    c2 = MA[2] * (w0 * vb1 - w1 * vb0)
    for i in range(3):
        qfrc_applied[dof + i] = x[3 * i] * c0 + x[3 * i + 1] * c1 + x[3 * i + 2] * c2


def block_index(model: mujoco.MjModel, dof: int, n: int) -> np.ndarray:
    """Where each (row, col) of the n x n mass-matrix block from ``dof`` on sits in the sparse d.M
    (lower triangle), or ConfigError if MuJoCo does not store it in full."""
    index = np.full((n, n), -1, dtype=np.int64)
    for r in range(n):
        row = dof + r
        adr, nnz = model.M_rowadr[row], model.M_rownnz[row]
        for k in range(nnz):
            col = model.M_colind[adr + k] - dof
            if 0 <= col <= r:
                index[r, col] = adr + k
    if (index[np.tril_indices(n)] < 0).any():
        raise ConfigError("physics.added_mass", "the vehicle's mass-matrix block is not stored densely (a lone body "
                                                "is simple, with a diagonal M: give it a child body)")
    return index


class _Installed:
    """Installs ``self._callback`` as MuJoCo's control callback around a block (see the module's notes).

    Subclasses set ``_callback`` (a Python callable) and ``_cfunc`` (the compiled twin, or None).
    """

    _cfunc = None

    @contextmanager
    def installed(self):
        """MuJoCo's control callback set to this completion, for the duration of the block."""
        mujoco.set_mjcb_control(self._callback)
        try:
            yield
        finally:
            mujoco.set_mjcb_control(None)

    def stepping(self):
        """The completion installed for ``mj_step`` called from compiled code: the cfunc, else the Python callback."""
        if self._cfunc is None:
            return self.installed()
        return engine.control_callback(self._cfunc.address)

    @property
    def compiled(self) -> bool:
        """True when ``stepping`` installs the compiled callback (no Python inside ``mj_step``)."""
        return self._cfunc is not None


_CFUNCS: dict = {}


def _memo(make, *args):
    """``make(*args)``, built once per process for equal arguments (a plant per campaign sample must not recompile)."""
    key = (make.__name__, *(a.tobytes() if isinstance(a, np.ndarray) else a for a in args))
    if key not in _CFUNCS:
        _CFUNCS[key] = make(*args)
    return _CFUNCS[key]


def _offsets(data, names):
    """mjData's pointer offsets for ``names``, or None where the compiled callback cannot be used."""
    return engine.field_offsets(data, names) if JIT and engine.AVAILABLE else None


if JIT and engine.AVAILABLE:
    from numba import carray, cfunc, types

    _CALLBACK = types.void(types.intp, types.intp)  # mjfGeneric: (const mjModel*, mjData*)

    def _array(d, offset, size):
        return carray(engine.float_pointer(engine.load_address(d + offset)), (size,))

    _array = njit(_array)

    def _spatial_cfunc(offsets, sizes, body, dof, index, MA, JA):
        """The free-body completion as a C callback; the constants are closed over (numba caches by them)."""
        o_M, o_xmat, o_qvel, o_qfrc = offsets
        nM, nx, nv = sizes

        @cfunc(_CALLBACK, cache=True)
        def callback(m, d):
            xmat = _array(d, o_xmat, nx)
            _complete(_array(d, o_M, nM), index, xmat[9 * body: 9 * body + 9], _array(d, o_qvel, nv), dof, MA, JA,
                      _array(d, o_qfrc, nv))
            engine.mj_factorM(m, d)

        return callback

    def _planar_cfunc(offsets, sizes, dof, index, MA, lin, quad):
        """The planar hull's completion as a C callback."""
        o_M, o_qpos, o_qvel, o_qfrc = offsets
        nM, nq, nv = sizes

        @cfunc(_CALLBACK, cache=True)
        def callback(m, d):
            _complete_planar(_array(d, o_M, nM), index, _array(d, o_qpos, nq), _array(d, o_qvel, nv), dof, MA, lin,
                             quad, _array(d, o_qfrc, nv))
            engine.mj_factorM(m, d)

        return callback


class AddedMassCompletion(_Installed):
    """Adds the missing added-mass inertia of one free ellipsoid body to a MuJoCo simulation.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    body : int
        The free body carrying the hull ellipsoid.

    Raises
    ------
    ConfigError
        When the body layout is one the exact completion does not cover.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, body: int):
        geom = self.check_layout(model, body)
        jnt = model.body_jntadr[body]
        self.dof = int(model.jnt_dofadr[jnt])
        self.body = body
        rho = model.opt.density
        self.M_A = rho * model.geom_fluid[geom, 6:9].copy()
        self.J_A = rho * model.geom_fluid[geom, 9:12].copy()
        self.index = block_index(model, self.dof, 6)
        self._views = (data.M, data.xmat[body], data.qvel, data.qfrc_applied)
        self._callback = self.apply
        offsets = _offsets(data, ("M", "xmat", "qvel", "qfrc_applied"))
        if offsets is not None:
            sizes = (model.nM, 9 * model.nbody, model.nv)
            self._cfunc = _memo(_spatial_cfunc, offsets, sizes, body, self.dof, self.index, self.M_A, self.J_A)

    @staticmethod
    def check_layout(model: mujoco.MjModel, body: int) -> int:
        """The hull geom's id, or ConfigError if the completion cannot be exact for this body."""
        key = "physics.added_mass"
        if model.body_jntnum[body] != 1 or model.jnt_type[model.body_jntadr[body]] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(key, '"complete" needs the hull on a body with one free joint (use "native" otherwise)')
        if model.body_simple[body]:
            raise ConfigError(key, '"complete" needs a non-simple body (add a child body, as the buoyancy body does)')
        fluid = [g for g in range(model.ngeom)
                 if model.geom_fluid[g, 0] > 0 and model.body_rootid[model.geom_bodyid[g]] == body]
        if len(fluid) != 1 or model.geom_bodyid[fluid[0]] != body:
            raise ConfigError(key, '"complete" needs exactly one fluid ellipsoid, on the free body itself')
        g = fluid[0]
        if np.abs(model.geom_pos[g]).max() > 1e-12 or np.abs(model.geom_quat[g] - [1, 0, 0, 0]).max() > 1e-12:
            raise ConfigError(key, '"complete" needs the fluid ellipsoid centred on the body origin and aligned with it')
        if np.abs(model.body_ipos[body]).max() > 1e-9:
            raise ConfigError(key, '"complete" needs the body origin at its centre of mass')
        for b in range(model.nbody):
            if b != body and model.body_rootid[b] == body and model.body_mass[b] >= 1e-15 and \
                    np.abs(model.body_pos[b]).max() > 0:
                raise ConfigError(key, '"complete" needs the centre of mass at the body origin; a child body adds mass off it')
        return g

    def apply(self, m, d) -> None:
        """Add the missing terms to the mass matrix and forces of the MjData this completion was made for."""
        Mcsr, xmat, qvel, qfrc = self._views
        _complete(Mcsr, self.index, xmat, qvel, self.dof, self.M_A, self.J_A, qfrc)
        mujoco.mj_factorM(m, d)


@njit
def _complete_planar(Mcsr, index, qpos, qvel, dof, MA, lin, quad, qfrc_applied):
    c, s = np.cos(qpos[dof + 2]), np.sin(qpos[dof + 2])
    u = c * qvel[dof] + s * qvel[dof + 1]
    v = -s * qvel[dof] + c * qvel[dof + 1]
    r = qvel[dof + 2]
    a11, a22, a33 = MA[0], MA[1], MA[2]
    # R diag(a11, a22) R' on the slides (lower triangle), a33 on the hinge.
    Mcsr[index[0, 0]] += c * c * a11 + s * s * a22
    Mcsr[index[1, 0]] += c * s * (a11 - a22)
    Mcsr[index[1, 1]] += s * s * a11 + c * c * a22
    Mcsr[index[2, 2]] += a33
    # What the block leaves out: M_A S(r) v - S(r) M_A v less the damping, in body axes.
    fx = (a22 - a11) * r * v - (lin[0] + quad[0] * abs(u)) * u
    fy = (a22 - a11) * r * u - (lin[1] + quad[1] * abs(v)) * v
    qfrc_applied[dof] = c * fx - s * fy
    qfrc_applied[dof + 1] = s * fx + c * fy
    qfrc_applied[dof + 2] = (a11 - a22) * u * v - (lin[2] + quad[2] * abs(r)) * r


class PlanarHullCompletion(_Installed):
    """Adds a surface hull's added mass and hydrodynamics (``mjtrack.hull.*``) to a planar MuJoCo body.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        Joints slide x, slide y, hinge z on the hull body, its centre of mass on the yaw axis.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        hull = hull_hydrodynamics(model)
        self.check_layout(model, hull)
        self.dof = 0
        self.M_A, self.linear, self.quadratic = hull["added_mass"], hull["linear_damping"], hull["quadratic_damping"]
        self.index = block_index(model, self.dof, 3)
        self._views = (data.M, data.qpos, data.qvel, data.qfrc_applied)
        self._callback = self.apply
        offsets = _offsets(data, ("M", "qpos", "qvel", "qfrc_applied"))
        if offsets is not None:
            sizes = (model.nM, model.nq, model.nv)
            self._cfunc = _memo(_planar_cfunc, offsets, sizes, self.dof, self.index, self.M_A, self.linear,
                                self.quadratic)

    @staticmethod
    def check_layout(model: mujoco.MjModel, hull) -> None:
        if hull is None:
            raise ConfigError("physics.added_mass", "a planar completion needs the MJCF's mjtrack.hull.* numerics")
        check_planar_joints(model, "hull")

    def apply(self, m, d) -> None:
        Mcsr, qpos, qvel, qfrc = self._views
        _complete_planar(Mcsr, self.index, qpos, qvel, self.dof, self.M_A, self.linear, self.quadratic, qfrc)
        mujoco.mj_factorM(m, d)


def completion_for(model: mujoco.MjModel, data: mujoco.MjData):
    """The completion that fits the model: a planar hull (``mjtrack.hull.*``) or one free fluid ellipsoid."""
    if hull_hydrodynamics(model) is not None:
        return PlanarHullCompletion(model, data)
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise ConfigError("physics.added_mass", '"complete" needs exactly one free body')
    return AddedMassCompletion(model, data, int(model.jnt_bodyid[free[0]]))
