"""Disturbances the theorem does not cover: noise on what the controller reads, and a delay on what it commands.

The paper's conclusion names noise and model uncertainty as open problems; these let a
scenario (and a campaign) measure how the law fares under them. Both are seeded, so a run
with them is as reproducible as one without.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .control.gains import finite
from .errors import ConfigError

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

    def measure(self, qpos: np.ndarray, qvel: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copies of (qpos, qvel) in the plant's generalized layout (planar or free joint)."""
        n, nw = dim, (1 if dim == 2 else 3)  # the attitude error has nw components too
        z = self.rng.standard_normal(2 * n + 2 * nw)
        qp, qv = qpos.copy(), qvel.copy()
        qp[:n] += self.position * z[:n]
        if dim == 2:
            qp[2] += self.attitude * z[n]
            k = n + 1
        else:
            half = 0.5 * self.attitude * z[n:n + 3]
            ang = math.sqrt(float(half @ half))
            dq = np.concatenate(([math.cos(ang)], (math.sin(ang) / ang if ang > 0 else 1.0) * half))
            qp[3:7] = quat_mul(qpos[3:7], dq)  # R exp(S(sigma n)): a rotation about a body axis
            k = n + 3
        qv[:n] += self.velocity * z[k:k + n]
        qv[n:n + nw] += self.angular_velocity * z[k + n:]
        return qp, qv


def quat_mul(a, b):
    """Hamilton product a b of quaternions [w, x, y, z]."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


class InputDelay:
    """A pure delay of ``steps`` physics steps on the actuator commands, on top of the zero-order hold.

    A command computed at t_k reaches the actuators at t_k + delay; until the first one arrives
    the actuators are idle (zero command).
    """

    def __init__(self, steps: int):
        self.steps = steps
        self.queue: deque = deque()

    def reset(self) -> None:
        self.queue.clear()

    def push(self, k: int, ctrl: np.ndarray) -> None:
        self.queue.append((k + self.steps, ctrl.copy()))

    def release(self, k: int, ctrl: np.ndarray) -> None:
        """Write into ``ctrl`` the latest command due by step k."""
        while self.queue and self.queue[0][0] <= k:
            ctrl[:] = self.queue.popleft()[1]


def from_config(table: dict, dt: float) -> tuple[SensorNoise | None, InputDelay | None]:
    """The ``[disturbance]`` table as (noise, delay); either is None when absent or zero."""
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
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError("disturbance.sensor_noise.seed", f"expected a whole number >= 0, got {seed!r}")
        if any(sig.values()):
            noise = SensorNoise(**sig, seed=seed)
    if "input_delay" in table:
        d = finite("disturbance.input_delay", table["input_delay"])
        steps = round(d / dt)
        if d < 0 or abs(steps * dt - d) > 1e-9 * max(1.0, d):
            raise ConfigError("disturbance.input_delay",
                              f"expected a whole number of physics steps >= 0 (timestep {dt} s), got {d!r}")
        if steps:
            delay = InputDelay(steps)
    return noise, delay
