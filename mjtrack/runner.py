"""The closed loop: fixed physics step, zero-order-hold control, decimated logging, divergence stop."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import _signals
from .control.law import LawOutput
from .errors import RankError
from .geometry import rot_to_euler
from .hotloop import control_step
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


def log_columns(dim: int, actuator_names: tuple[str, ...], nq: int, n_u2: int) -> list[str]:
    """Column names of log.csv for an n-dimensional vehicle with ``n_u2`` torques."""
    axes = "xyz"[:dim]
    vel = ("u", "v", "w")[:dim]
    rates = ("r",) if dim == 2 else ("p", "q", "r")
    attitude = ("yaw",) if dim == 2 else ("roll", "pitch", "yaw")
    return (["t", *axes, *attitude, *(f"{a}_d" for a in axes), *(f"{a}dot_d" for a in axes),
             *(f"e_{a}" for a in axes), *vel, *rates, "u1", *(f"u2_{i}" for i in range(n_u2)),
             *(f"ctrl_{n}" for n in actuator_names), "V3", "V3_dot", "sigma_min_B"]
            + [f"qpos_{i}" for i in range(nq)])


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

    def column(self, name: str) -> np.ndarray:
        return self.log[:, self.columns.index(name)]


def run(setup: Setup, plant: Plant, progress: Callable[[int, int], None] | None = None,
        frame_every: int | None = None) -> Result:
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

    Returns
    -------
    Result
    """
    veh = setup.vehicle
    model = setup.controller_model
    dim = model.dim
    law = setup.law
    if law is not None:
        error_at, health_at, rank_at, v3_at = (law.index(k) for k in ("error", "health", "rank", "V3"))
        C, I = law.packed
    acts = model.actuators
    lo, hi, clip = setup.command_limits()

    plant.reset(setup.qpos0, setup.qvel0)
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
    with np.errstate(over="ignore"):  # open-loop commands may be huge; MuJoCo then warns and the run stops
        u = acts.inputs(ctrl)
    u_max = np.abs(u) if law is None else np.zeros_like(u)
    info = None
    status, message = "ok", ""
    frames = []
    max_err = 0.0
    v3_0 = v3_peak = math.nan
    blowup = None  # (t, V3, |det B| / |det B(0)|) when V3 first exceeded BLOWUP_FACTOR V3(0)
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
                u, info = control_step(C, I, layout.kind, acts.A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl, u_max)
                err, health, v3 = info[error_at], info[health_at], info[v3_at]
                if k == 0:
                    v3_0 = v3_peak = v3
                    rank0 = info[rank_at]
                elif v3 > v3_peak:
                    v3_peak = v3
                    if blowup is None and v3 > BLOWUP_FACTOR * max(v3_0, 1e-12):
                        blowup = (t, v3, info[rank_at] / rank0 if rank0 > 0 else math.nan)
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
            if final:
                break
            plant.step(ctrl)
            k += 1
    max_u1, max_u2 = float(u_max[0]), float(u_max[1:].max())
    return Result(columns, rows[:n_rows], status, message, k, time.perf_counter() - t0, max_err, max_u1, max_u2,
                  np.array(frames) if frame_every else None)


#: B counts as already near-singular when V3 starts to blow up if |det B| fell below this fraction of its start.
NEAR_SINGULAR = 1e-2


def _blowup_note(blowup, v3_0) -> str:
    if blowup is None:
        return ""
    t, v3, rank = blowup
    why = (f"B of eq. (3) was already near-singular then (|det B| at {rank:.2g} of its initial value), so "
           "Assumption 2 failing along the trajectory drove it" if rank < NEAR_SINGULAR else
           "with B still well-conditioned, which Theorem 1 rules out for the continuous law: the sampled loop "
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
