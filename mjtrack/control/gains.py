"""Controller parameters of Section 3, their validation, and synthesis from Theorem 1(ii)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..support.validate import is_number, number


@dataclass(frozen=True)
class Gains:
    """Parameters of law (8), (10).

    Attributes
    ----------
    ke : float
        k_e > 0 of eq. (6).
    K_phi : ndarray (n, n)
        Symmetric positive definite gain on phi (Step 3).
    K_z2 : ndarray (m, m)
        Symmetric positive definite gain on z2, m actuated angular axes (10).
    delta : ndarray (n,)
        The constant of Assumption 2 (m/s, the units of z1).
    z2_weight : float
        c > 0 in V3 = V2 + c/2 z2' J z2 (c = 1 is the paper's (9)).
    phi_weight : float
        b > 0 in V2 = 1/2 e'e + b/2 phi' M^2 phi (b = 1 is the paper's (9); paper-notes N11).
    h_form : {"section3", "section5"}
        Section 3 puts all of f_v1 in h; Section 5 keeps -D(v) phi out of h, where it adds
        -phi' M D(v) phi to V3' (paper-notes H2).
    """

    ke: float
    K_phi: np.ndarray
    K_z2: np.ndarray
    delta: np.ndarray
    z2_weight: float = 1.0
    h_form: str = "section3"
    phi_weight: float = 1.0

    def check_dims(self, n: int, m: int) -> None:
        """Raise ConfigError unless the shapes fit an n-D vehicle with m actuated angular axes."""
        if self.delta.shape != (n,):
            raise ConfigError("controller.delta", f"expected a list of {n} numbers for this vehicle")
        if self.K_phi.shape != (n, n):
            raise ConfigError("controller.K_phi", f"expected a scalar, {n} diagonal entries or a {n}x{n} matrix")
        if self.K_z2.shape != (m, m):
            raise ConfigError("controller.K_z2", f"expected a scalar, {m} diagonal entries or a {m}x{m} matrix")


def finite(key: str, x) -> float:
    """x as a float, or ConfigError naming ``key`` unless x is a finite number (``mjtrack.support.validate.number``)."""
    return number(key, x)


def positive(key: str, x) -> float:
    """x as a float, or ConfigError naming ``key`` unless x > 0."""
    x = finite(key, x)
    if x <= 0:
        raise ConfigError(key, f"expected a positive number, got {x!r}")
    return x


def spd_matrix(key: str, value, n: int) -> np.ndarray:
    """A symmetric positive definite n x n matrix from a scalar, a diagonal list or a full matrix."""
    accepted = f"a positive scalar, {n} positive diagonal entries or a symmetric positive definite {n}x{n} matrix"
    if is_number(value):
        K = finite(key, value) * np.eye(n)
    elif isinstance(value, list) and len(value) == n and all(not isinstance(r, list) for r in value):
        K = np.diag([finite(key, r) for r in value])
    elif isinstance(value, list) and len(value) == n and all(isinstance(r, list) and len(r) == n for r in value):
        K = np.array([[finite(key, x) for x in r] for r in value])
    else:
        raise ConfigError(key, f"expected {accepted}, got {value!r}")
    if not np.allclose(K, K.T, rtol=0, atol=1e-12 * max(1.0, np.abs(K).max())):
        raise ConfigError(key, f"must be symmetric; expected {accepted}")
    if np.linalg.eigvalsh(K).min() <= 0:
        raise ConfigError(key, f"is not positive definite; expected {accepted}")
    return K


def vector(key: str, value, n: int) -> np.ndarray:
    """A list of n finite numbers as an array, or ConfigError naming ``key``."""
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(key, f"expected a list of {n} numbers, got {value!r}")
    return np.array([finite(key, x) for x in value])


def synthesize(epsilon: float, rate: float, delta: np.ndarray, M: np.ndarray, Ja: np.ndarray,
               z2_weight: float = 1.0, phi_weight: float = 1.0) -> Gains:
    """Gains that certify ||p - p_d|| <= exp(-rate t) c0 + epsilon, as in the proof of Theorem 1(ii).

    gamma = |delta|^2 / (epsilon^2 rate); k_e is the smallest value with
    k_e M^-1 - gamma/2 I >= rate/2 I; K_phi = rate/2 M^2; K_z2 = rate/2 J_a. With V3 weighting
    phi by b and z2 by c, (11) has -b phi'K_phi phi - c z2'K_z2 z2, so (14) holds for every b
    and c (paper-notes N5, N11).

    Parameters
    ----------
    epsilon : float
        Target radius of the limit ball for e (m).
    rate : float
        Target exponential rate lambda of V3 (1/s).
    delta, M, Ja : ndarray
        Assumption 2's delta, the mass matrix and the actuated block of J.
    z2_weight, phi_weight : float
        The weights c of z2 and b of phi in V3.
    """
    nd = float(np.linalg.norm(delta))
    if nd == 0.0:
        raise ConfigError("controller.delta", "synthesis needs delta != 0 (with delta = 0 any k_e > 0 gives epsilon = 0)")
    gamma = nd**2 / (epsilon**2 * rate)
    ke = (rate + gamma) / 2.0 * float(np.linalg.eigvalsh(M).max())
    return Gains(ke=ke, K_phi=rate / 2.0 * M @ M, K_z2=rate / 2.0 * Ja, delta=np.asarray(delta, float),
                 z2_weight=z2_weight, phi_weight=phi_weight)
