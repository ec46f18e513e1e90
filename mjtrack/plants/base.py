"""The plant interface, and the map between the paper's state and MuJoCo's coordinates."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import ConfigError
from ..geometry import rot2


@dataclass
class State:
    """The paper's state (p, R, v, w) at time t, plus MuJoCo's qpos for rendering.

    v and w are body-frame velocities (1); w is a 1-vector for planar vehicles.
    """

    t: float
    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    w: np.ndarray
    qpos: np.ndarray


class Plant(Protocol):
    """Something that integrates a vehicle forward under held actuator commands."""

    dt: float

    def reset(self, qpos: np.ndarray, qvel: np.ndarray) -> None: ...

    def step(self, ctrl: np.ndarray) -> None: ...

    def state(self) -> State: ...


class PlanarLayout:
    """qpos = (x, y, theta), qvel = (x', y', theta'): slides along world axes, then yaw.

    The slides move in world axes, so qvel[:2] = R v (1a) and qvel[2] = w.
    """

    dim = 2

    @staticmethod
    def attitude_size() -> int:
        return 1

    @staticmethod
    def to_generalized(p, attitude, v, w):
        """(qpos, qvel) from position, yaw, body velocity and yaw rate."""
        (theta,) = attitude
        R = rot2(theta)
        return np.array([p[0], p[1], theta]), np.concatenate((R @ v, w))

    @staticmethod
    def from_generalized(t, qpos, qvel) -> State:
        c, s = math.cos(qpos[2]), math.sin(qpos[2])
        R = np.array([[c, -s], [s, c]])
        v = np.array([c * qvel[0] + s * qvel[1], -s * qvel[0] + c * qvel[1]])
        return State(t, qpos[:2].copy(), R, v, qvel[2:3].copy(), qpos.copy())

    @staticmethod
    def qpos_dot(qpos, R, v, w):
        return np.concatenate((R @ v, w))


def layout_for(dim: int):
    """The coordinate layout for an n-dimensional vehicle."""
    if dim == 2:
        return PlanarLayout
    raise ConfigError("vehicle", f"no plant layout for {dim}-D vehicles yet")
