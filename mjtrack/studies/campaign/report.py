"""A campaign's aggregate (campaign.json) and figures, read back from runs.csv and traces.npz alone.

``mjtrack plot DIR`` redraws them from those two files, so the figures of a finished (or
interrupted) campaign never need a rerun.
"""

from __future__ import annotations

import io
import json
import math
import warnings
from pathlib import Path

import numpy as np

from ...outputs import files
from ...outputs.figures import DRAWN_MAX
from ...outputs.summary import write_summary
from ...verdict.theorem1 import clopper_pearson_upper
from .spec import PLANT_KEY
from ...verdict.statuses import STATUSES, judged, value
from .store import ROWS, TRACES, read_rows
from .worker import REQUIREMENT

#: The campaign's own record: its plan, its digest (what --resume checks), workers, backend, wall time.
META = "campaign-meta.json"
#: Above this many runs the error traces are drawn as a density, not as lines.
DENSITY_ABOVE = 300
FIGURES = ("error_traces.png", "final_error_hist.png", "final_error_vs_keys.png", "start_positions.png",
           "robustness_vs_keys.png")
#: Theorem 1's checks that have a robustness in runs.csv, each with its name in figures.
ROBUSTNESS = (("theorem1.error_bound.robustness", "error bound"), ("theorem1.decay.robustness", "decay (14)"))


def _num(text: str) -> float:
    """A numeric cell of runs.csv; empty (NaN or None when written) reads as NaN."""
    return math.nan if text == "" else float(text)


def _stats(values: list[float], which: tuple[str, ...]) -> dict:
    v = np.array([x for x in values if math.isfinite(x)])
    if not len(v):
        return dict.fromkeys(which)
    f = {"min": np.min, "median": np.median, "max": np.max, "p95": lambda a: np.percentile(a, 95)}
    return {k: float(f[k](v)) for k in which}


#: Each check's column in runs.csv (``mjtrack.verdict.theorem1.COLUMNS``).
CHECK_COLUMNS = {"holds": "theorem1.holds", "error_bound": "theorem1.error_bound.holds",
                 "decay": "theorem1.decay.holds", "bounded": "theorem1.bounded"}


def verdicts(rows: list[dict]) -> dict:
    """Theorem 1 over ``rows``: for each check the runs it judged, how many held and were violated, the
    fraction held and the Clopper-Pearson 95 % upper bound on the violation probability.

    A check judges the runs of the paper's law that are certified (Section 5's damping condition held),
    not vacuous, and of a judged status (``mjtrack.verdict.statuses``: a timeout is no verdict), and that the
    check could decide. Vacuous and uncertified runs are counted apart, never as held.
    """
    law = [r for r in rows if r.get("theorem1.certified", "") != ""]
    vacuous = [r for r in law if r["theorem1.vacuous"] == "true"]
    uncertified = [r for r in law if r["theorem1.certified"] == "false"]
    pool = [r for r in law if r["theorem1.vacuous"] != "true" and r["theorem1.certified"] == "true"
            and judged(r["status"])]
    checks = {}
    for name, col in CHECK_COLUMNS.items():
        decided = [r[col] for r in pool if r[col] != ""]
        n, bad = len(decided), decided.count("false")
        checks[name] = {"runs": n, "held": n - bad, "violated": bad, "fraction_held": (n - bad) / n if n else None,
                        "violation_upper_95": clopper_pearson_upper(bad, n)}
    plants = sorted({r["theorem1.plant"] for r in law})
    return {
        "plant": plants[0] if len(plants) == 1 else plants,
        "runs_with_law": len(law), "vacuous": len(vacuous), "uncertified": len(uncertified), "judged": len(pool),
        "checks": checks,
        "error_bound_margin_min": _stats([_num(r["theorem1.error_bound.margin_min"]) for r in pool], ("min", "median")),
        "decay_margin_min": _stats([_num(r["theorem1.decay.margin_min"]) for r in pool], ("min", "median")),
        "lambda_measured_per_s": _stats([_num(r["theorem1.decay.lambda_measured_per_s"]) for r in pool],
                                        ("min", "median")),
        "epsilon_m": _stats([_num(r["theorem1.epsilon_m"]) for r in law], ("min", "max")),
        "lambda_per_s": _stats([_num(r["theorem1.lambda_per_s"]) for r in law], ("min", "max")),
    }


def _outcomes(rows: list[dict]) -> dict:
    """Status counts, Theorem 1's checks (``verdicts``), and error (final and peak) and input
    statistics of ``rows``."""
    counts = dict.fromkeys(STATUSES, 0)
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    ok = [r for r in rows if r["status"] == "ok"]
    return {
        "status_counts": counts,
        "theorem1": verdicts(rows),
        "final_position_error_m": _stats([_num(r["final_position_error_m"]) for r in ok],
                                         ("min", "median", "p95", "max")),
        "time_to_epsilon_s": _stats([_num(r.get("theorem1.time_to_epsilon_s", "")) for r in ok],
                                    ("median", "p95", "max")),
        "max_position_error_m": _stats([_num(r.get("max_position_error_m", "")) for r in ok], ("median", "max")),
        "max_abs_u1": _stats([_num(r.get("max_abs_u1", "")) for r in ok], ("median", "max")),
        "max_abs_u2": _stats([_num(r.get("max_abs_u2", "")) for r in ok], ("median", "max")),
        "requirements": requirement_counts(rows),
    }


def requirement_counts(rows: list[dict]) -> dict:
    """Each requirement over ``rows``: the runs it judged (robustness known), how many satisfied it
    (robustness >= 0), how many it could not judge (``undecided``: a run that ran, but whose status has no
    requirement values (``mjtrack.verdict.statuses``) or whose log could not decide it), its smallest robustness and
    the sample that had it, and the 95 % bound."""
    out = {}
    for col in (c for c in (rows[0] if rows else {}) if c.startswith(REQUIREMENT)):
        decided = [(v, int(r["sample"])) for r in rows if not math.isnan(v := value(r, col))]
        undecided = sum(r.get("status") not in ("invalid", "lost") for r in rows) - len(decided)
        bad = sum(v < 0 for v, _ in decided)
        worst = min(decided, default=(None, None))
        out[col[len(REQUIREMENT):]] = {"runs": len(decided), "satisfied": len(decided) - bad, "violated": bad,
                                       "undecided": undecided,
                                       "violation_upper_95": clopper_pearson_upper(bad, len(decided)),
                                       "robustness_min": worst[0], "sample_min": worst[1]}
    return out


#: The row column that names each sample's controller when a campaign varies it.
CONTROLLER_KEY = "controller.type"
#: Their colours in the error traces, in the order the controllers first appear.
CONTROLLER_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def aggregate(rows: list[dict], meta: dict) -> dict:
    """campaign.json: counts, Theorem 1's checks with their bounds, and error statistics; with
    ``controller.type`` or the plant varied, the same again for each (``by_controller``, ``by_plant``)."""
    out = {"campaign": meta["campaign"], "scenario": meta["scenario"], "samples": meta["samples"],
           "completed": len(rows), **_outcomes(rows)}
    for key, name in ((CONTROLLER_KEY, "by_controller"), (PLANT_KEY, "by_plant")):
        if rows and key in rows[0]:
            values = list(dict.fromkeys(r[key] for r in rows))
            out[name] = {v: {"completed": sum(r[key] == v for r in rows), **_outcomes([r for r in rows if r[key] == v])}
                         for v in values}
    out.update(wall_time_s=meta["wall_time_s"], workers=meta["workers"], backend=meta["backend"],
               provenance=meta.get("provenance"))  # of the command that ran the rows (a resume's, if resumed)
    return out


def write_aggregate(directory: Path, rows: list[dict], meta: dict) -> dict:
    """Write campaign.json for ``rows`` (runs.csv's, as text) and return it."""
    agg = aggregate(rows, meta)
    write_summary(directory, "campaign.json", agg)
    return agg


def _save(fig, directory: Path, name: str) -> Path:
    fig.tight_layout()
    return files.savefig(fig, directory, f"figures/{name}", dpi=110)


def _varied(header: list[str]) -> list[str]:
    return header[2:header.index("status")]


def write_figures(directory: Path, header: list[str], rows: list[dict], meta: dict) -> list[Path]:
    """The four campaign figures (the start-position map for planar vehicles only)."""
    from ...outputs.figures import subplots

    paths = []
    name = meta["campaign"]
    eps = [_num(r.get("theorem1.epsilon_m", "")) for r in rows]
    eps = _drawable(float(np.nanmedian(eps))) if np.isfinite(eps).any() else math.nan  # 1e200 squared overflows
    lam = [_num(r.get("theorem1.lambda_per_s", "")) for r in rows]
    lam = _drawable(float(np.nanmedian(lam))) if np.isfinite(lam).any() else math.nan
    status = {int(r["sample"]): r["status"] for r in rows}

    # 1. every run's ||e(t)|| on a log axis, with the certified envelope
    fig, ax = subplots(figsize=(7, 4.2))
    tr = _traces(directory / TRACES)
    # with controller.type varied, each controller has its colour (and the envelope is the law's alone)
    by = {int(r["sample"]): r[CONTROLLER_KEY] for r in rows} if CONTROLLER_KEY in header else {}
    colour = {name: CONTROLLER_COLOURS[i % len(CONTROLLER_COLOURS)] for i, name in enumerate(dict.fromkeys(by.values()))}
    if tr is not None and len(tr["sample"]):
        t, e, v3 = tr["t"][0], tr["e"], tr["V3"]
        if len(e) > DENSITY_ABOVE:
            fin = np.isfinite(e) & (e > 0)
            tt = np.broadcast_to(t, e.shape)[fin]
            ax.hist2d(tt, np.log10(e[fin]), bins=(80, 60), cmap="Blues", cmin=1)
            for ctl, c in colour.items():  # each controller's median over its runs
                mine = np.array([by.get(int(k)) == ctl for k in tr["sample"]])
                with np.errstate(divide="ignore"), warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # a time with no finite run
                    ax.plot(t, np.log10(np.nanmedian(e[mine], axis=0)), color=c, lw=1.5, label=f"{ctl}: median")
            ax.set_ylabel("log10 ||p - p_d|| (m)")
        else:
            labelled = set()
            for k, sample in enumerate(tr["sample"]):
                bad = status.get(int(sample)) != "ok"
                ctl = by.get(int(sample))
                label = ctl if ctl is not None and ctl not in labelled else None
                labelled.add(ctl)
                # by controller: its colour, not ok dashed; otherwise not ok in red
                c = colour[ctl] if by else ("tab:red" if bad else "tab:blue")
                ax.semilogy(t, e[k], lw=0.8 if bad else 0.5, color=c, alpha=0.9 if bad else 0.4,
                            ls="--" if by and bad else "-", label=label)
            ax.set_ylabel("||p - p_d|| (m)")
        if math.isfinite(eps) and eps > 0:
            v30 = np.nanmax(v3[:, 0]) if np.isfinite(v3[:, 0]).any() else math.nan
            env = np.sqrt(eps**2 + (2 * v30 - eps**2) * np.exp(-lam * t))  # mjtrack.verdict.theorem1.envelope
            yfun = np.log10 if len(e) > DENSITY_ABOVE else (lambda x: x)
            whose = " (the paper's law)" if by else ""
            ax.plot(t, yfun(np.full_like(t, eps)), "k--", lw=1, label=f"certified epsilon = {eps:.3g} m{whose}")
            ax.plot(t, yfun(env), "k:", lw=1, label=f"envelope of the largest V3(0), lambda = {lam:.3g} /s{whose}")
        if by or (math.isfinite(eps) and eps > 0):
            ax.legend(fontsize=8, loc="upper right")
    ax.set_xlabel("t (s)")
    ax.set_title(f"{name}: tracking error of every run ({'dashed' if by else 'red'}: not ok)")
    paths.append(_save(fig, directory, FIGURES[0]))

    # 2. final-error histogram
    fe = np.array([_num(r["final_position_error_m"]) for r in rows if r["status"] == "ok"])
    fig, ax = subplots(figsize=(6, 3.8))
    fe = fe[np.isfinite(fe) & (fe > 0) & (fe <= DRAWN_MAX)]
    if len(fe):
        lo, hi = np.log10(fe.min()), np.log10(fe.max())
        nbins = int(min(40, max(6, round(2 * math.sqrt(len(fe))))))  # bars wide enough to read at any count
        bins = np.logspace(lo - 0.05, hi + 0.05, nbins + 1) if hi > lo else 10
        ax.hist(fe, bins=bins, color="tab:blue", edgecolor="white", linewidth=0.5)
        ax.set_xscale("log")
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs are whole
    if math.isfinite(eps) and eps > 0:
        ax.axvline(eps, color="k", ls="--", label=f"certified epsilon = {eps:.3g} m")
        ax.legend(fontsize=8)
    ax.set_xlabel("final ||p - p_d|| (m), ok runs")
    ax.set_ylabel("runs")
    ax.set_title(f"{name}: final error")
    paths.append(_save(fig, directory, FIGURES[1]))

    # 3. final error or status against each varied key
    keys = [k for k in _varied(header) if any(r[k] not in ("",) for r in rows)]
    n = max(1, len(keys))
    cols = min(3, n)
    fig, axes = subplots((n + cols - 1) // cols, cols, figsize=(4.2 * cols, 3.2 * ((n + cols - 1) // cols)),
                             squeeze=False)
    colors = {"ok": "tab:blue", "diverged": "tab:red", "invalid": "0.6", "error": "k", "timeout": "tab:orange",
              "lost": "tab:brown"}
    for ax, key in zip(axes.flat, keys):
        drawn = False
        for st, c in colors.items():
            sel = [r for r in rows if r["status"] == st]
            x = _key_values(ax, rows, sel, key)
            y = [_drawable(_num(r["final_position_error_m"])) if st == "ok" else math.nan for r in sel]
            top = fe.max() * 2 if len(fe) else 1.0
            y = [yy if math.isfinite(yy) and yy > 0 else top for yy in y]
            ax.scatter(x, y, s=8, color=c, label=st if sel else None, marker="o" if st == "ok" else "x")
            drawn = drawn or any(math.isfinite(xx) for xx in x)
        if drawn:  # a log axis of nothing at all (every value past DRAWN_MAX) cannot be laid out
            ax.set_yscale("log")
        _key_axis(ax, rows, key)
        if ax in axes[:, 0]:  # one label per row of panels
            ax.set_ylabel("final error (m); x = not ok", fontsize=8)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    if keys:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{name}: final error against each varied key")
    paths.append(_save(fig, directory, FIGURES[2]))

    # 4. planar vehicles: start positions coloured by time-to-epsilon, failures marked
    if "initial.position[0]" in header and "initial.position[2]" not in header:
        fig, ax = subplots(figsize=(5.5, 4.8))
        good = [r for r in rows if r["status"] == "ok"]
        x = [_drawable(float(r["initial.position[0]"])) for r in good]
        y = [_drawable(float(r["initial.position[1]"])) for r in good]
        c = [_num(r.get("theorem1.time_to_epsilon_s", "")) for r in good]
        ref = np.array(meta.get("reference_path") or [], dtype=float)
        if ref.ndim == 2 and len(ref):  # where the runs were sent: the reference, from its start
            ax.plot(ref[:, 0], ref[:, 1], "--", color="tab:orange", lw=1.2, label="reference $p_d$ (before [vary])")
            ax.plot(ref[0, 0], ref[0, 1], "s", color="tab:orange", label="$p_d(0)$")
        reached = np.isfinite(np.array(c, dtype=float)) if c else np.zeros(0, bool)
        never = [i for i in range(len(c)) if not reached[i]]
        if never:  # a NaN colour is not drawn at all: these starts get a marker of their own
            ax.scatter([x[i] for i in never], [y[i] for i in never], s=16, facecolors="none", edgecolors="0.45",
                       label="never within epsilon")
        if reached.any():
            sc = ax.scatter([x[i] for i in range(len(c)) if reached[i]], [y[i] for i in range(len(c)) if reached[i]],
                            c=[c[i] for i in range(len(c)) if reached[i]], s=14, cmap="viridis")
            fig.colorbar(sc, ax=ax, label="time to epsilon (s)")
        bad = [r for r in rows if r["status"] not in ("ok", "invalid")]
        if bad:
            ax.scatter([_drawable(float(r["initial.position[0]"])) for r in bad],
                       [_drawable(float(r["initial.position[1]"])) for r in bad],
                       marker="x", color="tab:red", s=30, label="diverged / error / timeout")
        if bad or len(ref) or never:
            ax.legend(fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x0 (m)")
        ax.set_ylabel("y0 (m)")
        ax.set_title(f"{name}: where the runs started")
        paths.append(_save(fig, directory, FIGURES[3]))

    # 5. each check's robustness against each varied key: the verdict's landscape, violations in red
    fig = robustness_figure(header, rows, name)
    if fig is not None:
        paths.append(_save(fig, directory, FIGURES[4]))
    return paths


def _drawable(x: float) -> float:
    """A run's value on a figure's axis; NaN (left off, and the axis's label counts them) past ``DRAWN_MAX``."""
    return x if abs(x) <= DRAWN_MAX else math.nan


def _key_values(ax, rows: list[dict], sel: list[dict], key: str) -> list[float]:
    """The x of each run of ``sel`` on ``key``'s axis: its value (NaN, so not drawn, past ``DRAWN_MAX``), or, for
    a choice of strings, its index among the values seen (which become the axis's ticks)."""
    try:
        return [_drawable(float(r[key])) if r[key] != "" else math.nan for r in sel]
    except ValueError:
        labels = sorted({r[key] for r in rows})
        ax.set_xticks(range(len(labels)), labels, fontsize=7)
        return [labels.index(r[key]) for r in sel]


def _key_axis(ax, rows: list[dict], key: str) -> None:
    """``key``'s axis: logarithmic for a key spanning decades (a rate), labelled with its unit."""
    off = 0
    try:
        xs = np.array([float(r[key]) for r in rows if r[key] != ""])
        off = int((np.abs(xs) > DRAWN_MAX).sum())
        xs = xs[np.abs(xs) <= DRAWN_MAX]
        if len(xs) and xs.min() > 0 and xs.max() > 50 * xs.min():
            ax.set_xscale("log")
    except ValueError:
        pass
    unit = key_unit(key)
    note = f"; {off} runs past |{DRAWN_MAX:g}| not drawn" if off else ""
    ax.set_xlabel(f"{key} ({unit}){note}" if unit else f"{key}{note}", fontsize=8)


#: Robustness below this, in magnitude, is drawn on a linear scale (symlog): a violation by round-off's margin
#: above the slack (1e-8) still shows below the zero line.
LINEAR_BELOW = 1e-6


def robustness_figure(header: list[str], rows: list[dict], name: str):
    """One panel per (check, varied key): each run's robustness (a Theorem 1 check's, or a requirement's) at its
    value of the key, red where the check failed (robustness < 0), with the zero line. None when no run has a
    robustness (no run of the law was judged) or nothing was varied."""
    from ...outputs.figures import VIOLATION, subplots

    checks = [(c, label) for c, label in ROBUSTNESS if c in header]
    checks += [(c, c[len(REQUIREMENT):]) for c in header if c.startswith(REQUIREMENT)]
    checks = [(c, label) for c, label in checks if any(math.isfinite(_num(r.get(c, ""))) for r in rows)]
    keys = [k for k in _varied(header) if any(r[k] != "" for r in rows)]
    if not checks or not keys:
        return None
    fig, axes = subplots(len(checks), len(keys), figsize=(4.2 * len(keys), 3.0 * len(checks)), squeeze=False)
    for i, (col, label) in enumerate(checks):
        have = [r for r in rows if math.isfinite(_num(r.get(col, "")))]
        for j, key in enumerate(keys):
            ax = axes[i, j]
            for failed, colour in ((False, "tab:blue"), (True, VIOLATION)):
                sel = [r for r in have if (_num(r[col]) < 0) is failed]
                ax.scatter(_key_values(ax, rows, sel, key), [_drawable(_num(r[col])) for r in sel], s=9, color=colour,
                           marker="x" if failed else "o", label=(f"violated ({len(sel)})" if failed else
                                                                  f"held ({len(sel)})") if sel else None)
            ax.axhline(0.0, color=VIOLATION, lw=0.8)
            ax.set_yscale("symlog", linthresh=LINEAR_BELOW)
            _key_axis(ax, rows, key)
            if j == 0:
                ax.set_ylabel(f"{label}: robustness", fontsize=8)
                ax.legend(fontsize=7)
    fig.suptitle(f"{name}: each check's robustness against each varied key (red: violated)")
    return fig


#: The unit of a varied key, by its leading dotted path (the scenario schema's units).
KEY_UNITS = (("initial.position", "m"), ("initial.velocity", "m/s"), ("initial.angular_velocity", "rad/s"),
             ("initial.yaw", "rad"), ("initial.euler", "rad"), ("controller.rate", "Hz"),
             ("controller.model.", "x nominal"), ("environment.current", "m/s"), ("disturbance.input_delay", "s"),
             ("disturbance.sensor_noise.position", "m"), ("disturbance.sensor_noise.attitude", "rad"),
             ("disturbance.sensor_noise.velocity", "m/s"), ("disturbance.sensor_noise.angular_velocity", "rad/s"),
             ("duration", "s"), ("physics.timestep", "s"))


def key_unit(key: str) -> str:
    """The unit of a varied key's values ('' where it has none or it is not known)."""
    base = key.split("[")[0]
    return next((unit for prefix, unit in KEY_UNITS if base == prefix or base.startswith(prefix)), "")


#: The entries of campaign-meta.json that the aggregate and the figures read.
META_KEYS = ("campaign", "scenario", "samples", "wall_time_s", "workers", "backend")


def read_meta(directory: Path) -> dict:
    """The campaign's own record (written at its start, updated at its end).

    Raises
    ------
    ValueError
        If it is not a table holding ``META_KEYS`` (a directory handed over may hold anything).
    """
    meta = files.read_json(directory / META)
    missing = [k for k in META_KEYS if k not in meta] if isinstance(meta, dict) else list(META_KEYS)
    if missing:
        raise ValueError(f"{META} lacks {', '.join(missing)}")
    return meta


def _traces(path: Path) -> dict | None:
    """traces.npz as arrays, or None if absent; ConfigError naming ``dir`` if it is damaged."""
    from ...errors import ConfigError

    try:
        raw = files.read_bytes(path.parent, path.name)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise ConfigError("dir", f"cannot read {path} ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            tr = {k: npz[k] for k in ("sample", "t", "e", "V3")}
        n = len(tr["sample"])
        if tr["sample"].ndim != 1 or any(tr[k].ndim != 2 or len(tr[k]) != n for k in ("t", "e", "V3")):
            raise ValueError("its arrays do not agree in shape")
        if len({tr[k].shape for k in ("t", "e", "V3")}) != 1 or (n and tr["t"].shape[1] == 0):
            raise ValueError("its traces do not all have the same points")
        if not np.issubdtype(tr["sample"].dtype, np.integer) or \
                not all(np.issubdtype(tr[k].dtype, np.floating) for k in ("t", "e", "V3")):
            raise ValueError("its samples are not integers or its traces not real numbers")
    except Exception as exc:  # zipfile, pickle and format errors all mean one thing here
        raise ConfigError("dir", f"{path} is damaged ({type(exc).__name__}: {str(exc)[:80]}); --resume "
                                 "rebuilds it from traces.bin") from None
    return tr


def replot(directory: Path) -> list[Path]:
    """Redraw a campaign directory's figures (and campaign.json) from its runs.csv and traces.npz."""
    from ...errors import ConfigError

    files.check_sources(directory, [META, ROWS, TRACES])  # what it redraws is listed as mjtrack's
    try:
        meta = read_meta(directory)
        header, rows = read_rows(directory / ROWS)
    except (OSError, ValueError, StopIteration, KeyError) as exc:
        raise ConfigError("dir", f"{directory} is not a readable campaign directory ({exc})") from None
    write_aggregate(directory, rows, meta)
    return [directory / "campaign.json", *write_figures(directory, header, rows, meta)]
