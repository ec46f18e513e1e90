"""The paper's equations of motion (1)-(2) integrated by scipy: the cross-check on MuJoCo.

scipy.integrate is imported by the plants that use it: it costs half a second of every run's
start-up otherwise, and the sampling estimate each run makes integrates only a few periods
(``HeldRK4``).
"""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np

from ..support import specialise
from ..vehicles.base import VehicleModel
from .base import State


class IntegratedPlant:
    """What the scipy-integrated plants share: the state y = (qpos, v, w) and how it is read.

    Subclasses set ``vehicle``, ``layout``, ``dt``, ``current`` and ``t``, and keep y in ``self._y``.
    """

    warnings: list[str] = []  # no engine, nothing to warn; the runner reads it as MuJoCo's

    def _split(self, y):
        nq, n = self._nq, self.vehicle.dim
        return y[:nq], y[nq: nq + n], y[nq + n:]

    def _initial(self, qpos, qvel) -> np.ndarray:
        st = self.layout.from_generalized(0.0, np.asarray(qpos, float), np.asarray(qvel, float))
        self._nq = len(qpos)
        m = self.vehicle
        # (1)-(2) compiled for this vehicle (mjtrack.plants.flow), and the true model's constants it reads
        self._flow = specialise.for_vehicle(specialise.FLOW, m)
        current = np.zeros(m.dim) if self.current is None else np.array(self.current[:m.dim], float)
        self._flow_args = tuple(np.ascontiguousarray(a, dtype=float) for a in (
            m.M, m.inverse("M"), m.g1, m.J, m.inverse("J"), m.G2, m.rigid_mass, current))
        self._has_current = self.current is not None
        return np.concatenate((st.qpos, st.v, st.w))

    def _held(self, vehicle: VehicleModel, layout, timestep: float, current) -> None:
        """The fields of a plant that holds each input over ``timestep``, in a ``current`` (None or zero: still water)."""
        self.vehicle, self.layout, self.dt = vehicle, layout, timestep
        self.current = None if current is None or not np.any(current) else np.asarray(current, float)
        self._nq = None
        self.t = 0.0

    def reset(self, qpos, qvel):
        self.t = 0.0
        self._y = self._initial(qpos, qvel)

    def _dynamics(self, y, u) -> np.ndarray:
        """dy/dt from (1)-(2) with the input u, in the current if there is one."""
        M, Minv, g1, J, Jinv, G2, Mrb, current = self._flow_args
        return self._flow.state_dot(self.layout.kind, self._nq, self.vehicle.prm, M, Minv, g1, J, Jinv, G2, Mrb,
                                    current, self._has_current, y, np.asarray(u, dtype=float))

    def state(self) -> State:
        qpos, v, w = self._split(self._y)
        return State(self.t, qpos[:self.vehicle.dim].copy(), self.layout.rotation(qpos), v.copy(), w.copy(),
                     qpos.copy())

    def generalized(self):
        st = self.state()
        return st.qpos, np.concatenate((st.R @ st.v, st.w))

    def ctrl_buffer(self):
        return np.zeros(self.vehicle.actuators.A.shape[1])

    def set_marker(self, position) -> None:
        """No scene to draw in."""

    def engine(self):
        """None: the runner steps this plant from Python."""
        return None

    def stepping(self):
        return nullcontext()


class OdePlant(IntegratedPlant):
    """Integrates the vehicle model's own (1)-(2) over each step with the input held.

    Hairer's DOP853 (scipy's Fortran ``dop853``) at rtol 1e-10 is far more
    accurate than a 1 ms RK4 step, so differences against the MuJoCo plant
    measure MuJoCo's discretization and any modelling difference, not this
    integrator. One integrator object is kept across steps: a fresh
    ``solve_ivp`` per 1 ms step costs milliseconds in set-up alone.

    Parameters
    ----------
    vehicle : VehicleModel
        The true (unperturbed) model read from the MJCF.
    layout : PlanarLayout
    timestep : float
        Interval over which each actuator command is held (s).
    current : array_like (3,), optional
        A steady, uniform current in world axes, as MuJoCo's ``opt.wind``
        (``mjtrack.vehicles.dynamics.accelerations`` says how it enters).
    """

    kind = "ode"

    def __init__(self, vehicle: VehicleModel, layout, timestep: float, rtol: float = 1e-10, atol: float = 1e-12,
                 current=None):
        from scipy.integrate import ode

        self._held(vehicle, layout, timestep, current)
        self._u = None
        self._ode = ode(lambda t, y: self._dynamics(y, self._u)).set_integrator(
            "dop853", rtol=rtol, atol=atol, nsteps=100000)

    def step(self, ctrl):
        self._u = self.vehicle.actuators.inputs(np.asarray(ctrl, float))
        # Restart at every step: the input jumps there, and DOP853's error control must see it.
        self._ode.set_initial_value(self._y, self.t)
        self._y = self._ode.integrate(self.t + self.dt)
        if not self._ode.successful():
            self._y = np.full_like(self._y, np.nan)
        self.t += self.dt


class HeldRK4(IntegratedPlant):
    """(1)-(2) over each step with the input held, by classical RK4 on ``substeps`` equal steps.

    For a few steps where scipy's import would cost more than the integration
    (``mjtrack.verdict.analysis.continuous_estimate``'s first control periods). Over a 1-5 ms period with
    the input held, 64 substeps put it at round-off, as ``OdePlant`` is: ``tests/test_plants.py``
    holds the two to 1e-14 of the state on every vehicle.
    """

    kind = "ode"

    def __init__(self, vehicle: VehicleModel, layout, timestep: float, substeps: int = 64, current=None):
        self._held(vehicle, layout, timestep, current)
        self.substeps = substeps

    def step(self, ctrl):
        u = self.vehicle.actuators.inputs(np.asarray(ctrl, float))
        f, y, h = self._dynamics, self._y, self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = f(y, u)
            k2 = f(y + 0.5 * h * k1, u)
            k3 = f(y + 0.5 * h * k2, u)
            k4 = f(y + h * k3, u)
            y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self._y = y
        self.t += self.dt

