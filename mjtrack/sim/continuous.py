"""The paper's equations (1)-(2) with the law inside the integrator: the closed loop in continuous time.

The paper's own simulations have no zero-order hold: u(t) is the law at x(t).
This plant integrates exactly that, with the law evaluated in the right-hand
side of an adaptive integrator (LSODA, which switches to a stiff BDF method
when the phi-z2 loop of a heavy vehicle is fast), so no sampling error enters.
The runner still evaluates the law at every step for its log; here the
commands it passes to ``step`` are ignored, since the law acts continuously.
Under actuator limits the same clip, and the same fixed point of the clip map,
as the sampled loop (``mjtrack.sim.hotloop``) is applied inside the right-hand side.

On the hovercraft it agrees with the 1 ms MuJoCo run to the order of the
sampling error (``tests/test_plants.py``).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.integrate import ode

from ..support import specialise
from ..plants.ode import IntegratedPlant


class ContinuousPlant(IntegratedPlant):
    """The vehicle model's (1)-(2) closed through the law, integrated by LSODA.

    Parameters
    ----------
    setup : Setup
        A validated scenario with the aguiar-hespanha controller; the plant is the true
        model read from the MJCF, the law keeps its nominal one.
    layout : PlanarLayout or SpatialLayout
    rtol, atol : float
        LSODA's tolerances.
    current : array_like (3,), optional
        A steady, uniform current in world axes (``mjtrack.vehicles.dynamics.accelerations``).
    """

    kind = "continuous"

    def __init__(self, setup, layout, rtol: float = 1e-10, atol: float = 1e-10, current=None):
        from ..errors import ConfigError

        if setup.law is None:
            kind = setup.raw.get("controller", {}).get("type", "aguiar-hespanha")
            raise ConfigError("--plant", f"continuous needs the aguiar-hespanha controller; controller.type = {kind!r} "
                                         "has no law of the paper's to close inside the integrator")
        self.vehicle, self.layout, self.dt = setup.vehicle.model, layout, setup.timestep
        self.current = None if current is None or not np.any(current) else np.asarray(current, float)
        self.reference = setup.reference
        acts = setup.controller_model.actuators
        self._C, self._I = setup.law.packed
        # the law and (1)-(2) in one compiled call (sim/closedflow.py): the nominal model's constants in (C, I),
        # the true one's in K (made at reset, once the state's layout is known)
        self._loop = specialise.closed_loop(self.vehicle, setup.law.vehicle)
        self._closed = self._loop.closed_loop_dot
        lo, hi, clip = setup.command_limits()
        self._acts = (acts.A, acts.commands(np.eye(len(acts.names))), lo, hi, clip)
        self._ctrl = np.zeros(len(acts.names))
        self._umax = np.zeros(acts.A.shape[0])
        self.t = 0.0
        self.rhs_calls = 0
        self._ode = ode(self._rhs).set_integrator("lsoda", rtol=rtol, atol=atol, nsteps=10**7)

    def _rhs(self, t, y):
        self.rhs_calls += 1
        return self._closed(self._C, self._I, self._K, self._Ki, self.reference(t), y, self._ctrl, self._umax)

    def reset(self, qpos, qvel):
        self.t = 0.0
        y0 = self._initial(qpos, qvel)
        current = self._flow_args[-1]
        self._K, self._Ki = self._loop.closed_loop_constants(self.vehicle, self.layout.kind, self._nq, current,
                                                             self._has_current, *self._acts)
        self._ode.set_initial_value(y0, 0.0)

    def step(self, ctrl):
        """Integrate the closed loop over one step; ``ctrl`` is ignored (the law acts continuously)."""
        with warnings.catch_warnings():  # lsoda's own "Illegal input detected": its failure is read below, once
            warnings.filterwarnings("ignore", category=UserWarning, message="lsoda")
            y = self._ode.integrate(self.t + self.dt)
        if not self._ode.successful() or not np.isfinite(y).all():
            self._ode.set_initial_value(np.full_like(y, np.nan), self.t + self.dt)
        self.t += self.dt

    @property
    def _y(self):
        return self._ode.y
