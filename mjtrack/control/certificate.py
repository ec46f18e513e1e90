"""What Theorem 1 certifies for given gains: the radius epsilon and rate lambda of (12), and the bound along a run.

From (13), for any gamma > 0, with V3 = 1/2 e'e + 1/2 phi' M^2 phi + c/2 z2' J_a z2 (eq. (9), z2
weighted by c, paper-notes N5):

    V3' <= -e'(k_e M^-1 - gamma/2 I) e - phi' K_phi phi - c z2' K_z2 z2 + |delta|^2 / (2 gamma).

(14) V3' <= -lambda V3 + |delta|^2/(2 gamma) then holds for every lambda with

    lambda <= a - gamma,   a = 2 k_e / lambda_max(M)        (the e term),
    lambda <= lambda_phi  = 2 lambda_min(M^-1 K_phi M^-1)    (the phi term),
    lambda <= lambda_z2   = 2 lambda_min(J_a^-1/2 K_z2 J_a^-1/2)  (the z2 term),

and (15) with ||e||^2 <= 2 V3 gives ||p - p_d|| <= sqrt(2 V3(0) exp(-lambda t) + epsilon^2), with
epsilon^2 = |delta|^2 / (lambda gamma). The smallest epsilon maximises lambda gamma over the
admissible (gamma, lambda): gamma = max(a/2, a - lambda_b), lambda = min(a/2, lambda_b), with
lambda_b = min(lambda_phi, lambda_z2). Section 5's form of the law adds b phi' M D(v) phi + c z2' D_w,a z2
to -V3' (paper-notes H2): the same certificate holds for it where sym(M D(v)) >= 0 and sym(D_w) >= 0,
which ``mjtrack.verdict.theorem1`` checks along every run (paper-notes N10).

Under model mismatch, noise, delay or saturation the certificate is still the nominal model's:
that is what the theorem covers, and how often the bound then fails measures robustness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .gains import Gains


@dataclass(frozen=True)
class Certificate:
    """Theorem 1's guarantee for one set of gains on one nominal model.

    Attributes
    ----------
    epsilon : float
        Radius of the ball that ||p - p_d|| converges to, eq. (12) (m).
    rate : float
        lambda of (14)-(15), the certified exponential rate of V3 (1/s).
    gamma : float
        Young's-inequality weight of (13) at the optimum.
    """

    epsilon: float
    rate: float
    gamma: float

    def envelope(self, t, v3_0: float):
        """sqrt(2 V3(0) exp(-lambda t) + epsilon^2): the bound on ||p(t) - p_d(t)|| that (15) and (9) give."""
        return np.sqrt(2.0 * v3_0 * np.exp(-self.rate * np.asarray(t, float)) + self.epsilon**2)

    @property
    def v3_limit(self) -> float:
        """|delta|^2 / (2 lambda gamma) = epsilon^2 / 2: the level of V3 that (15) converges to."""
        return 0.5 * self.epsilon**2


def certify(gains: Gains, M: np.ndarray, Ja: np.ndarray) -> Certificate:
    """The best (epsilon, lambda) that (13)-(15) certify for ``gains`` on the nominal M and J_a.

    Parameters
    ----------
    gains : Gains
        k_e, K_phi, K_z2, delta and the z2 weight c (which cancels: it scales both z2 terms).
    M : ndarray (n, n)
        The nominal mass matrix (added mass included) the law uses.
    Ja : ndarray (m, m)
        The actuated block of the nominal inertia.

    Returns
    -------
    Certificate
        With epsilon = 0 when delta = 0 (then V3 decays to zero at lambda = min(a, lambda_b)).
    """
    a = 2.0 * gains.ke / float(np.linalg.eigvalsh(M).max())
    Minv = np.linalg.inv(M)
    lam_phi = 2.0 * float(np.linalg.eigvalsh(Minv @ gains.K_phi @ Minv).min())
    w, U = np.linalg.eigh(Ja)
    Jih = U @ np.diag(w**-0.5) @ U.T  # J_a^-1/2
    lam_z2 = 2.0 * float(np.linalg.eigvalsh(Jih @ gains.K_z2 @ Jih).min())
    lam_b = min(lam_phi, lam_z2)
    nd = float(np.linalg.norm(gains.delta))
    if nd == 0.0:
        return Certificate(epsilon=0.0, rate=min(a, lam_b), gamma=0.0)
    gamma = max(0.5 * a, a - lam_b)
    rate = min(0.5 * a, lam_b)
    product = rate * gamma  # 0 when the gains are so small that it underflows: no certificate (inf)
    return Certificate(epsilon=nd / math.sqrt(product) if product > 0 else math.inf, rate=rate, gamma=gamma)
