"""Disturbances the theorem does not cover: noise on what the controller reads, and a delay on what it commands.

The paper's conclusion names noise and model uncertainty as open problems; these let a
scenario (and a campaign) measure how the law fares under them. Both are seeded, so a run
with them is as reproducible as one without.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..support._jit import njit
from ..control.gains import finite
from ..errors import ConfigError
from ..support.validate import whole

#: Keys of ``[disturbance.sensor_noise]``: the standard deviation of white noise on each signal.
NOISE_SIGNALS = ("position", "attitude", "velocity", "angular_velocity")
NOISE_UNITS = {"position": "m", "attitude": "rad", "velocity": "m/s", "angular_velocity": "rad/s"}


@dataclass
class SensorNoise:
    """Zero-mean Gaussian white noise on the state the controller reads, drawn at each control step.

    Position noise is added to p; attitude noise is a small rotation R exp(S(sigma n)) (for a planar
    vehicle, an angle added to the yaw); velocity noise is isotropic, so adding it in the world
    frame (where MuJoCo keeps the linear velocity) has the same law as in the body frame; angular
    velocity noise is added to w. The draws come from one generator seeded with ``seed``.
    """

    position: float = 0.0
    attitude: float = 0.0
    velocity: float = 0.0
    angular_velocity: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.rng = np.random.default_rng(self.seed)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    @property
    def sigmas(self) -> np.ndarray:
        """The four standard deviations in ``NOISE_SIGNALS`` order, as the compiled loop takes them."""
        return np.array([getattr(self, k) for k in NOISE_SIGNALS])

    @staticmethod
    def draw_size(dim: int) -> int:
        """Normal draws per measurement: position, attitude, velocity and angular velocity."""
        nw = 1 if dim == 2 else 3
        return 2 * dim + 2 * nw

    def draws(self, count: int, dim: int) -> np.ndarray:
        """The next ``count`` measurements' draws, one row each (the same stream as ``count`` calls of measure)."""
        return self.rng.standard_normal((count, self.draw_size(dim)))

    def measure(self, qpos: np.ndarray, qvel: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copies of (qpos, qvel) in the plant's generalized layout (planar or free joint)."""
        return noisy(qpos, qvel, dim, self.sigmas, self.draws(1, dim)[0])


@njit
def noisy(qpos, qvel, dim, sig, z):
    """(qpos, qvel) with the noise ``sig`` (``SensorNoise.sigmas``) drawn as ``z`` added; compiled, for the loop."""
    n, nw = dim, (1 if dim == 2 else 3)  # the attitude error has nw components too
    qp, qv = qpos.copy(), qvel.copy()
    for i in range(n):
        qp[i] += sig[0] * z[i]
    if dim == 2:
        qp[2] += sig[1] * z[n]
        k = n + 1
    else:
        hx, hy, hz = 0.5 * sig[1] * z[n], 0.5 * sig[1] * z[n + 1], 0.5 * sig[1] * z[n + 2]
        ang = math.sqrt(hx * hx + hy * hy + hz * hz)
        s = math.sin(ang) / ang if ang > 0 else 1.0
        # q (x) dq with dq = (cos|h|, sin|h| h/|h|): R exp(S(sigma n)), a rotation about a body axis
        bw, bx, by, bz = math.cos(ang), s * hx, s * hy, s * hz
        aw, ax, ay, az = qpos[3], qpos[4], qpos[5], qpos[6]
        qp[3] = aw * bw - ax * bx - ay * by - az * bz
        qp[4] = aw * bx + ax * bw + ay * bz - az * by
        qp[5] = aw * by - ax * bz + ay * bw + az * bx
        qp[6] = aw * bz + ax * by - ay * bx + az * bw
        k = n + 3
    for i in range(n):
        qv[i] += sig[2] * z[k + i]
    for i in range(nw):
        qv[n + i] += sig[3] * z[k + n + i]
    return qp, qv


class InputDelay:
    """A pure delay of ``steps`` physics steps on the actuator commands, on top of the zero-order hold.

    A command computed at t_k reaches the actuators at t_k + delay; until the first one arrives
    the actuators are idle (zero command). The line is a ring of ``steps + 1`` slots (at most one
    command is pushed per step), run by the compiled ``delay_push`` and ``delay_release``.
    """

    def __init__(self, steps: int):
        self.steps = steps
        self.due = np.zeros(steps + 1, dtype=np.int64)
        self.cmds = np.zeros((steps + 1, 0))
        self.ring = np.zeros(2, dtype=np.int64)  # head, length

    def reset(self, n_commands: int | None = None) -> None:
        if n_commands is not None and self.cmds.shape[1] != n_commands:
            self.cmds = np.zeros((self.steps + 1, n_commands))
        self.ring[:] = 0

    def push(self, k: int, ctrl: np.ndarray) -> None:
        if self.cmds.shape[1] != len(ctrl):
            self.reset(len(ctrl))
        delay_push(self.due, self.cmds, self.ring, k + self.steps, ctrl)

    def release(self, k: int, ctrl: np.ndarray) -> None:
        """Write into ``ctrl`` the latest command due by step k."""
        delay_release(self.due, self.cmds, self.ring, k, ctrl)


@njit
def delay_push(due, cmds, ring, at, ctrl):
    """Queue ``ctrl`` to be released at step ``at``."""
    cap = due.shape[0]
    if ring[1] == cap:
        raise ValueError("delay line overflow: more than one command pushed per step")
    slot = (ring[0] + ring[1]) % cap
    due[slot] = at
    cmds[slot, :] = ctrl
    ring[1] += 1


@njit
def delay_release(due, cmds, ring, k, ctrl):
    """Write into ``ctrl`` the latest queued command due by step k, dropping it and any before it."""
    cap = due.shape[0]
    while ring[1] > 0 and due[ring[0]] <= k:
        ctrl[:] = cmds[ring[0], :]
        ring[0] = (ring[0] + 1) % cap
        ring[1] -= 1


def from_config(table: dict, dt: float, duration: float = math.inf) -> tuple[SensorNoise | None, InputDelay | None]:
    """The ``[disturbance]`` table as (noise, delay); either is None when absent or zero.

    A delay at or beyond ``duration`` is refused: no command would ever reach the actuators.
    """
    unknown = sorted(set(table) - {"sensor_noise", "input_delay"})
    if unknown:
        raise ConfigError(f"disturbance.{unknown[0]}", "unknown key (accepted: sensor_noise, input_delay)")
    noise = delay = None
    if "sensor_noise" in table:
        sn = table["sensor_noise"]
        if not isinstance(sn, dict):
            raise ConfigError("disturbance.sensor_noise", "expected a table of " + ", ".join(NOISE_SIGNALS) + ", seed")
        unknown = sorted(set(sn) - {*NOISE_SIGNALS, "seed"})
        if unknown:
            raise ConfigError(f"disturbance.sensor_noise.{unknown[0]}",
                              f"unknown key (accepted: {', '.join(NOISE_SIGNALS)}, seed)")
        sig = {}
        for k in NOISE_SIGNALS:
            x = finite(f"disturbance.sensor_noise.{k}", sn.get(k, 0.0))
            if x < 0:
                raise ConfigError(f"disturbance.sensor_noise.{k}",
                                  f"expected a standard deviation >= 0 ({NOISE_UNITS[k]}), got {x!r}")
            sig[k] = x
        seed = sn.get("seed", 0)
        seed = whole("disturbance.sensor_noise.seed", seed, 0)  # TOML's 64-bit range, as every whole number
        if any(sig.values()):
            noise = SensorNoise(**sig, seed=seed)
    if "input_delay" in table:
        d = finite("disturbance.input_delay", table["input_delay"])
        if d >= duration:
            raise ConfigError("disturbance.input_delay", f"{d!r} s is not shorter than the run ({duration} s): no "
                                                         "command would reach the actuators; accepted: 0 <= delay "
                                                         "< duration, in whole physics steps")
        steps = round(d / dt) if d >= 0 else -1  # -1e308 / dt is inf, whose round() is an OverflowError
        if d < 0 or abs(steps * dt - d) > 1e-9 * max(1.0, d):
            raise ConfigError("disturbance.input_delay",
                              f"expected a whole number of physics steps >= 0 (timestep {dt} s), got {d!r}")
        if steps:
            delay = InputDelay(steps)
    return noise, delay
