"""summary.json: the run's metrics, with a fixed set of keys that later checks read."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..runner import Result


def _final_window(t: np.ndarray) -> np.ndarray:
    """Rows in the last 10 % of the simulated time."""
    return t >= t[-1] - 0.1 * (t[-1] - t[0])


def summarize(result: Result, scenario: str, vehicle: str, plant: str, duration: float) -> dict:
    """The summary.json record for a finished (or diverged) run."""
    c = result.column
    dim = 3 if "z" in result.columns else 2
    axes = "xyz"[:dim]
    err = np.linalg.norm(np.column_stack([c(f"e_{a}") for a in axes]), axis=1)
    last = -1
    final = {
        "time": float(c("t")[last]),
        "position": [float(c(a)[last]) for a in axes],
        "body_velocity": [float(c(v)[last]) for v in ("u", "v", "w")[:dim]],
        "angular_velocity": [float(c(r)[last]) for r in (("r",) if dim == 2 else ("p", "q", "r"))],
    }
    extra = {}
    if dim == 2:
        final["yaw"] = float(c("yaw")[last])
    else:
        final["euler_rpy"] = [float(c(a)[last]) for a in ("roll", "pitch", "yaw")]
        # Roll is unactuated and outside V3 (paper-notes A5): report how far it swings in every run.
        extra = {"max_abs_roll_deg": float(np.degrees(np.abs(c("roll")).max())),
                 "max_abs_pitch_deg": float(np.degrees(np.abs(c("pitch")).max()))}
    sigma = c("sigma_min_B")
    return {
        "scenario": scenario,
        "vehicle": vehicle,
        "plant": plant,
        "status": result.status,
        "message": result.message,
        "duration_s": duration,
        "steps": result.steps,
        "wall_time_s": result.wall_time_s,
        "final_position_error_m": float(err[last]),
        "mean_position_error_last_10pct_m": float(err[_final_window(c("t"))].mean()),
        "max_position_error_m": float(result.max_position_error),
        "final": final,
        "max_abs_u1": float(result.max_abs_u1),
        "max_abs_u2": float(result.max_abs_u2),
        "min_sigma_B": float(np.nanmin(sigma)) if np.isfinite(sigma).any() else None,
        **extra,
    }


def write_summary(path: Path, summary: dict) -> None:
    # NaN and Inf are not JSON: write them as null.
    clean = json.loads(json.dumps(summary, default=float), parse_constant=lambda _: None)
    path.write_text(json.dumps(clean, indent=2) + "\n")


def write_log(path: Path, result: Result) -> None:
    np.savetxt(path, result.log, delimiter=",", header=",".join(result.columns), comments="", fmt="%.17g")


def read_log(path: Path) -> tuple[list[str], np.ndarray]:
    """The columns and rows of a log.csv written by ``write_log``."""
    with open(path) as f:
        columns = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return columns, data

