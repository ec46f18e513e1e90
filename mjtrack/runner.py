"""The closed loop: fixed physics step, zero-order-hold control, decimated logging, divergence stop."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .control.law import LawOutput
from .errors import RankError
from .geometry import rot_to_euler
from .hotloop import control_step
from .plants.base import Plant, layout_for
from .plants.mujoco import MujocoPlant
from .plants.ode import OdePlant
from .scenario import Setup

PLANTS = ("mujoco", "ode")


def make_plant(setup: Setup, kind: str) -> Plant:
    """The plant of ``kind`` ("mujoco" or "ode") for a validated scenario."""
    layout = layout_for(setup.vehicle.model.dim)
    if kind == "mujoco":
        return MujocoPlant(setup.vehicle.mjmodel, layout, setup.timestep, setup.integrator, setup.actuator_limits,
                           setup.added_mass)
    if kind == "ode":
        return OdePlant(setup.vehicle.model, layout, setup.timestep)
    raise ValueError(f"plant must be one of {PLANTS}")


def log_columns(dim: int, actuator_names: tuple[str, ...], nq: int) -> list[str]:
    """Column names of log.csv for an n-dimensional vehicle."""
    axes = "xyz"[:dim]
    vel = ("u", "v", "w")[:dim]
    rates = ("r",) if dim == 2 else ("p", "q", "r")
    attitude = ("yaw",) if dim == 2 else ("roll", "pitch", "yaw")
    n_u2 = 1 if dim == 2 else 2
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
    error above ``limits.max_position_error``, or a loss of rank of B.

    Parameters
    ----------
    setup : Setup
        A validated scenario.
    plant : Plant
        Where the vehicle lives (MuJoCo or the ODE cross-check).
    progress : callable, optional
        Called as ``progress(steps_done, steps_total)`` at each log row.
    frame_every : int, optional
        Record the full qpos every this many steps, for rendering exactly this run.
    """
    veh = setup.vehicle
    model = setup.controller_model
    dim = model.dim
    law = setup.law
    if law is not None:
        error_at, health_at, rank_at = (law._slices[k][0] for k in ("error", "health", "rank"))
    acts = model.actuators
    lo, hi = veh.mjmodel.actuator_ctrlrange[:, 0].copy(), veh.mjmodel.actuator_ctrlrange[:, 1].copy()
    limited = setup.actuator_limits & veh.mjmodel.actuator_ctrllimited.astype(bool)
    lo[~limited], hi[~limited] = -np.inf, np.inf
    clip = bool(limited.any())

    plant.reset(setup.qpos0, setup.qvel0)
    n_steps = int(round(setup.duration / setup.timestep))
    nq = len(setup.qpos0)
    columns = log_columns(dim, acts.names, nq)
    rows = np.full((n_steps // setup.log_every + 2, len(columns)), np.nan)
    n_rows = 0
    ce, le, dt, emax = setup.control_every, setup.log_every, setup.timestep, setup.max_position_error
    table = setup.reference_table
    Ainv = acts.commands(np.eye(len(acts.names)))  # A^-1, so the hot loop does one product

    layout = layout_for(dim)
    ctrl = plant.ctrl_buffer()
    ctrl[:] = setup.commands if law is None else 0.0
    u = acts.inputs(ctrl)
    u_max = np.abs(u) if law is None else np.zeros_like(u)
    info = None
    status, message = "ok", ""
    frames = []
    max_err = 0.0
    t0 = time.perf_counter()
    k = 0
    while True:
        t = k * dt
        ref = table[k]
        qpos, qvel = plant.generalized()
        st = None
        if law is not None and k % ce == 0:
            u, info = control_step(law._C, law._I, layout.kind, acts.A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl, u_max)
            err, health = info[error_at], info[health_at]
            if not info[rank_at] > law.rank_tol:  # cheap test first; the SVD decides
                try:
                    law._check_rank(LawOutput(u, info, law).B)
                except RankError as exc:
                    status, message = "diverged", f"at t = {t:.3f} s: {exc}"
        else:
            st = layout.from_generalized(t, qpos, qvel)
            err = math.dist(st.p, ref[0])
            health = err + st.v.sum() + st.w.sum()
        if status == "ok":
            if not math.isfinite(health):
                status, message = "diverged", f"non-finite state at t = {t:.3f} s"
                err = math.inf
            elif err > emax:
                status, message = "diverged", f"position error {err:.3g} m exceeds limits.max_position_error = {emax} m at t = {t:.3f} s"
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
        if final:
            break
        plant.step(ctrl)
        k += 1
    max_u1, max_u2 = float(u_max[0]), float(u_max[1:].max())
    return Result(columns, rows[:n_rows], status, message, k, time.perf_counter() - t0, max_err, max_u1, max_u2,
                  np.array(frames) if frame_every else None)


def _row(st, t, ref, u, ctrl, out, dim):
    attitude = st.qpos[2:3] if dim == 2 else rot_to_euler(st.R)
    e = st.R.T @ (st.p - ref[0])
    # V3 and B belong to the last control update (held between updates).
    law_part = (out.V3, out.V3_dot, out.sigma_min_B) if out is not None else (math.nan,) * 3
    return [t, *st.p, *attitude, *ref[0], *ref[1], *e, *st.v, *st.w, *u, *ctrl, *law_part, *st.qpos]
