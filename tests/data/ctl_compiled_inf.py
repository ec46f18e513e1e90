"""A compiled step that answers an infinite surge force after t = 0.05 s (tests/test_controllers.py)."""
import numpy as np
from numba import njit


@njit(cache=True)
def step(kind, P, X, t, ref, p, R, v, w):
    u = np.zeros(2)
    if t > 0.05:
        u[0] = np.inf  # each fan's command is then +inf, which the actuators' clip makes finite
    return u
