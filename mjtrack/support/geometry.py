"""Skew maps, rotations and attitude conversions for planar and spatial vehicles.

The paper's S(.) (Section 2) is written once for both dimensions so that the
control law never branches on it:

* spatial (n = 3): the angular velocity w is a 3-vector and ``skew(x)`` is the
  3x3 matrix with ``skew(x) @ w = x × w``;
* planar (n = 2): w is the scalar yaw rate, stored as a 1-vector, and
  ``skew(x)`` is the 2x1 column ``[x2, -x1]'``, the in-plane part of
  ``(x1, x2, 0) × (0, 0, w)``.

S(.) and the cross products accept complex arrays (the law's complex step)
and are compiled with numba, so the law's kernel and Python callers share them.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit


@njit
def skew(x):
    """S(x): the matrix with ``S(x) @ w = x × w`` (n x n_w).

    Parameters
    ----------
    x : array_like, shape (2,) or (3,)

    Returns
    -------
    ndarray, shape (2, 1) for planar x, (3, 3) for spatial x.
    """
    if x.shape[0] == 3:
        return skew_to(np.empty((3, 3), dtype=x.dtype), x)
    if x.shape[0] == 2:
        return skew_to(np.empty((2, 1), dtype=x.dtype), x)
    raise ValueError("skew: expected a 2- or 3-vector")


@njit
def skew_to(out, x):
    """``skew`` written into ``out``, (2, 1) or (3, 3) by x's length."""
    out[:, :] = 0.0
    if x.shape[0] == 3:
        out[0, 1], out[0, 2] = -x[2], x[1]
        out[1, 0], out[1, 2] = x[2], -x[0]
        out[2, 0], out[2, 1] = -x[1], x[0]
    else:
        out[0, 0], out[1, 0] = x[1], -x[0]
    return out


@njit
def cross3(a, b):
    """a × b for 3-vectors of any real/complex mix (numba's np.cross needs one dtype)."""
    out = np.full(3, a[0] * b[0] * 0.0)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit
def omega_cross(w, x):
    """S(w) x = w × x for an angular velocity w (1-vector planar, 3-vector spatial)."""
    if x.shape[0] == 2:
        out = np.full(2, w[0] * x[0] * 0.0)
        out[0], out[1] = -w[0] * x[1], w[0] * x[0]
        return out
    return cross3(w, x)


@njit
def moment_cross(a, b):
    """a × b as a moment: a 1-vector (the z component) for planar a, b.

    Two planar angular velocities (1-vectors) are parallel, so their product is 0.
    """
    if a.shape[0] == 1:
        return np.full(1, a[0] * b[0] * 0.0)
    if a.shape[0] == 2:
        return np.full(1, a[0] * b[1] - a[1] * b[0])
    return cross3(a, b)


@njit
def omega_hat(w):
    """The matrix S(w) acting on vectors, so that ``R' dR/dt = S(w)`` (eq. 1b)."""
    n = 2 if w.shape[0] == 1 else 3
    return omega_hat_to(np.empty((n, n), dtype=w.dtype), w)


@njit
def omega_hat_to(out, w):
    """``omega_hat`` written into ``out`` (2 x 2 for a planar rate, else 3 x 3)."""
    if w.shape[0] != 1:
        return skew_to(out, w)
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = 0.0, -w[0], w[0], 0.0
    return out


def rot2(theta):
    """Planar rotation R(theta), body to world (Section 5.1)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@njit
def quat_to_rot(q):
    """Rotation matrix from a unit quaternion [w, x, y, z] (MuJoCo's order)."""
    return quat_to_rot_to(np.empty((3, 3)), q[0], q[1], q[2], q[3])


@njit
def quat_to_rot_to(R, w, x, y, z):
    """``quat_to_rot`` of the unit quaternion (w, x, y, z) written into R."""
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


@njit
def quat_dot(q, w):
    """dq/dt = 1/2 q (0, w) for a body-frame angular velocity w (eq. 1b in quaternions)."""
    out = np.empty(4)
    out[0] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2])
    out[1] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1])
    out[2] = 0.5 * (q[0] * w[1] + q[3] * w[0] - q[1] * w[2])
    out[3] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0])
    return out


def rot_to_quat(R):
    """Unit quaternion [w, x, y, z] with w >= 0 from a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def euler_to_rot(rpy):
    """R = Rz(yaw) Ry(pitch) Rx(roll), the ZYX convention of Fossen [9] used in Fig. 4."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rot_to_euler(R):
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll); pitch in [-pi/2, pi/2]."""
    R = np.asarray(R)
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def is_rotation(R, tol=1e-9):
    """True when R is orthonormal with determinant +1, to tolerance ``tol``."""
    R = np.asarray(R)
    n = R.shape[0]
    return bool(np.allclose(R.T @ R, np.eye(n), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol)


def norms(e: np.ndarray) -> np.ndarray:
    """Each row's Euclidean norm, finite wherever the row is: a start at 1e308 m is legal input, and
    ``np.linalg.norm``'s squares overflow there (those rows are taken by ``np.hypot``, which scales)."""
    with np.errstate(over="ignore"):
        out = np.linalg.norm(e, axis=1)
    big = np.isinf(out) & np.isfinite(e).all(axis=1)
    out[big] = np.hypot.reduce(e[big], axis=1)
    return out
