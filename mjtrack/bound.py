"""Theorem 1's claim checked along a run: ||p - p_d|| <= sqrt(2 V3(0) e^(-lambda t) + eps^2).

The state is one small array, so the compiled loop (``mjtrack.loop``) updates it at every
control step with ``bound_update`` and Python reads it afterwards through ``BoundTracker``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

#: Relative slack of the bound check on ||e||. Round-off is ~1e-15 of the envelope; the zero-order
#: hold perturbs V3' by O(control period): against the continuous-time plant it moves the bound's
#: V3 level by up to 6.0e-4 (hovercraft, 1 ms) and 1.3e-3 (AUV, 5 ms) in the first 20 s, so ||e||
#: by half that, under this slack (tests/test_certificate.py measures it). A longer period is the
#: sampling effect a campaign is meant to show, and fails the check.
BOUND_SLACK = 1e-3

# Where each quantity sits in the tracker's state array.
V3_0, MARGIN, T_OUT, INSIDE, LAM_M, EPS, LAM, V_INF = range(8)


@njit
def bound_update(b, t, err, v3):
    """Fold the control step (t, ||e||, V3) into the tracker state ``b``."""
    if t == 0.0:
        b[V3_0] = v3
    bound = math.sqrt(2.0 * b[V3_0] * math.exp(-b[LAM] * t) + b[EPS] * b[EPS])
    b[MARGIN] = min(b[MARGIN], (bound - err) / bound)
    inside = err <= b[EPS]
    b[INSIDE] = 1.0 if inside else 0.0
    if not inside:
        b[T_OUT] = t
    excess0 = b[V3_0] - b[V_INF]
    if t > 0.0 and v3 > b[V_INF] and excess0 > 0.0:
        b[LAM_M] = min(b[LAM_M], -math.log((v3 - b[V_INF]) / excess0) / t)


class BoundTracker:
    """Theorem 1's bound at every control step, when ||p - p_d|| last left the certified ball, and the rate.

    The measured rate is the largest lambda_m with V3(t) - V_inf <= (V3(0) - V_inf) exp(-lambda_m t)
    at every control step where V3 is above V_inf = eps^2 / 2, the level (15) converges to
    (docs/campaigns.md).

    Parameters
    ----------
    cert : Certificate
        ``epsilon``, ``rate`` and ``v3_limit`` of Theorem 1 (``mjtrack.control.certificate``).
    period : float
        The control period (s): the resolution of ``time_to_epsilon_s``.
    """

    def __init__(self, cert, period: float):
        self.period = period
        self.state = np.array([math.nan, math.inf, -math.inf, 1.0, math.inf, cert.epsilon, cert.rate,
                               cert.v3_limit])

    def update(self, t: float, err: float, v3: float) -> None:
        bound_update(self.state, float(t), float(err), float(v3))

    def metrics(self, finished: bool) -> dict:
        """certified_epsilon_m, certified_lambda_per_s, bound_holds, bound_margin_min, time_to_epsilon_s,
        lambda_measured_per_s (None where undefined: never inside the ball, or V3(0) already below V_inf)."""
        b = self.state
        margin = b[MARGIN] if math.isfinite(b[MARGIN]) else math.nan
        settled = finished and b[INSIDE] > 0
        return {
            "certified_epsilon_m": float(b[EPS]),
            "certified_lambda_per_s": float(b[LAM]),
            "bound_holds": bool(finished and margin >= -BOUND_SLACK),
            "bound_margin_min": float(margin),
            "time_to_epsilon_s": (0.0 if b[T_OUT] < 0 else float(b[T_OUT]) + self.period) if settled else math.nan,
            "lambda_measured_per_s": float(b[LAM_M]) if math.isfinite(b[LAM_M]) else math.nan,
        }
