"""A run's outcome as data: why it ended, the facts behind that, and the one sentence mjtrack prints for it.

Drake's ``SimulatorStatus`` is the model: the simulator returns a reason from one enumeration and the
facts, and a message is made from them, never edited. ``runner.run`` fills an ``Outcome``; the continuous
rerun (``diagnose``) adds its verdict with ``with_rerun``; summary.json carries ``Outcome.record()`` as
``outcome``, and its ``message`` is ``Outcome.sentence()``, which the command line, the report and the API
all print.
"""

from __future__ import annotations

import dataclasses
import enum


def too_far(error_m: float, limit_m: float) -> str:
    """The sentence for an error past ``limits.max_position_error``, the error printed to as many digits as
    show it past the limit: at three it could read "5 m exceeds ... 5.004 m"."""
    digits = 3
    while digits < 17 and not float(f"{error_m:.{digits}g}") > limit_m:
        digits += 1
    limit = f"{limit_m:g}" if float(f"{limit_m:g}") == limit_m else repr(float(limit_m))  # never rounded up past the error
    return f"position error {error_m:.{digits}g} m exceeds limits.max_position_error = {limit} m"


class Reason(str, enum.Enum):
    """Why a run ended: one of these, each with the status a run so ended has (``STATUS``)."""

    REACHED_END = "reached_end"
    """It ran its duration."""
    MUJOCO_WARNED = "mujoco_warned"
    """MuJoCo raised a warning (it resets a state it finds invalid): nothing after is the vehicle's motion."""
    NON_FINITE = "non_finite"
    """The state, or a controller's answer, was not finite."""
    TOO_FAR = "too_far"
    """The position error passed ``limits.max_position_error``."""
    RANK_LOST = "rank_lost"
    """B of eq. (3) lost rank (Assumption 2): the law is undefined there."""
    CONTROLLER_FAILED = "controller_failed"
    """A user's controller raised, answered wrongly, or its process ended."""
    WALL_TIME = "wall_time"
    """The wall-time limit was reached."""


STATUS = {Reason.REACHED_END: "ok", Reason.MUJOCO_WARNED: "diverged", Reason.NON_FINITE: "diverged",
          Reason.TOO_FAR: "diverged", Reason.RANK_LOST: "diverged", Reason.CONTROLLER_FAILED: "error",
          Reason.WALL_TIME: "timeout"}

#: V3 above this multiple of V3(0) means the loop grew without bound: Theorem 1 keeps V3 below max(V3(0), the
#: limit ball's level) for the continuous law, so only sampling or mismatch gets here. The loop records the
#: state when V3 first passes it (``Blowup``).
BLOWUP_FACTOR = 10.0
#: B counts as already near-singular at the blow-up if |det B| fell below this fraction of its start.
NEAR_SINGULAR = 1e-2


@dataclasses.dataclass(frozen=True)
class Blowup:
    """The state when V3 first exceeded ``BLOWUP_FACTOR`` V3(0): what came first, B's rank or the growth."""

    t_s: float
    v3: float
    v3_0: float
    det_b_ratio: float
    """|det B| then, over its value at t = 0."""
    saturated: bool
    """Whether an actuator was at its limit then (outside Theorem 1, which assumes its inputs delivered)."""

    @property
    def near_singular(self) -> bool:
        return self.det_b_ratio < NEAR_SINGULAR


@dataclasses.dataclass(frozen=True)
class Rerun:
    """The continuous-time rerun of a diverged run of the paper's law (``mjtrack.sim.diagnose``)."""

    cause: str
    """"sampled loop" (the rerun stayed bounded), "the law" (it diverged too) or "undetermined"."""
    until_s: float
    status: str
    message: str
    max_position_error_m: float
    wall_time_s: float
    budget_s: float

    def sentence(self) -> str:
        if self.cause == "sampled loop":
            return (f"rerun in continuous time from the same start, the law stays bounded to t = {self.until_s:.3g} s "
                    f"(max error {self.max_position_error_m:.3g} m): the sampled loop diverged (a control period "
                    "too long for these gains, or the engine's integration), not the law")
        if self.cause == "the law":
            return (f"rerun in continuous time from the same start, the law diverges too ({self.message}): the "
                    "law itself fails here, not the sampling")
        return (f"a continuous-time rerun from the same start did not decide it ({self.status}: {self.message}; "
                f"its budget is {self.budget_s:g} s of wall time)")

    def record(self) -> dict:
        """summary.json's ``divergence_cause``."""
        return {"cause": self.cause, "sentence": self.sentence(), "rerun_until_s": self.until_s,
                "rerun_status": self.status, "rerun_message": self.message,
                "rerun_max_position_error_m": self.max_position_error_m, "rerun_wall_time_s": self.wall_time_s}

    @property
    def decided(self) -> bool:
        return self.cause != "undetermined"


@dataclasses.dataclass(frozen=True)
class Outcome:
    """Why a run ended (``reason``), when (``t_s``), and the facts behind it.

    ``detail`` is the text of what ended it, where something said one (MuJoCo's warning, the rank check's,
    a controller's failure as mjtrack words it), one printable line; ``error_m`` and ``limit_m`` the
    position error that passed the limit; ``blowup`` the state when V3 first blew up, if it did before
    the end; ``rerun`` the continuous rerun's verdict, for a diverged run of the law.
    """

    reason: Reason
    t_s: float
    detail: str = ""
    error_m: float | None = None
    limit_m: float | None = None
    v3: float | None = None
    """V3 where the run ended (the law's runs)."""
    v3_0: float | None = None
    blowup: Blowup | None = None
    rerun: Rerun | None = None

    @property
    def status(self) -> str:
        return STATUS[self.reason]

    def with_rerun(self, rerun: Rerun) -> "Outcome":
        return dataclasses.replace(self, rerun=rerun)

    def sentence(self) -> str:
        """The one sentence for this outcome: "" for an ok run."""
        r, t = self.reason, self.t_s
        if r is Reason.REACHED_END:
            return ""
        if r is Reason.WALL_TIME:
            return f"wall-time limit reached at t = {t:.3f} s"
        if r is Reason.CONTROLLER_FAILED:
            return self.detail
        if r is Reason.MUJOCO_WARNED:
            text = self.detail.strip().rstrip(".") or "a warning without text"
            head = (f"MuJoCo warned after the step to t = {t:.3f} s: \"{text}\"; it resets a state it finds invalid, "
                    "so nothing after this is the vehicle's motion")
        elif r is Reason.NON_FINITE:
            head = f"non-finite state at t = {t:.3f} s"
        elif r is Reason.TOO_FAR:
            head = f"{too_far(self.error_m, self.limit_m)} at t = {t:.3f} s"
        else:
            head = self._rank_lost()
        if r is not Reason.RANK_LOST and self.blowup is not None:
            head += self._blowup_note()
        return head if self.rerun is None else f"{head}; {self.rerun.sentence()}"

    def _guess(self) -> str:
        """The log's guess at a blow-up's cause, where no continuous rerun has decided it."""
        b = self.blowup
        if self.rerun is not None and self.rerun.decided:
            return ""
        if b.near_singular:
            return ", so Assumption 2 failing along the trajectory drove it"
        return (", which Theorem 1 rules out for the continuous law: the sampled loop blew up (control period too "
                "long for these gains? see sampling_estimate in summary.json)")

    def _blowup_note(self) -> str:
        b = self.blowup
        if b.near_singular:
            why = f"with B of eq. (3) already near-singular (|det B| at {b.det_b_ratio:.2g} of its initial value)"
        elif b.saturated:
            why = ("with actuators at their limits (physics.actuator_limits), outside Theorem 1, which assumes the "
                   "law's inputs are delivered")
        else:
            why = "with B still well-conditioned"
        guess = "" if b.saturated and not b.near_singular else self._guess()
        return (f"; before that, at t = {b.t_s:.3f} s, V3 had grown from {b.v3_0:.3g} to {b.v3:.3g} "
                f"(over {BLOWUP_FACTOR:g} x V3(0)) {why}{guess}")

    def _rank_lost(self) -> str:
        b, t = self.blowup, self.t_s
        if b is None:
            return f"at t = {t:.3f} s, at a sane state (V3 = {self.v3:.3g}, V3(0) = {self.v3_0:.3g}): {self.detail}"
        if b.near_singular:
            return (f"at t = {t:.3f} s: {self.detail}. The rank loss came first: B was already near-singular "
                    f"(|det B| at {b.det_b_ratio:.2g} of its initial value) at t = {b.t_s:.3f} s, when V3 began to "
                    f"grow without bound ({b.v3_0:.3g} -> {b.v3:.3g})")
        guess = "" if self.rerun is not None and self.rerun.decided else (
            ", which Theorem 1 rules out for the continuous law, so the sampled loop blew up (control period too long "
            "for these gains? see sampling_estimate in summary.json)")
        return (f"the state grew without bound first: at t = {b.t_s:.3f} s V3 had grown from {b.v3_0:.3g} to "
                f"{b.v3:.3g} (over {BLOWUP_FACTOR:g} x V3(0)) with B still well-conditioned{guess}; B of eq. (3) then "
                f"lost rank at t = {t:.3f} s, a consequence, not a failure of Assumption 2")

    def record(self) -> dict:
        """summary.json's ``outcome``: the reason and its facts, as fields."""
        out = {"reason": self.reason.value, "t_s": self.t_s, "detail": self.detail or None,
               "error_m": self.error_m, "limit_m": self.limit_m, "v3": self.v3, "v3_0": self.v3_0,
               "blowup": dataclasses.asdict(self.blowup) if self.blowup is not None else None,
               "rerun": None}
        if self.rerun is not None:
            out["rerun"] = {k: v for k, v in dataclasses.asdict(self.rerun).items() if k != "message"}
        return out
