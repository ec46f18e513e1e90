"""A scenario's tracking task as a Gymnasium environment: an agent in the controller's seat, on MuJoCo.

The vehicle, the reference, the start, the physics and the control rate are the scenario's; the
scenario's own controller is not used. One ``step`` holds the action over one control period
(``controller.rate``, default every physics step), as the runner holds a controller's commands.

Observation (float64; ``observation_names`` lists them), all in the body frame:

    e = R'(p - p_d)         the position error (n)
    v, w                    the body velocity (n) and angular velocity (1 planar, 3 spatial)
    R' p_d'                 the reference's velocity (n)
    R' e3                   spatial vehicles: the world's up axis, so gravity and buoyancy are seen

Action: the actuator commands, in the MJCF's ``ctrlrange`` (the Box), clipped to it.
Reward: ``-||p - p_d|| - effort_weight * sum((c_i / c_max_i)^2)``, c_max_i the larger end of
actuator i's range, so the effort term is dimensionless. An episode terminates when the run would
end as not ok (a position error above ``limits.max_position_error``, a non-finite state, or any
MuJoCo warning: MuJoCo resets a state it finds invalid, so what follows is not the vehicle's
motion), with reward ``-limits.max_position_error`` and non-finite observations replaced by
finite ones, and is truncated at the scenario's duration.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import gymnasium as gym
import numpy as np

from ..api import Scenario, as_scenario
from ..errors import ConfigError
from ..plants.base import layout_for
from ..sim.outcome import too_far

#: The trail drawn in rendered frames: at most this many past positions.
TRAIL = 2000
#: Steps of the reference evaluated at once (one call per step costs more than the physics).
CHUNK = 4096


class TrackingEnv(gym.Env):
    """One scenario's tracking task (see the module's notes).

    Parameters
    ----------
    scenario : str, Path or mjtrack.Scenario
        A scenario file, a shipped scenario's name, or a Scenario built in code.
    set : mapping, optional
        ``--set``-style overrides, e.g. ``{"controller.rate": 100.0}``.
    effort_weight : float
        Weight of the input-effort term of the reward, >= 0.
    start_spread : float
        At each reset, the start position is moved by a uniform draw from a ball of this radius (m),
        from the environment's seeded generator; 0 keeps the scenario's start.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"`` draws frames as ``mjtrack run --video`` does.
    width, height : int
        Frame size in pixels.
    camera : str
        A camera of the scene (the vehicle's ``track`` camera by default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: str | Path | Scenario, set: Mapping | None = None, effort_weight: float = 0.01,
                 start_spread: float = 0.0, render_mode: str | None = None, width: int = 320, height: int = 240,
                 camera: str = "track"):
        from ..sim.runner import make_plant

        scen = as_scenario(scenario, set)
        setup = scen.setup()
        for key, value in (("disturbance.sensor_noise", setup.noise), ("disturbance.input_delay", setup.delay)):
            if value is not None:
                raise ConfigError(key, "TrackingEnv observes the true state and applies its actions at once; "
                                       "remove the disturbance (or wrap the environment)")
        for key, value, low in (("effort_weight", effort_weight, 0.0), ("start_spread", start_spread, 0.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < low:
                raise ConfigError(key, f"expected a number >= {low:g}, got {value!r}")
        if start_spread > setup.max_position_error:  # a start past the divergence limit ends every episode at once
            raise ConfigError("start_spread", f"expected a distance in [0, {setup.max_position_error:g}] m "
                                              f"(limits.max_position_error), got {start_spread!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError("render_mode", f"expected None or 'rgb_array', got {render_mode!r}")
        mj = setup.vehicle.mjmodel
        limited = mj.actuator_ctrllimited.astype(bool)
        if not limited.all():
            names = [n for n, lim in zip(setup.controller_model.actuators.names, limited) if not lim]
            raise ConfigError("vehicle", f"TrackingEnv needs a ctrlrange on every actuator; {', '.join(names)} has none")
        self._lo, self._hi = mj.actuator_ctrlrange[:, 0].copy(), mj.actuator_ctrlrange[:, 1].copy()
        self.setup, self.scenario = setup, scen
        self.plant = make_plant(setup, "mujoco")
        model = setup.controller_model
        self.dim, self.nw = model.dim, model.nw
        self.layout = layout_for(self.dim)
        self.dt = setup.control_every * setup.timestep
        self.n_steps = setup.n_steps  # physics steps, as the runner counts them: the last action's period may be short
        self.effort_weight, self.start_spread = float(effort_weight), float(start_spread)
        self._scale = np.maximum(np.abs(self._lo), np.abs(self._hi))
        self.action_space = gym.spaces.Box(self._lo, self._hi, dtype=np.float64)
        names = [f"e_{a}" for a in "xyz"[:self.dim]] + list("uvw"[:self.dim]) + \
            (["r"] if self.nw == 1 else ["p", "q", "r"]) + [f"pdot_d_{a}" for a in "xyz"[:self.dim]]
        if self.dim == 3:
            names += ["up_x", "up_y", "up_z"]
        self.observation_names = tuple(names)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(len(names),), dtype=np.float64)
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.dt)))}
        from ..outputs.video import MAX_SIDE, check_camera

        check_camera(mj, camera, "camera")  # here, not at the first render()
        from ..support.validate import whole

        # checked here, not where MuJoCo allocates the frame: 100000 x 100000 was a FatalError of its GL context
        size = tuple(whole(key, v, 16, MAX_SIDE) for key, v in (("width", width), ("height", height)))
        self.render_mode, self._size, self._camera = render_mode, size, camera
        self._renderer = None
        self._k = 0  # physics steps taken
        self._trail: list[np.ndarray] = []
        self._table, self._chunk_at = np.zeros((0, 4, self.dim)), 0

    # --- the task ------------------------------------------------------------------------------

    def _reference(self) -> np.ndarray:
        """p_d and its derivatives now, from a table made for the next ``CHUNK`` physics steps at a time."""
        k = self._k
        if not self._chunk_at <= k < self._chunk_at + len(self._table):
            self._chunk_at = k
            # times as the runner makes them, physics step index x timestep, to the last bit
            self._table = self.setup.reference.table(np.arange(k, k + CHUNK) * self.setup.timestep)
        return self._table[k - self._chunk_at]

    def _observe(self):
        state = self.plant.state()
        ref = self._reference()
        R = state.R
        parts = [R.T @ (state.p - ref[0]), state.v, state.w, R.T @ ref[1]]
        if self.dim == 3:
            parts.append(R[2, :])  # R' e3
        return np.concatenate(parts), state, ref

    def _info(self, state, ref, status: str = "ok", message: str = "") -> dict:
        return {"t": self._k * self.setup.timestep, "position_error": float(np.linalg.norm(state.p - ref[0])),
                "p": state.p.copy(), "p_d": ref[0].copy(), "status": status, "message": message}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        qpos, qvel = self.setup.qpos0.copy(), self.setup.qvel0.copy()
        if self.start_spread > 0:
            direction = self.np_random.standard_normal(self.dim)
            radius = self.start_spread * self.np_random.uniform() ** (1.0 / self.dim)
            qpos[:self.dim] += radius * direction / np.linalg.norm(direction)
        self.plant.reset(qpos, qvel)
        self._k = 0
        obs, state, ref = self._observe()
        self._trail = [state.p.copy()]
        return obs, self._info(state, ref)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:  # numpy would broadcast a scalar or a wrong length silently
            raise ValueError(f"expected an action of shape {self.action_space.shape} (one command per actuator), "
                             f"got shape {a.shape}")
        c = np.clip(a, self._lo, self._hi)
        plant, emax = self.plant, self.setup.max_position_error
        status, message = "ok", ""
        # the limit is checked at every physics step, as mjtrack run checks it: an error that passes it between
        # two actions ends the episode there
        for _ in range(min(self.setup.control_every, self.n_steps - self._k)):
            plant.step(c)
            self._k += 1
            err = float(np.linalg.norm(self.layout.read(plant.data.qpos, plant.data.qvel)[0] - self._reference()[0]))
            if err > emax:
                status, message = "diverged", too_far(err, emax)
                break
        obs, state, ref = self._observe()
        err = float(np.linalg.norm(state.p - ref[0]))
        reward = -err - self.effort_weight * float(np.sum((c / self._scale) ** 2))
        if plant.warnings or plant.data.warning.number.any():
            status, message = "diverged", "MuJoCo warned: " + "; ".join(plant.warnings or ["(counted, no text)"])
        elif not np.all(np.isfinite(obs)):
            status, message = "diverged", "the state is not finite"
        if status != "ok":
            obs, reward = np.nan_to_num(obs, nan=0.0, posinf=1e30, neginf=-1e30), -self.setup.max_position_error
        if len(self._trail) < TRAIL:
            self._trail.append(state.p.copy())
        return obs, reward, status != "ok", self._k >= self.n_steps, self._info(state, ref, status, message)

    # --- frames --------------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            return None
        from ..outputs.video import HUD_MIN_HEIGHT, FrameRenderer, hud_text, reference_curve

        if self._renderer is None:
            w, h = self._size
            self._renderer = FrameRenderer(self.setup.vehicle.mjmodel, w, h, self._camera)
            self._curve = self._renderer.lift(reference_curve(self.setup))
        fr = self._renderer
        state = self.plant.state()
        ref = self._reference()
        hud = (hud_text(self.setup.name, self._k * self.setup.timestep, float(np.linalg.norm(state.p - ref[0])))
               if self._size[1] >= HUD_MIN_HEIGHT else None)
        frame = fr.render_gl(state.qpos, ref[0], self._curve, fr.lift(np.array(self._trail)), hud)
        return np.ascontiguousarray(frame[::-1])  # OpenGL's rows run bottom up

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
