"""The MuJoCo plant: the vehicle's MJCF stepped by the engine, the primary check on the theory."""

from __future__ import annotations

from contextlib import contextmanager, nullcontext

import mujoco
import numpy as np

from ..support import _mjlog
from ..errors import ConfigError
from .engine import stage_timers_off
from .added_mass import completion_for
from .base import Engine, State

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


#: MuJoCo's warnings go to the plant that last reset or stepped (``_mjlog``).
_SINK = _mjlog.SINK
install_warning_handler = _mjlog.install


class MujocoPlant:
    """Steps a compiled MJCF with actuator commands held over each step.

    Parameters
    ----------
    mjmodel : mujoco.MjModel
        The vehicle scene; its options are changed in place to match the scenario.
    layout : PlanarLayout
        How (p, R, v, w) sit in qpos and qvel.
    timestep : float
        Physics step (s).
    integrator : str
        One of ``INTEGRATORS``.
    actuator_limits : bool
        Keep the MJCF's ``ctrlrange``; False removes it (the paper's unsaturated case).
    added_mass : {"complete", "native", None}
        For a vehicle in a fluid: "complete" adds the added-mass inertia MuJoCo leaves out
        (``plants/added_mass.py``), "native" runs MuJoCo as shipped. None: no fluid body.
    """

    kind = "mujoco"

    def __init__(self, mjmodel: mujoco.MjModel, layout, timestep: float, integrator: str, actuator_limits: bool,
                 added_mass: str | None = None):
        if integrator not in INTEGRATORS:
            raise ConfigError("physics.integrator", f"expected one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        self.model, self.layout = mjmodel, layout
        mjmodel.opt.timestep = timestep
        mjmodel.opt.integrator = INTEGRATORS[integrator]
        if not actuator_limits:
            mjmodel.actuator_ctrllimited[:] = 0
        self.data = mujoco.MjData(mjmodel)
        self.warnings: list[str] = []  # MuJoCo's warning texts since this plant's reset
        self.dt = timestep
        self.completion = None
        if added_mass not in (None, "complete", "native"):
            raise ConfigError("physics.added_mass", f'expected "complete" or "native", got {added_mass!r}')
        if added_mass == "complete":
            self.completion = completion_for(mjmodel, self.data)
        # Views into MjData's own memory, made once: each attribute access builds a new array object.
        self._qpos, self._qvel, self._ctrl = self.data.qpos, self.data.qvel, self.data.ctrl
        # The scene's optional "reference" mocap body shows p_d(t); it adds no degrees of freedom.
        bid = mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_BODY, "reference")
        self._mocap = mjmodel.body_mocapid[bid] if bid >= 0 else -1
        self._marker_z = mjmodel.body_pos[bid][2] if bid >= 0 else 0.0

    def reset(self, qpos, qvel):
        install_warning_handler()
        self.warnings.clear()
        _SINK["to"] = self.warnings
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        if self.completion is None:
            mujoco.mj_forward(self.model, self.data)
        else:
            with self.completion.installed():
                mujoco.mj_forward(self.model, self.data)

    def step(self, ctrl):
        _SINK["to"] = self.warnings
        if ctrl is not self._ctrl:
            self._ctrl[:] = ctrl
        if self.completion is None:
            mujoco.mj_step(self.model, self.data)
        else:
            with self.completion.installed():
                mujoco.mj_step(self.model, self.data)

    def engine(self) -> Engine:
        """What the compiled loop steps (``mjtrack.sim.loop``): the C pointers and MjData's own arrays."""
        d = self.data
        mocap = d.mocap_pos if self._mocap >= 0 else np.zeros((1, 3))
        return Engine(self.model._address, d._address, d.warning.number, mocap, int(self._mocap),
                      float(self._marker_z))

    @contextmanager
    def stepping(self):
        """A context in which ``mj_step`` called from compiled code includes the added-mass completion,
        MuJoCo's warnings are this plant's, and its stage timers are off (``engine.stage_timers_off``)."""
        _SINK["to"] = self.warnings
        with stage_timers_off(), (nullcontext() if self.completion is None else self.completion.stepping()):
            yield

    def state(self) -> State:
        d = self.data
        return self.layout.from_generalized(d.time, d.qpos, d.qvel)

    def generalized(self):
        return self._qpos, self._qvel

    def ctrl_buffer(self):
        return self._ctrl

    def set_marker(self, position: np.ndarray) -> None:
        """Move the scene's ``reference`` mocap body to p_d (visual only)."""
        if self._mocap >= 0:
            pos = self.data.mocap_pos[self._mocap]
            pos[: len(position)] = position
            if len(position) == 2:
                pos[2] = self._marker_z
