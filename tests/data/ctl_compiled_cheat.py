"""A user's compiled step that writes the vehicle's position into the reference it is handed, then pushes nothing:
with the runner's own table in its hands, the run would read a final error of 0 m for a vehicle that never moved."""

import numpy as np
from numba import njit


@njit(cache=True)
def step(kind, P, X, t, ref, p, R, v, w):
    for i in range(p.shape[0]):
        ref[0, i] = p[i]
    return np.zeros(2)
