"""Identification of a diagonal (Fossen-style) hydrodynamic model from MuJoCo towing runs.

Each towing run holds the hull at a constant velocity along one body axis, or a
constant rate about one, and reads MuJoCo's fluid force on that axis. MuJoCo's
ellipsoid fluid model is quasi-static, a function of the present velocity only,
so a run at constant velocity is one ``mj_forward`` at that velocity. Along a
body axis the added-mass terms (M_A v) x w, (M_A v) x v and (J_A w) x w all
vanish, leaving drag. Each axis is then fitted, by least squares, with

    F_i = -(X_i + X_|i|i |x_i|) x_i                              (Fossen [9])

which is the paper's D_v1(v) and D_v2(w). What the diagonal model cannot
represent, it misses: the Kutta and Magnus lifts, and the coupling between
axes. That is the mismatch case it exists for.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Body-axis names, linear then angular (Fossen's notation).
AXES = ("u", "v", "w", "p", "q", "r")


@dataclass
class TowingData:
    """Speeds (m/s or rad/s) and the fluid force or torque on the same axis, per axis."""

    speeds: dict[str, np.ndarray]
    forces: dict[str, np.ndarray]


def towing_runs(mjmodel: mujoco.MjModel, max_speed: float = 2.5, max_rate: float = 0.6, samples: int = 41) -> TowingData:
    """MuJoCo's fluid force at constant speeds along, and rates about, each body axis."""
    d = mujoco.MjData(mjmodel)
    speeds, forces = {}, {}
    for k, axis in enumerate(AXES):
        top = max_speed if k < 3 else max_rate
        xs = np.linspace(-top, top, samples)
        fs = np.empty_like(xs)
        for i, x in enumerate(xs):
            mujoco.mj_resetData(mjmodel, d)  # identity attitude: body and world axes coincide
            d.qvel[k] = x
            mujoco.mj_forward(mjmodel, d)
            fs[i] = d.qfrc_fluid[k]
        speeds[axis], forces[axis] = xs, fs
    return TowingData(speeds, forces)


def fit_diagonal(data: TowingData) -> dict[str, float]:
    """Least-squares X_x and X_|x|x per axis, with F = -(X + X_|x|x |x|) x."""
    coef = {}
    for axis in AXES:
        x, f = data.speeds[axis], data.forces[axis]
        A = np.column_stack((x, np.abs(x) * x))
        lin, quad = np.linalg.lstsq(A, -f, rcond=None)[0]
        coef[f"{axis}_lin"], coef[f"{axis}_quad"] = float(lin), float(quad)
    return coef


def identify(mjmodel: mujoco.MjModel) -> dict[str, float]:
    """The diagonal model's twelve coefficients for a compiled AUV model, without the current (opt.wind)."""
    wind = mjmodel.opt.wind.copy()
    mjmodel.opt.wind[:] = 0.0
    try:
        return fit_diagonal(towing_runs(mjmodel))
    finally:
        mjmodel.opt.wind[:] = wind
