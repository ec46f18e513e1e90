"""A vehicle's model as one float vector, for compiled code: (n, n_w, len(prm)), prm, M, M^-1, g1, J, J^-1.

numba's dispatch costs per argument, and more per array, so compiled callers take a model packed once
in Python (``vehicle_block``) and read it back as views (``vehicle_of``): the shipped baselines'
constants start with it (``mjtrack.control.compiled``), and so do the continuous-time closed loop's
(``mjtrack.plants.flow``).
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from ..support.scratch import matrix


def vehicle_block(model) -> np.ndarray:
    """``model``'s block: (n, n_w, len(prm)), prm, M, M^-1, g1, J, J^-1, as floats."""
    n, nw = model.dim, model.J.shape[0]
    return np.concatenate([[n, nw, len(model.prm)], model.prm, np.ravel(model.M), np.ravel(model.inverse("M")),
                           model.g1, np.ravel(model.J), np.ravel(model.inverse("J"))]).astype(float)


@njit
def vehicle_of(P):
    """(prm, M, M^-1, g1, J, J^-1, k): the vehicle block at the start of ``P``, and where what follows starts."""
    n, nw, npr = int(P[0]), int(P[1]), int(P[2])
    k = 3
    prm = P[k: k + npr]
    k += npr
    M, Minv = matrix(P, k, n, n), matrix(P, k + n * n, n, n)
    k += 2 * n * n
    g1 = P[k: k + n]
    k += n
    J, Jinv = matrix(P, k, nw, nw), matrix(P, k + nw * nw, nw, nw)
    return prm, M, Minv, g1, J, Jinv, k + 2 * nw * nw
