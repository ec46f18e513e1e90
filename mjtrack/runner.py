"""The closed loop: fixed physics step, zero-order-hold control, decimated logging, divergence stop."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import _signals, specialise
from .control.law import LawOutput
from .errors import RankError
from .geometry import rot_to_euler
from .logformat import log_columns
from .plants.base import Plant, layout_for
from .plants.mujoco import MujocoPlant
from .plants.ode import OdePlant
from .scenario import Setup

PLANTS = ("mujoco", "ode", "continuous")

#: V3 above this multiple of V3(0) means the loop grew without bound: Theorem 1 keeps V3 below
#: max(V3(0), the limit ball's level) for the continuous law, so only sampling or mismatch gets here.
BLOWUP_FACTOR = 10.0
#: Steps of reference evaluated at once (p_d and three derivatives, vectorized).
REFERENCE_CHUNK = 8192


def make_plant(setup: Setup, kind: str) -> Plant:
    """The plant of ``kind`` (one of ``PLANTS``) for a validated scenario."""
    layout = layout_for(setup.vehicle.model.dim)
    if kind == "mujoco":
        return MujocoPlant(setup.vehicle.mjmodel, layout, setup.timestep, setup.integrator, setup.actuator_limits,
                           setup.added_mass)
    current = np.array(setup.raw.get("environment", {}).get("current", [0.0, 0.0, 0.0]), dtype=float)
    if kind == "ode":
        return OdePlant(setup.vehicle.model, layout, setup.timestep, current=current)
    if kind == "continuous":
        from .plants.continuous import ContinuousPlant

        return ContinuousPlant(setup, layout, current=current)
    raise ValueError(f"plant must be one of {PLANTS}")


@dataclass
class Result:
    """What a run produced: the log, the status, and the metrics for summary.json."""

    columns: list[str]
    log: np.ndarray
    status: str
    message: str
    steps: int
    wall_time_s: float
    max_position_error: float
    max_abs_u1: float
    max_abs_u2: float
    frames: np.ndarray | None = None
    """Rows (t, p_d, |p - p_d|, qpos) at every frame step, when frames were requested."""
    bound: dict | None = None
    """Theorem 1's bound along the run (see ``BoundTracker.metrics``), for the paper's law."""

    def column(self, name: str) -> np.ndarray:
        return self.log[:, self.columns.index(name)]


#: Relative slack of the bound check on ||e||. Round-off is ~1e-15 of the envelope; the zero-order
#: hold perturbs V3' by O(control period): against the continuous-time plant it moves the bound's
#: V3 level by up to 6.0e-4 (hovercraft, 1 ms) and 1.3e-3 (AUV, 5 ms) in the first 20 s, so ||e||
#: by half that, under this slack (tests/test_certificate.py measures it). A longer period is the
#: sampling effect a campaign is meant to show, and fails the check.
BOUND_SLACK = 1e-3


class BoundTracker:
    """Theorem 1's claim checked at every control step: ||p - p_d|| <= sqrt(2 V3(0) e^(-lambda t) + eps^2).

    Also tracks when ||p - p_d|| last left the certified ball, and the measured rate: the largest
    lambda_m with V3(t) - V_inf <= (V3(0) - V_inf) exp(-lambda_m t) at every control step where V3
    is above V_inf = eps^2 / 2, the level (15) converges to (docs/campaigns.md).
    """

    def __init__(self, cert, period: float):
        self.eps, self.lam, self.v_inf, self.period = cert.epsilon, cert.rate, cert.v3_limit, period
        self.v3_0 = math.nan
        self.margin = math.inf
        self.t_out = -math.inf  # last control time with ||e|| > eps
        self.inside = True
        self.lam_m = math.inf

    def update(self, t: float, err: float, v3: float) -> None:
        if t == 0.0:
            self.v3_0 = v3
        bound = math.sqrt(2.0 * self.v3_0 * math.exp(-self.lam * t) + self.eps * self.eps)
        self.margin = min(self.margin, (bound - err) / bound)
        self.inside = err <= self.eps
        if not self.inside:
            self.t_out = t
        excess0 = self.v3_0 - self.v_inf
        if t > 0.0 and v3 > self.v_inf and excess0 > 0.0:
            self.lam_m = min(self.lam_m, -math.log((v3 - self.v_inf) / excess0) / t)

    def metrics(self, finished: bool) -> dict:
        """certified_epsilon_m, certified_lambda_per_s, bound_holds, bound_margin_min, time_to_epsilon_s,
        lambda_measured_per_s (None where undefined: never inside the ball, or V3(0) already below V_inf)."""
        margin = self.margin if math.isfinite(self.margin) else math.nan
        settled = finished and self.inside
        return {
            "certified_epsilon_m": self.eps,
            "certified_lambda_per_s": self.lam,
            "bound_holds": bool(finished and margin >= -BOUND_SLACK),
            "bound_margin_min": margin,
            "time_to_epsilon_s": (0.0 if self.t_out < 0 else self.t_out + self.period) if settled else math.nan,
            "lambda_measured_per_s": self.lam_m if math.isfinite(self.lam_m) else math.nan,
        }


def run(setup: Setup, plant: Plant, progress: Callable[[int, int], None] | None = None,
        frame_every: int | None = None, deadline: float | None = None) -> Result:
    """Simulate a scenario in closed loop.

    The control is computed at t_k = k dt for every ``control_every``-th step and
    held in between; a row is logged every ``log_every`` steps and at the end.
    The run stops with status "diverged" on a non-finite state, a position
    error above ``limits.max_position_error``, a loss of rank of B, or any
    warning from MuJoCo (which resets a state it finds invalid, so nothing
    after it is the vehicle's motion). The message says which came first,
    and whether V3 had already grown without bound (the sampled loop blew up)
    before B lost rank.

    Parameters
    ----------
    setup : Setup
        A validated scenario.
    plant : Plant
        Where the vehicle lives (MuJoCo, the held-input ODE, or the continuous-time ODE).
    progress : callable, optional
        Called as ``progress(steps_done, steps_total)`` at each log row.
    frame_every : int, optional
        Record the full qpos every this many steps, for rendering exactly this run.
    deadline : float, optional
        A ``time.perf_counter()`` value: past it, the run stops with status "timeout".

    Returns
    -------
    Result
    """
    model = setup.controller_model
    dim = model.dim
    law = setup.law
    if law is not None:
        error_at, health_at, rank_at, v3_at = (law.index(k) for k in ("error", "health", "rank", "V3"))
        C, I = law.packed
        control_step = specialise.control_step(law.vehicle)
    acts = model.actuators
    lo, hi, clip = setup.command_limits()

    plant.reset(setup.qpos0, setup.qvel0)
    noise, delay = setup.noise, setup.delay
    for d in (noise, delay):
        if d is not None:
            d.reset()
    tracker = BoundTracker(setup.certificate, setup.control_every * setup.timestep) if law is not None else None
    warnings = plant.warnings  # a list the plant appends MuJoCo's warning texts to
    n_steps = int(round(setup.duration / setup.timestep))
    nq = len(setup.qpos0)
    columns = log_columns(dim, acts.names, nq, len(model.actuated))
    rows = np.full((n_steps // setup.log_every + 2, len(columns)), np.nan)
    n_rows = 0
    ce, le, dt, emax = setup.control_every, setup.log_every, setup.timestep, setup.max_position_error
    Ainv = acts.commands(np.eye(len(acts.names)))  # A^-1, so the hot loop does one product

    layout = layout_for(dim)
    ctrl = plant.ctrl_buffer()
    ctrl[:] = setup.commands if law is None else 0.0
    cmd = ctrl if delay is None else np.zeros_like(ctrl)  # what the law writes; the delay line feeds ctrl
    with np.errstate(over="ignore"):  # open-loop commands may be huge; MuJoCo then warns and the run stops
        u = acts.inputs(ctrl)
    u_max = np.abs(u) if law is None else np.zeros_like(u)
    info = None
    status, message = "ok", ""
    frames = []
    max_err = 0.0
    v3_0 = v3_peak = math.nan
    blowup = None  # (t, V3, |det B| / |det B(0)|, saturated) when V3 first exceeded BLOWUP_FACTOR V3(0)
    rank0 = math.nan
    t0 = time.perf_counter()
    k = 0
    table, chunk_at = None, 0
    with _signals.deferred():  # a signal is raised at the next log row, never inside compiled code
        while True:
            t = k * dt
            if table is None or k - chunk_at >= len(table):
                chunk_at = k
                table = setup.reference.table(np.arange(k, min(k + REFERENCE_CHUNK, n_steps + 1)) * dt)
            ref = table[k - chunk_at]
            qpos, qvel = plant.generalized()
            st = None
            if warnings:
                status, message = "diverged", _warning_message(warnings, t, blowup, v3_0)
                err = math.dist(layout.from_generalized(t, qpos, qvel).p, ref[0])
            elif law is not None and k % ce == 0:
                qpos_m, qvel_m = (qpos, qvel) if noise is None else noise.measure(qpos, qvel, dim)
                u, info = control_step(C, I, layout.kind, acts.A, Ainv, lo, hi, clip, ref, qpos_m, qvel_m, cmd,
                                       u_max)
                if delay is not None:
                    delay.push(k, cmd)
                err, health, v3 = info[error_at], info[health_at], info[v3_at]
                if noise is None:
                    tracker.update(t, err, v3)
                else:  # the theorem bounds the true error, from the true V3(0)
                    st = layout.from_generalized(t, qpos, qvel)
                    v3_true = law(ref, st.p, st.R, st.v, st.w).V3 if k == 0 else v3
                    tracker.update(t, math.dist(st.p, ref[0]), v3_true)
                if k == 0:
                    v3_0 = v3_peak = v3
                    rank0 = info[rank_at]
                elif v3 > v3_peak:
                    v3_peak = v3
                    if blowup is None and v3 > BLOWUP_FACTOR * max(v3_0, 1e-12):
                        saturated = bool(clip and np.any((cmd <= lo) | (cmd >= hi)))
                        blowup = (t, v3, info[rank_at] / rank0 if rank0 > 0 else math.nan, saturated)
                if not info[rank_at] > law.rank_tol:  # cheap test first; the SVD decides
                    try:
                        law.check_rank(LawOutput(u, info, law).B)
                    except RankError as exc:
                        status, message = "diverged", _rank_message(exc, t, v3, blowup, v3_0)
            else:
                st = layout.from_generalized(t, qpos, qvel)
                err = math.dist(st.p, ref[0])
                health = err + st.v.sum() + st.w.sum()
            if status == "ok":
                if not math.isfinite(health):
                    status, message = "diverged", f"non-finite state at t = {t:.3f} s{_blowup_note(blowup, v3_0)}"
                    err = math.inf
                elif err > emax:
                    status, message = "diverged", (f"position error {err:.3g} m exceeds limits.max_position_error = "
                                                   f"{emax} m at t = {t:.3f} s{_blowup_note(blowup, v3_0)}")
            if delay is not None:  # before logging: a row shows the commands held over [t_k, t_k+1)
                delay.release(k, ctrl)
            max_err = max(max_err, err)
            final = k == n_steps or status != "ok"
            if frame_every and k % frame_every == 0:
                frames.append((t, *ref[0], err, *qpos))
            if k % le == 0 or final:
                st = st or layout.from_generalized(t, qpos, qvel)
                out = LawOutput(u, info, law) if info is not None else None
                rows[n_rows] = _row(st, t, ref, u, ctrl, out, dim)
                n_rows += 1
                plant.set_marker(ref[0])
                if progress is not None:
                    progress(k, n_steps)
                _signals.check()
                if deadline is not None and status == "ok" and not final and time.perf_counter() > deadline:
                    status, message, final = "timeout", f"wall-time limit reached at t = {t:.3f} s", True
            if final:
                break
            plant.step(ctrl)
            k += 1
    max_u1, max_u2 = float(u_max[0]), float(u_max[1:].max())
    bound = tracker.metrics(finished=status == "ok") if tracker is not None else None
    return Result(columns, rows[:n_rows], status, message, k, time.perf_counter() - t0, max_err, max_u1, max_u2,
                  np.array(frames) if frame_every else None, bound)


#: B counts as already near-singular when V3 starts to blow up if |det B| fell below this fraction of its start.
NEAR_SINGULAR = 1e-2


def _blowup_note(blowup, v3_0) -> str:
    if blowup is None:
        return ""
    t, v3, rank, saturated = blowup
    if rank < NEAR_SINGULAR:
        why = (f"B of eq. (3) was already near-singular then (|det B| at {rank:.2g} of its initial value), so "
               "Assumption 2 failing along the trajectory drove it")
    elif saturated:
        why = ("with actuators at their limits (physics.actuator_limits), outside Theorem 1, which assumes the "
               "law's inputs are delivered")
    else:
        why = ("with B still well-conditioned, which Theorem 1 rules out for the continuous law: the sampled loop "
               "blew up (control period too long for these gains? see sampling_estimate in summary.json)")
    return f"; before that, at t = {t:.3f} s, V3 had grown from {v3_0:.3g} to {v3:.3g} (over {BLOWUP_FACTOR:g} x V3(0)) {why}"


def _rank_message(exc, t, v3, blowup, v3_0) -> str:
    if blowup is None:
        return f"at t = {t:.3f} s, at a sane state (V3 = {v3:.3g}, V3(0) = {v3_0:.3g}): {exc}"
    if blowup[2] < NEAR_SINGULAR:
        return (f"at t = {t:.3f} s: {exc}. The rank loss came first: B was already near-singular (|det B| at "
                f"{blowup[2]:.2g} of its initial value) at t = {blowup[0]:.3f} s, when V3 began to grow without "
                f"bound ({v3_0:.3g} -> {blowup[1]:.3g})")
    return (f"the state grew without bound first: at t = {blowup[0]:.3f} s V3 had grown from {v3_0:.3g} to "
            f"{blowup[1]:.3g} (over {BLOWUP_FACTOR:g} x V3(0)) with B still well-conditioned, which Theorem 1 rules "
            f"out for the continuous law, so the sampled loop blew up (control period too long for these gains? "
            f"see sampling_estimate in summary.json); B of eq. (3) then lost rank at t = {t:.3f} s, a consequence, "
            "not a failure of Assumption 2")


def _warning_message(warnings, t, blowup, v3_0) -> str:
    text = warnings[0].strip().rstrip(".")
    return (f"MuJoCo warned after the step to t = {t:.3f} s: \"{text}\"; it resets a state it finds invalid, so "
            f"nothing after this is the vehicle's motion{_blowup_note(blowup, v3_0)}")


def _row(st, t, ref, u, ctrl, out, dim):
    attitude = st.qpos[2:3] if dim == 2 else rot_to_euler(st.R)
    e = st.R.T @ (st.p - ref[0])
    # V3 and B belong to the last control update (held between updates).
    law_part = (out.V3, out.V3_dot, out.sigma_min_B) if out is not None else (math.nan,) * 3
    return [t, *st.p, *attitude, *ref[0], *ref[1], *e, *st.v, *st.w, *u, *ctrl, *law_part, *st.qpos]
