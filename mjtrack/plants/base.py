"""The plant interface, and the map between the paper's state and MuJoCo's coordinates."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from ..support._jit import njit
from ..errors import ConfigError
from ..support.geometry import quat_dot, quat_to_rot, quat_to_rot_to, rot2, rot_to_quat


@njit
def planar_read(qpos, qvel):
    """(p, R, v, w) from the planar layout's (qpos, qvel); compiled, for the hot loop too."""
    return planar_read_to(np.empty(2), np.empty((2, 2)), np.empty(2), np.empty(1), qpos, qvel)


@njit
def planar_read_to(p, R, v, w, qpos, qvel):
    """``planar_read`` written into (p, R, v, w): the hot loop's, on its stack (``mjtrack.support.scratch``)."""
    c, s = np.cos(qpos[2]), np.sin(qpos[2])
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
    v[0], v[1] = c * qvel[0] + s * qvel[1], -s * qvel[0] + c * qvel[1]
    p[0], p[1], w[0] = qpos[0], qpos[1], qvel[2]
    return p, R, v, w


class Engine(NamedTuple):
    """A MuJoCo simulation as the compiled loop drives it (``MujocoPlant.engine``)."""

    model: int
    """The mjModel pointer."""
    data: int
    """The mjData pointer."""
    warnings: np.ndarray
    """mjData.warning[:].number, a view: any count above zero is a warning since the last reset."""
    mocap_pos: np.ndarray
    """mjData.mocap_pos, a view (a dummy row when the scene has no reference marker)."""
    marker: int
    """The reference marker's mocap index, or -1."""
    marker_z: float
    """The planar marker's height."""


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
    warnings: list[str]
    """Warnings the engine raised since ``reset`` (MuJoCo's texts); any one ends the run as diverged."""

    def reset(self, qpos: np.ndarray, qvel: np.ndarray) -> None: ...

    def step(self, ctrl: np.ndarray) -> None: ...

    def state(self) -> State:
        """The current state, as fresh arrays."""
        ...

    def generalized(self) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) now, possibly as views the plant reuses: valid until the next ``step``."""
        ...

    def ctrl_buffer(self) -> np.ndarray:
        """An array that ``step`` applies when it is passed back (lets the hot loop write in place)."""
        ...

    def engine(self) -> Engine | None:
        """The MuJoCo simulation the compiled loop can step itself, or None (the runner calls ``step``)."""
        ...

    def stepping(self):
        """A context manager around a run (MuJoCo: the added-mass completion's callback installed)."""
        ...


class Layout:
    """Where the paper's (p, R, v, w) sit in MuJoCo's qpos and qvel; subclasses give the compiled reader."""

    read = None  # (qpos, qvel) -> (p, R, v, w), numba-compiled
    rotation = None  # qpos -> R

    @classmethod
    def from_generalized(cls, t, qpos, qvel) -> State:
        qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
        p, R, v, w = cls.read(qpos, qvel)
        return State(t, p, R, v, w, qpos.copy())


class PlanarLayout(Layout):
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

    #: Index of this layout in the compiled hot loop (mjtrack.sim.hotloop).
    kind = 0
    read = staticmethod(planar_read)

    @staticmethod
    def rotation(qpos):
        return rot2(qpos[2])

    @staticmethod
    def qpos_dot(qpos, R, v, w):
        return np.concatenate((R @ v, w))


@njit
def spatial_read(qpos, qvel):
    """(p, R, v, w) from a free joint's (qpos, qvel); MuJoCo's free-joint linear velocity is in the
    world frame and its angular velocity in the body frame."""
    return spatial_read_to(np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3), qpos, qvel)


@njit
def spatial_read_to(p, R, v, w, qpos, qvel):
    """``spatial_read`` written into (p, R, v, w)."""
    norm = np.sqrt(qpos[3] ** 2 + qpos[4] ** 2 + qpos[5] ** 2 + qpos[6] ** 2)
    quat_to_rot_to(R, qpos[3] / norm, qpos[4] / norm, qpos[5] / norm, qpos[6] / norm)
    for i in range(3):
        v[i] = R[0, i] * qvel[0] + R[1, i] * qvel[1] + R[2, i] * qvel[2]
        p[i], w[i] = qpos[i], qvel[3 + i]
    return p, R, v, w


class SpatialLayout(Layout):
    """A free joint: qpos = (p, quaternion [w, x, y, z]), qvel = (p' in the world frame, w in the body frame)."""

    dim = 3
    kind = 1
    read = staticmethod(spatial_read)

    @staticmethod
    def rotation(qpos):
        q = np.asarray(qpos[3:7], dtype=float)
        return quat_to_rot(q / np.linalg.norm(q))

    @staticmethod
    def to_generalized(p, R, v, w):
        """(qpos, qvel) from position, rotation matrix, body velocity and body angular velocity."""
        return np.concatenate((p, rot_to_quat(R))), np.concatenate((R @ v, w))

    @staticmethod
    def qpos_dot(qpos, R, v, w):
        return np.concatenate((R @ v, quat_dot(qpos[3:7], w)))


def layout_for(dim: int):
    """The coordinate layout for an n-dimensional vehicle."""
    if dim == 2:
        return PlanarLayout
    if dim == 3:
        return SpatialLayout
    raise ConfigError("vehicle", f"no plant layout for {dim}-D vehicles")
