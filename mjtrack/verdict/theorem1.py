"""Theorem 1's verdict on one run: every check, its margin, and what "held" means. Nothing else decides.

The proof of Theorem 1 gives, along every solution of the closed loop (paper-notes N10):

- (14) and the Comparison Lemma: V3(t) <= V_inf + (V3(0) - V_inf) e^(-lambda t), with
  V_inf = |delta|^2 / (2 lambda gamma) = epsilon^2 / 2. The printed (15), e^(-lambda t) V3(0) + V_inf,
  drops the -V_inf e^(-lambda t) and follows from it. This is the **decay** check, on V3 itself, at
  every control step (where the law evaluates V3).
- with ||e||^2 <= 2 V3 (9): ||p - p_d|| <= sqrt(epsilon^2 + (2 V3(0) - epsilon^2) e^(-lambda t)). This is
  the **error bound**, at every physics step (||e|| is known there). It is the weakest consequence:
  where V3 is mostly phi and z2 its envelope starts far above ||e||, so it rarely fails where the
  decay does.
- all signals bounded: the run is **bounded** when it ends ``ok`` (not diverged, not warned).

Section 5's form of h and u2 keeps -D(v) phi and -D_w z2 as damping (paper-notes H2), which only adds
to -V3' when sym(M D(v)) >= 0 and sym(D_w) >= 0 on the actuated axes. That **damping** condition is
checked at every control step on the state the run visits; where it fails, the run has no
certificate and no verdict (``certified`` false, with the reason).

A run **holds** Theorem 1 when it is certified and all three checks hold; ``holds`` is None when the
verdict is incomplete (no certificate, or a wall-time stop before any violation). **Vacuous** flags a
certificate that says nothing the harness's own divergence limit does not: its envelope never falls
below ``limits.max_position_error`` during the run. Every verdict names its ``plant``: ``continuous``
is the theorem itself (the law inside an adaptive integrator); ``mujoco`` and ``ode`` are the sampled
loop, whose zero-order hold is outside the theorem, so a violation there is a finding about sampling.

The compiled loop (``mjtrack.sim.loop``) folds each step into one small state array with ``error_update``
and ``decay_update``; ``Verdict`` reads it afterwards.
"""

from __future__ import annotations

import math

import numpy as np

from ..support._jit import njit
from .statuses import judged

__all__ = ["SLACK", "Verdict", "clopper_pearson_upper", "decay_update", "error_update"]

#: Relative tolerance of the error-bound and decay checks: round-off only, never the hold's effect.
#: ||e|| = ||R'(p - p_d)|| loses log10(|p| / ||e||) digits to cancellation, V3 likewise through phi =
#: v - R'p_d' + k_e M^-1 e - delta: at positions up to 1e4 m and envelopes down to 1e-3 m that is
#: 1e7 x 2.2e-16 = 2.2e-9 of the envelope at most, and the envelope itself is exact to a few ulp. On the
#: continuous plant LSODA (rtol = atol = 1e-10) adds its local error, under this too in every shipped
#: case (tests/test_theorem1.py measures the smallest margin of each under ``--plant continuous``).
SLACK = 1e-8
#: Relative tolerance of the damping condition: an eigenvalue of sym(M D) or sym(D_w), over the matrix's
#: norm, below -DAMPING_SLACK breaks it (the diagonal forms of the shipped vehicles give exact zeros).
DAMPING_SLACK = 1e-12

#: The verdict's state array by name, in order: V3(0), lambda, epsilon, V_inf; each check's smallest margin, when,
#: and its first violation; (15)'s printed margin, the measured rate, the last time outside epsilon, whether
#: inside now, the envelope's minimum, the last time folded, the damping condition's minimum and when, the slack,
#: and the two checks' robustness.
STATE = ("v3_0", "lam", "eps", "v_inf", "err_margin", "err_t", "err_fail", "dec_margin", "dec_t", "dec_fail",
         "printed_margin", "lam_m", "t_out", "inside", "env_min", "t_last", "damp_min", "damp_t", "slack_at", "err_rob",
         "dec_rob")
# Where each quantity sits in the state array: STATE's names, upper case (tests/test_theorem1.py checks them).
(V3_0, LAM, EPS, V_INF, ERR_MARGIN, ERR_T, ERR_FAIL, DEC_MARGIN, DEC_T, DEC_FAIL, PRINTED_MARGIN, LAM_M, T_OUT,
 INSIDE, ENV_MIN, T_LAST, DAMP_MIN, DAMP_T, SLACK_AT, ERR_ROB, DEC_ROB) = range(len(STATE))
N_STATE = len(STATE)


@njit
def envelope(b, t):
    """sqrt(epsilon^2 + (2 V3(0) - epsilon^2) e^(-lambda t)): the bound on ||p - p_d|| at t."""
    eps2 = b[EPS] * b[EPS]
    return math.sqrt(max(eps2 + (2.0 * b[V3_0] - eps2) * math.exp(-b[LAM] * t), 0.0))


@njit
def _fold(b, at_margin, at_t, at_fail, at_rob, t, bound, value):
    """Fold one check's relative margin (bound - value) / bound at t: its minimum, when, the first violation,
    and its robustness (``robustness_term``)."""
    margin = (bound - value) / bound if bound > 0.0 else (0.0 if value <= 0.0 else -math.inf)
    if margin < b[at_margin]:
        b[at_margin] = margin
        b[at_t] = t
    if margin < -b[SLACK_AT] and math.isnan(b[at_fail]):
        b[at_fail] = t
    if t > 0.0:
        r = robustness_term(margin, b[SLACK_AT], b[LAM], t)
        if r < b[at_rob]:
            b[at_rob] = r


@njit
def robustness_term(margin, slack, lam, t):
    """(margin + slack) / min(1, lambda t): a check's robustness at t > 0, the search objective of falsification.

    Both checks start tight by construction: (14)'s bound equals V3 at t = 0, and the error bound's
    envelope starts at sqrt(2 V3(0)) >= ||e(0)|| ((9), with equality where phi(0) = z2(0) = 0). So each
    margin tends to a limit >= 0 as t -> 0 that no dynamics can push below zero, and a search that
    minimises the plain margin converges onto those starts (hover_falsify_mismatch's four missed
    CMA-ES trials all ended at margins of 0.0002-0.002 at t = 0). Dividing by min(1, lambda t) weighs
    each instant by how much of the theorem's decay has had time to act, and never changes a sign: the
    minimum over t > 0 is < 0 exactly where some margin < -slack, which is where the verdict says the
    check fails. Near t = 0 the decay's term tends to the excess of V3's decay rate over lambda, in
    units of lambda, instead of to 0.
    """
    w = lam * t
    return (margin + slack) / w if 0.0 < w < 1.0 else margin + slack


@njit
def decay_update(b, t, v3, damping):
    """Fold a control step (t, the true V3, the damping condition's smallest relative eigenvalue) into ``b``."""
    if damping < b[DAMP_MIN]:
        b[DAMP_MIN] = damping
        b[DAMP_T] = t
    if t == 0.0:  # the bound starts at V3(0) itself: its margin there is 0 by construction
        b[V3_0] = v3
        return
    decay = math.exp(-b[LAM] * t)
    bound = b[V_INF] + (b[V3_0] - b[V_INF]) * decay
    _fold(b, DEC_MARGIN, DEC_T, DEC_FAIL, DEC_ROB, t, bound, v3)
    printed = b[V3_0] * decay + b[V_INF]  # (15) as printed
    b[PRINTED_MARGIN] = min(b[PRINTED_MARGIN], (printed - v3) / printed if printed > 0.0 else 0.0)
    excess0 = b[V3_0] - b[V_INF]
    if v3 > b[V_INF] and excess0 > 0.0:
        b[LAM_M] = min(b[LAM_M], -math.log((v3 - b[V_INF]) / excess0) / t)


@njit
def error_update(b, t, err):
    """Fold a physics step (t, the true ||p - p_d||) into ``b``; V3(0) must be in already."""
    env = envelope(b, t)
    _fold(b, ERR_MARGIN, ERR_T, ERR_FAIL, ERR_ROB, t, env, err)
    if env < b[ENV_MIN]:
        b[ENV_MIN] = env
    inside = err <= b[EPS]
    b[INSIDE] = 1.0 if inside else 0.0
    if not inside:
        b[T_OUT] = t
    b[T_LAST] = t


def envelope_of(record: dict | None, t: np.ndarray) -> np.ndarray:
    """``envelope`` at the times ``t`` from a run's theorem1 record (NaN where the law never ran)."""
    if not record or record.get("V3_0") is None:
        return np.full(np.shape(t), np.nan)
    eps, lam, v0 = record["epsilon_m"], record["lambda_per_s"], record["V3_0"]
    return np.sqrt(np.maximum(eps * eps + (2.0 * v0 - eps * eps) * np.exp(-lam * np.asarray(t)), 0.0))


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def clopper_pearson_upper(violations: int, n: int, level: float = 0.95) -> float | None:
    """The one-sided Clopper-Pearson upper bound on a violation probability from ``violations`` of ``n``.

    0 of 256 gives 1 - 0.05^(1/256) = 1.16 %. None for n = 0.
    """
    if n <= 0:
        return None
    if violations >= n:
        return 1.0
    from scipy.stats import beta

    return float(beta.ppf(level, violations + 1, n - violations))


class Verdict:
    """Theorem 1 checked along one run of the paper's law (see the module's notes).

    Parameters
    ----------
    cert : Certificate
        ``epsilon``, ``rate`` and ``v3_limit`` of Theorem 1 for the law's gains on its nominal model.
    dt : float
        The physics step (s): the error bound's resolution, and so ``time_to_epsilon_s``'s.
    plant : str
        Where the run's vehicle lives: "mujoco" or "ode" (the sampled loop), "continuous" (the theorem).
    max_position_error : float
        The scenario's ``limits.max_position_error`` (m): what ``vacuous`` compares the envelope with.
    """

    def __init__(self, cert, dt: float, plant: str, max_position_error: float):
        self.cert, self.dt, self.plant, self.max_position_error = cert, dt, plant, max_position_error
        b = np.full(N_STATE, math.nan)
        b[[LAM, EPS, V_INF, SLACK_AT]] = cert.rate, cert.epsilon, cert.v3_limit, SLACK
        b[[ERR_MARGIN, DEC_MARGIN, PRINTED_MARGIN, LAM_M, ENV_MIN, DAMP_MIN, ERR_ROB, DEC_ROB]] = math.inf
        b[[T_OUT, T_LAST]] = -math.inf
        b[INSIDE] = 0.0
        self.state = b

    def record(self, status: str, e0: float) -> dict:
        """The ``theorem1`` record of summary.json for a run that ended with ``status``.

        Parameters
        ----------
        status : str
            The run's status: "ok", "diverged" or "timeout".
        e0 : float
            ||p(0) - p_d(0)||, for ``envelope_ratio``.
        """
        b = self.state
        started = math.isfinite(b[V3_0])
        certified = bool(started and b[DAMP_MIN] >= -DAMPING_SLACK)
        if not started:
            reason = "the law never ran (the run stopped before its first control step)"
        elif not certified:
            reason = (f"Section 5's damping adds energy: sym(M D(v)) or sym(D_w) has an eigenvalue of "
                      f"{b[DAMP_MIN]:.3g} of its norm at t = {b[DAMP_T]:.3f} s (H2 needs both >= 0), so Theorem 1 "
                      "does not cover this form on this vehicle")
        else:
            reason = None
        # Only a judged run has a verdict (mjtrack.verdict.statuses): a timeout stopped for the clock's reason, not the vehicle's
        decided = started and judged(status)
        err_holds = bool(b[ERR_MARGIN] >= -SLACK) if decided else None
        dec_holds = bool(b[DEC_MARGIN] >= -SLACK) if decided else None
        bounded = {"ok": True, "diverged": False}.get(status)
        checks = (err_holds, dec_holds, bounded)
        if not certified:
            holds = None
        elif False in checks:
            holds = False
        else:
            holds = None if None in checks else True
        env_min = float(b[ENV_MIN])
        emax = self.max_position_error
        vacuous = bool(started and env_min >= emax)
        why_vacuous = None
        if vacuous:
            why_vacuous = (f"epsilon = {self.cert.epsilon:.4g} m is at least limits.max_position_error = {emax:g} m"
                           if self.cert.epsilon >= emax else
                           f"the envelope never fell below limits.max_position_error = {emax:g} m (it ends at "
                           f"{env_min:.4g} m at t = {b[T_LAST]:.3f} s)")
        settled = status == "ok" and b[INSIDE] > 0
        v3_0 = float(b[V3_0])
        return {
            "plant": self.plant,
            "loop": "continuous" if self.plant == "continuous" else "sampled",
            "epsilon_m": float(self.cert.epsilon),
            "lambda_per_s": float(self.cert.rate),
            "V3_0": _num(v3_0),
            "V3_limit": float(self.cert.v3_limit),
            "envelope_ratio": _num(math.sqrt(2.0 * v3_0) / e0) if started and e0 > 0 else None,
            "certified": certified,
            "reason": reason,
            "error_bound": {"holds": err_holds, "margin_min": _num(b[ERR_MARGIN]), "t_margin_min_s": _num(b[ERR_T]),
                            "t_first_violation_s": _num(b[ERR_FAIL]), "robustness": _num(b[ERR_ROB]) if decided else None},
            "decay": {"holds": dec_holds, "margin_min": _num(b[DEC_MARGIN]), "t_margin_min_s": _num(b[DEC_T]),
                      "t_first_violation_s": _num(b[DEC_FAIL]), "printed_15_margin_min": _num(b[PRINTED_MARGIN]),
                      "lambda_measured_per_s": _num(b[LAM_M]), "robustness": _num(b[DEC_ROB]) if decided else None},
            "bounded": bounded,
            "holds": holds,
            "vacuous": vacuous,
            "vacuous_reason": why_vacuous,
            "time_to_epsilon_s": (0.0 if b[T_OUT] < 0 else float(b[T_OUT]) + self.dt) if settled else None,
            "slack": SLACK,
        }


#: The ``theorem1`` entries a campaign's runs.csv carries, as dotted column names (``flatten``).
COLUMNS = ("theorem1.holds", "theorem1.error_bound.holds", "theorem1.error_bound.margin_min",
           "theorem1.error_bound.robustness", "theorem1.decay.holds", "theorem1.decay.margin_min",
           "theorem1.decay.robustness", "theorem1.decay.lambda_measured_per_s",
           "theorem1.bounded", "theorem1.certified", "theorem1.vacuous", "theorem1.envelope_ratio",
           "theorem1.epsilon_m", "theorem1.lambda_per_s", "theorem1.plant", "theorem1.time_to_epsilon_s")
#: The columns of ``COLUMNS`` that hold true, false or nothing, and the one that holds text; the rest are numbers.
BOOLEAN_COLUMNS = ("theorem1.holds", "theorem1.error_bound.holds", "theorem1.decay.holds", "theorem1.bounded",
                   "theorem1.certified", "theorem1.vacuous")
TEXT_COLUMNS = ("theorem1.plant",)
#: The checks a campaign counts, each a column of ``COLUMNS``.
CHECKS = ("holds", "error_bound", "decay", "bounded")


def flatten(record: dict | None) -> dict:
    """The ``COLUMNS`` of one run's theorem1 record (all None for a run without the law)."""
    out = {}
    for col in COLUMNS:
        v = record
        for part in col.split(".")[1:]:
            v = v.get(part) if isinstance(v, dict) else None
        out[col] = v
    return out


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.3g} %"


def describe(record: dict) -> str:
    """One line for a run's theorem1 record: the verdict, each check with its margin, and the plant."""
    where = f"on {record['plant']} ({record['loop']} loop)"
    if not record["certified"]:
        return f"Theorem 1 {where}: no certificate - {record['reason']}"
    verdict = {True: "holds", False: "violated", None: "undecided"}[record["holds"]]
    eb, dc = record["error_bound"], record["decay"]

    def check(name, part, extra=""):
        if part["holds"] is None:
            return f"{name} undecided"
        if part["holds"]:
            return f"{name} holds (margin {_pct(part['margin_min'])}{extra})"
        return f"{name} fails from t = {part['t_first_violation_s']:.4g} s (margin {_pct(part['margin_min'])}{extra})"

    rate = dc["lambda_measured_per_s"]
    rate = "" if rate is None else f"; V3's rate {rate:.3g} /s, certified {record['lambda_per_s']:.3g} /s"
    bounded = {True: "bounded", False: "not bounded (diverged)", None: "boundedness undecided"}[record["bounded"]]
    line = (f"Theorem 1 {where}: {verdict} - {check('error bound', eb)}, {check('decay (15)', dc, rate)}, "
            f"{bounded}")
    if record["vacuous"]:
        line += f"; vacuous: {record['vacuous_reason']}"
    return line


def describe_campaign(part: dict) -> str:
    """One line for a campaign's (or a group's) ``verdicts``: each check's count and its 95 % bound."""
    c = part["checks"]
    plant = part["plant"] if isinstance(part["plant"], str) else ", ".join(part["plant"]) or "-"

    def one(name):
        x = c[name]
        return f"{name.replace('_', ' ')} {x['held']}/{x['runs']}"

    up = c["holds"]["violation_upper_95"]
    bound = "" if up is None else f" (violation probability < {_pct(up)} at 95 %)"
    return (f"Theorem 1 on {plant}: held in {c['holds']['held']} of {c['holds']['runs']} judged runs{bound}; "
            f"{', '.join(one(n) for n in ('error_bound', 'decay', 'bounded'))}; {part['vacuous']} vacuous, "
            f"{part['uncertified']} uncertified apart")
