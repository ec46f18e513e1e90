"""Closed-form predictions of the closed loop, used by tests and the docs.

For a planar vehicle whose M = m I (so Gamma of (4) vanishes and B is
constant), tracking a circle at angular rate w_d, the closed loop (8), (10)
has a relative equilibrium in which e, phi and z2 are constant in the body
frame and w = w_d. From the error dynamics of Section 3:

    e'  = -S(w) e + phi + delta - k_e M^-1 e                 = 0   (Step 1 with (6))
    M phi' = S(M phi) w - M^-1 e - M^-1 K_phi phi + B_b z2   = 0   (Step 3 with u1 = alpha_1)
    c J z2' = -B_b' M phi - K_z2 z2                          = 0   (Step 4 with (10))

z2 is not zero there: the cross term B_b' M phi holds it at -K_z2^-1 B_b' M phi.
Solving the linear system gives the steady error the engine must reproduce.
"""

from __future__ import annotations

import numpy as np

from .control.gains import Gains
from .geometry import omega_hat, skew


def planar_relative_equilibrium(gains: Gains, m: float, turn_rate: float) -> dict[str, np.ndarray]:
    """Steady (e, phi, z2) of the planar closed loop on a circle at ``turn_rate`` rad/s.

    Parameters
    ----------
    gains : Gains
        The law's parameters (k_e, K_phi, K_z2, delta, z2 weight).
    m : float
        Mass, with M = m I2.
    turn_rate : float
        The reference's angular rate w_d (0 for a straight line).

    Returns
    -------
    dict with ``e``, ``phi`` (2-vectors) and ``z2`` (1-vector).
    """
    M = m * np.eye(2)
    Minv = np.eye(2) / m
    S = omega_hat(np.array([turn_rate]))
    Bb = skew(M @ gains.delta)  # Gamma = 0 when M = m I
    A = np.block([
        [-S - gains.ke * Minv, np.eye(2), np.zeros((2, 1))],
        [-Minv, -m * S - Minv @ gains.K_phi, Bb],
        [np.zeros((1, 2)), -Bb.T @ M, -gains.K_z2],
    ])
    x = np.linalg.solve(A, np.concatenate((-gains.delta, np.zeros(3))))
    return {"e": x[:2], "phi": x[2:4], "z2": x[4:]}
