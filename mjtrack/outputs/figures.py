"""The paper's figures, redrawn from a log: Figs. 1-2 (planar vehicles) and 3-4 (spatial)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
# Figures are files, never windows: a bare Figure draws with Agg when saved, and skips pyplot's
# import (backends, global state), a large share of every run's start-up.
from matplotlib.figure import Figure as _Figure


def as_written(fig) -> None:
    """Draw every text of ``fig`` that matplotlib's mathtext cannot parse as the characters it holds, and each
    character with no glyph (a control character in a name) as its escape.

    Names come from users' files (a scenario's, a campaign's, a varied description's, a plant's in a
    summary.json handed over) and matplotlib reads text between $ signs as a formula: "x$\\nope$" failed
    the save after the whole run. mjtrack's own labels are formulas that parse, and stay formulas."""
    from matplotlib.mathtext import MathTextParser
    from matplotlib.text import Text

    parser = MathTextParser("path")
    from ..support.text import shown

    for text in fig.findobj(Text):
        s = text.get_text()
        if shown(s) != s:  # a control character has no glyph: drawn as its escape, as the terminal shows it
            s = shown(s)
            text.set_text(s)
        if "$" in s and text.get_parse_math():
            try:
                parser.parse(s, dpi=72, prop=text.get_fontproperties())
            except ValueError:  # mathtext's parse errors are ValueErrors
                text.set_parse_math(False)


class Figure(_Figure):
    """matplotlib's Figure, through which every figure of mjtrack is made: each layout and each save first
    draws any text mathtext cannot parse as written (``as_written``), so no user's name can fail a figure."""

    def tight_layout(self, *args, **kwargs):
        as_written(self)
        return super().tight_layout(*args, **kwargs)

    def savefig(self, *args, **kwargs):
        as_written(self)
        return super().savefig(*args, **kwargs)


def subplots(*args, figsize, margins=None, **kwargs):
    """``pyplot.subplots`` without pyplot: (figure, axes); ``margins`` go to ``subplots_adjust``.

    Fixed margins instead of ``tight_layout``, which measures every text extent, the
    slow part of each figure.
    """
    fig = Figure(figsize=figsize)
    axes = fig.subplots(*args, **kwargs)
    if margins:
        fig.subplots_adjust(**margins)
    return fig, axes


#: The largest magnitude a figure draws: past it a value (a start at 1e308 m, legal and diverged at once, or a
#: drawn 1e308 in a campaign's [vary] table) overflows matplotlib's axis arithmetic, and the figure fails after
#: the run. It is drawn as missing.
DRAWN_MAX = 1e15


def finite_drawn(x):
    """``x`` with every value past ``DRAWN_MAX`` in magnitude, or not finite, as NaN (not drawn)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(x) <= DRAWN_MAX, x, np.nan)


class Log:
    """Named column access to a log.csv table, as a figure draws it: each value past ``DRAWN_MAX`` missing."""

    def __init__(self, columns: list[str], data: np.ndarray):
        self.columns, self.data = columns, data

    def __getitem__(self, name: str) -> np.ndarray:
        return finite_drawn(self.data[:, self.columns.index(name)])

    @property
    def dim(self) -> int:
        return 3 if "z" in self.columns else 2


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return -((-angle + np.pi) % (2 * np.pi) - np.pi)


def heading_error(log: Log) -> np.ndarray:
    """theta~ = theta - theta_d with theta_d the direction of p_d' (the unicycle's heading, Fig. 2b)."""
    return wrap(log["yaw"] - np.arctan2(log["ydot_d"], log["xdot_d"]))


def figure1(log: Log, title: str):
    """Fig. 1: reference and vehicle trajectories in the xy-plane."""
    fig, ax = subplots(figsize=(6, 5.5), margins=dict(left=0.13, right=0.97, bottom=0.1, top=0.93))
    ax.plot(log["x_d"], log["y_d"], "--", color="0.4", label="reference $p_d$")
    ax.plot(log["x"], log["y"], color="C0", label="vehicle $p$")
    ax.plot(log["x"][0], log["y"][0], "o", color="C0", label="vehicle start")
    ax.plot(log["x_d"][0], log["y_d"][0], "s", color="0.4", label="reference start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Fig. 1 — {title}")
    return fig


def _settled_limits(ax, series, t) -> None:
    """y-limits from the run after its first 5 % (at least what it ends in), so that a spike at the start
    does not squash the rest of the panel; the spike runs off the top, its peak noted in the panel."""
    late = t >= t[0] + 0.05 * (t[-1] - t[0])
    if late.sum() < 2:
        return
    lo = min(float(np.min(y[late])) for y in series)
    hi = max(float(np.max(y[late])) for y in series)
    peak = max(float(np.max(np.abs(y))) for y in series)
    pad = 0.08 * max(hi - lo, 1e-9)
    if peak > max(abs(lo), abs(hi)) + 4 * pad:
        ax.set_ylim(lo - pad, hi + pad)
        ax.text(0.01, 0.97, f"peak {peak:.3g} at the start, off scale", transform=ax.transAxes, fontsize=7,
                va="top", color="0.35")


def figure2(log: Log, title: str):
    """Fig. 2: (a) u, v and w(t); (b) e_x, e_y, ||e|| and theta~ = theta - theta_d."""
    t = log["t"]
    fig, (a, b) = subplots(2, 1, figsize=(7, 6), sharex=True,
                           margins=dict(left=0.11, right=0.97, bottom=0.09, top=0.94, hspace=0.08))
    a.plot(t, log["u"], label="u [m/s]")
    a.plot(t, log["v"], label="v [m/s]")
    a.plot(t, log["r"], label=r"$\omega$ [rad/s]")
    _settled_limits(a, [log["u"], log["v"], log["r"]], t)
    a.set_ylabel("(a) velocities")
    b.plot(t, log["e_x"], label="$e_x$ [m] (body frame)")
    b.plot(t, log["e_y"], label="$e_y$ [m] (body frame)")
    b.plot(t, np.hypot(log["e_x"], log["e_y"]), color="k", lw=1.2, label=r"$\|e\| = \|p - p_d\|$ [m]")
    b.plot(t, heading_error(log), label=r"$\tilde\theta = \theta - \theta_d$ [rad], $\theta_d$ the heading of $p_d'$")
    b.set_ylabel("(b) errors")
    b.set_xlabel("t [s]")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    a.set_title(f"Fig. 2 — {title}")
    return fig


def figure3(log: Log, title: str):
    """Fig. 3: the vehicle's trajectory in 3-D space, with the reference."""
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(log["x"], log["y"], log["z"], color="C0", label="vehicle $p$")
    # drawn after the path and dashed, so that where the two coincide the reference still shows
    ax.plot(log["x_d"], log["y_d"], log["z_d"], "--", color="C1", lw=1.4, label="reference $p_d$")
    ax.scatter([log["x"][0]], [log["y"][0]], [log["z"][0]], color="C0", label="vehicle start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (up)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Fig. 3 — {title}")
    fig.tight_layout()
    return fig


def figure4(log: Log, title: str):
    """Fig. 4: (a) e; (b) roll, pitch, yaw from R; (c) u, v, w; (d) p, q, r."""
    t = log["t"]
    fig, axes = subplots(4, 1, figsize=(7, 9), sharex=True,
                         margins=dict(left=0.12, right=0.97, bottom=0.06, top=0.96, hspace=0.08))
    panels = [
        ("(a) error e [m], body frame", [("e_x", "$e_x$"), ("e_y", "$e_y$"), ("e_z", "$e_z$")], 1.0),
        ("(b) Euler angles [deg],\nunwrapped", [("roll", r"roll $\phi$"), ("pitch", r"pitch $\theta$"), ("yaw", r"yaw $\psi$")],
         180.0 / np.pi),
        ("(c) body velocity [m/s]", [("u", "u"), ("v", "v"), ("w", "w")], 1.0),
        ("(d) body rates [rad/s]", [("p", "p"), ("q", "q"), ("r", "r")], 1.0),
    ]
    for ax, (label, series, scale) in zip(axes, panels):
        for col, name in series:
            # angles unwrapped: a heading that turns on passes +-180 degrees without a jump
            y = np.unwrap(log[col]) if col in ("roll", "pitch", "yaw") else log[col]
            ax.plot(t, y * scale, label=name)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"Fig. 4 — {title}")
    return fig


#: The colour of a violation, in every figure that marks one.
VIOLATION = "tab:red"


def theorem1_curves(log: Log, record: dict) -> dict[str, np.ndarray]:
    """What ``theorem1_figure`` draws, at the log's times, from log.csv's columns and the run's theorem1 record.

    ``err`` is ||p - p_d|| (the body-frame e's norm, (3)); ``envelope`` the error bound
    sqrt(epsilon^2 + (2 V3(0) - epsilon^2) e^(-lambda t)); ``bound_14`` the Comparison Lemma's
    V_inf + (V3(0) - V_inf) e^(-lambda t) of (14); ``printed_15`` the print's V3(0) e^(-lambda t) + V_inf;
    and each check's relative margin (bound - value) / bound, as the verdict folds it
    (``mjtrack.verdict.theorem1``), but only at the logged rows (the verdict's minima are over every step).
    """
    from ..support.geometry import norms
    from ..verdict.theorem1 import envelope_of

    t = log["t"]
    err = norms(np.column_stack([log[f"e_{a}"] for a in "xyz"[:log.dim]]))
    lam, v0, vinf = record["lambda_per_s"], record["V3_0"], record["V3_limit"]
    decay = np.exp(-lam * t)
    bound = vinf + (v0 - vinf) * decay
    env = envelope_of(record, t)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {"t": t, "err": err, "envelope": env, "V3": log["V3"], "bound_14": bound,
                "printed_15": v0 * decay + vinf,
                "error_margin": (env - err) / env, "decay_margin": np.where(t > 0, (bound - log["V3"]) / bound, np.nan)}


def theorem1_figure(log: Log, record: dict, title: str):
    """Theorem 1 drawn: (a) ||e|| under its envelope, (b) V3 under (14) and the printed (15), (c) each check's
    margin against time, with epsilon and V_inf as lines and each check's first violation marked."""
    c = theorem1_curves(log, record)
    t = c["t"]
    fig, (a, b, m) = subplots(3, 1, figsize=(7, 8), sharex=True,
                              margins=dict(left=0.13, right=0.97, bottom=0.07, top=0.95, hspace=0.1))
    a.semilogy(t, c["err"], color="k", lw=1.2, label=r"$\|e\| = \|p - p_d\|$ (log.csv)")
    a.semilogy(t, c["envelope"], color="tab:blue", label=r"envelope $\sqrt{\epsilon^2 + (2V_3(0) - \epsilon^2)e^{-\lambda t}}$")
    a.axhline(record["epsilon_m"], color="tab:green", ls="--", label=rf"$\epsilon$ = {record['epsilon_m']:.4g} m")
    a.set_ylabel("(a) position error [m]")
    b.semilogy(t, c["V3"], color="k", lw=1.2, label="$V_3$ (log.csv, at the control steps)")
    b.semilogy(t, c["bound_14"], color="tab:blue", label=r"(14): $V_\infty + (V_3(0) - V_\infty)e^{-\lambda t}$")
    b.semilogy(t, c["printed_15"], color="tab:purple", ls=":", label=r"(15) as printed: $V_3(0)e^{-\lambda t} + V_\infty$")
    b.axhline(record["V3_limit"], color="tab:green", ls="--", label=rf"$V_\infty = \epsilon^2/2$ = {record['V3_limit']:.4g}")
    b.set_ylabel("(b) $V_3$")
    def least(check):  # the verdict's minimum, over every step, not only the logged rows
        x = record[check].get("margin_min")
        return f"; least {100 * x:.3g} % (every step)" if isinstance(x, (int, float)) and np.isfinite(x) else ""

    m.plot(t, c["error_margin"], label=f"error bound: (envelope - ||e||) / envelope{least('error_bound')}")
    m.plot(t, c["decay_margin"], label=f"decay: ((14) - $V_3$) / (14){least('decay')}")
    m.axhline(0.0, color=VIOLATION, lw=0.8)
    finite = np.concatenate([c["error_margin"], c["decay_margin"]])
    finite = finite[np.isfinite(finite)]
    if finite.size:  # a diverged run's margins fall without bound: show down to -1 (the bound exceeded twice over)
        m.set_ylim(max(finite.min(), -1.0) - 0.05, min(finite.max(), 1.0) + 0.05)
    m.set_ylabel("(c) relative margin")
    m.set_xlabel("t [s]")
    for check, name in (("error_bound", "error bound"), ("decay", "decay (14)")):
        when = record[check]["t_first_violation_s"]
        if when is not None:
            for ax in (a, b, m):
                ax.axvline(when, color=VIOLATION, ls="-.", lw=1.0, label=f"{name} first fails, t = {when:.4g} s"
                           if ax is m else None)
    verdict = {True: "holds", False: "violated", None: "undecided"}[record["holds"]] if record["certified"] \
        else "no certificate"
    for ax in (a, b, m):
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(loc="best", fontsize=7)
    a.set_title(f"Theorem 1 on {record['plant']} ({record['loop']} loop): {verdict} — {title}")
    return fig


def write_figures(run_dir: Path, columns: list[str], data: np.ndarray, title: str,
                  theorem1: dict | None = None) -> list[Path]:
    """Draw the figures for this vehicle class into ``run_dir/figures`` and return their paths: the paper's
    two, and Theorem 1's (``theorem1_figure``) where the run has a theorem1 record whose law ran."""
    from . import files

    log = Log(columns, data)
    paths = [files.savefig(make(log, title), run_dir, f"figures/{name}", dpi=120) for name, make in FIGURES[log.dim]]
    if drawable(theorem1):
        paths.append(files.savefig(theorem1_figure(log, theorem1, title), run_dir, f"figures/{THEOREM1}", dpi=120))
    return paths


#: Theorem 1's figure's file name, in figures/.
THEOREM1 = "theorem1.png"


def drawable(record: dict | None) -> bool:
    """Whether a theorem1 record has something to draw: the law ran (V3(0) is known), and the record is
    of the form mjtrack writes (``malformed``)."""
    return isinstance(record, dict) and record.get("V3_0") is not None and malformed(record) is None


def malformed(record: dict) -> str | None:
    """The first entry of a theorem1 record (summary.json's, so a user's file to ``mjtrack plot``) that the
    figure cannot use, as a dotted name; None if it can use them all."""
    def real(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)

    for key in ("epsilon_m", "lambda_per_s", "V3_0", "V3_limit"):
        if not real(record.get(key)):
            return key
    for key in ("plant", "loop"):
        if not isinstance(record.get(key), str):
            return key
    for key in ("holds", "certified"):
        if record.get(key) not in (True, False, None):
            return key
    for check in ("error_bound", "decay"):
        part = record.get(check)
        if not isinstance(part, dict):
            return check
        for key in ("t_first_violation_s", "margin_min"):  # each present, a number or null, as mjtrack writes them
            if key not in part or (part[key] is not None and not real(part[key])):
                return f"{check}.{key}"
    return None


#: The paper's figures for each vehicle dimension: (file name, drawing function).
FIGURES = {2: (("figure1_xy.png", figure1), ("figure2_states.png", figure2)),
           3: (("figure3_trajectory.png", figure3), ("figure4_states.png", figure4))}


def identified_fit(data, coef: dict[str, float], directory, name: str) -> None:
    """``mjtrack identify``'s figure: the diagonal fit against the towing runs (a ``vehicles.identify.TowingData``),
    one panel per axis, drawn as ``directory/name``."""
    from ..vehicles.identify import AXES
    from . import files

    fig, axes = subplots(2, 3, figsize=(11, 6))
    for ax, axis in zip(axes.ravel(), AXES):
        x, f = data.speeds[axis], data.forces[axis]
        model = -(coef[f"{axis}_lin"] + coef[f"{axis}_quad"] * np.abs(x)) * x
        unit = ("m/s", "N") if axis in "uvw" else ("rad/s", "N m")
        ax.plot(x, f, "o", ms=3, label="MuJoCo towing runs")
        ax.plot(x, model, "-", label="diagonal fit")
        ax.set_xlabel(f"{axis} [{unit[0]}]")
        ax.set_ylabel(f"fluid {'force' if axis in 'uvw' else 'torque'} [{unit[1]}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Diagonal hydrodynamics fitted to MuJoCo's ellipsoid fluid model")
    fig.tight_layout()
    files.savefig(fig, directory, name, dpi=110)
