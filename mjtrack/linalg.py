"""Closed-form solves for the 1x1, 2x2 and 3x3 systems of the hot path.

np.linalg.solve costs several microseconds per call on systems this small,
mostly in dispatch; Cramer's rule on Python scalars costs well under one.
Both real and complex arrays work (the law's complex step uses the latter).
"""

from __future__ import annotations

import numpy as np


def det_small(A) -> complex | float:
    """Determinant of a 1x1, 2x2 or 3x3 matrix."""
    n = A.shape[0]
    a = A.ravel().tolist()
    if n == 1:
        return a[0]
    if n == 2:
        return a[0] * a[3] - a[1] * a[2]
    return (a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
            + a[2] * (a[3] * a[7] - a[4] * a[6]))


def solve_small(A, b):
    """x with A x = b for a square A of size 1 to 3.

    Raises
    ------
    np.linalg.LinAlgError
        If A is exactly singular.
    """
    n = A.shape[0]
    if n > 3:
        return np.linalg.solve(A, b)
    a, y = A.ravel().tolist(), b.tolist()
    if n == 1:
        if a[0] == 0:
            raise np.linalg.LinAlgError("Singular matrix")
        return np.array([y[0] / a[0]])
    if n == 2:
        d = a[0] * a[3] - a[1] * a[2]
        if d == 0:
            raise np.linalg.LinAlgError("Singular matrix")
        return np.array([(a[3] * y[0] - a[1] * y[1]) / d, (a[0] * y[1] - a[2] * y[0]) / d])
    c00, c01, c02 = a[4] * a[8] - a[5] * a[7], a[5] * a[6] - a[3] * a[8], a[3] * a[7] - a[4] * a[6]
    d = a[0] * c00 + a[1] * c01 + a[2] * c02
    if d == 0:
        raise np.linalg.LinAlgError("Singular matrix")
    c10, c11, c12 = a[2] * a[7] - a[1] * a[8], a[0] * a[8] - a[2] * a[6], a[1] * a[6] - a[0] * a[7]
    c20, c21, c22 = a[1] * a[5] - a[2] * a[4], a[2] * a[3] - a[0] * a[5], a[0] * a[4] - a[1] * a[3]
    return np.array([(c00 * y[0] + c10 * y[1] + c20 * y[2]) / d,
                     (c01 * y[0] + c11 * y[1] + c21 * y[2]) / d,
                     (c02 * y[0] + c12 * y[1] + c22 * y[2]) / d])
