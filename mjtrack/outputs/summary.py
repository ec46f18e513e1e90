"""summary.json: the run's metrics, with a fixed set of keys that later checks read."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from ..sim.runner import Result
from ..support.paths import is_dir


def _final_window(t: np.ndarray) -> np.ndarray:
    """Rows in the last 10 % of the simulated time."""
    return t >= t[-1] - 0.1 * (t[-1] - t[0])


def summarize(result: Result, scenario: str, vehicle: str, plant: str, duration: float,
              requirements: dict | None = None, signals: dict | None = None) -> dict:
    """The summary.json record for a finished (or diverged) run.

    ``requirements`` (name -> ``mjtrack.verdict.requirements.Requirement``, on the vehicle's ``signals``)
    are judged on the log: their robustness is the record's ``requirements``, name -> float or None
    (undecided), and ``requirements_undecided`` says why of each None.
    """
    from ..verdict.requirements import evaluate
    from ..verdict.statuses import judged

    c = result.column
    dim = 3 if "z" in result.columns else 2
    axes = "xyz"[:dim]
    err = result.position_error()
    last = result.last_valid  # "final" is the last state of the plant's own (not one MuJoCo reset to)
    own = max(1, result.own_rows)  # and so are the mean, the extremes and the requirements: no row after it
    if not len(result.log):  # a controller whose process died before the first row: nothing to describe
        return _record(result, scenario, vehicle, plant, duration, None, None, None, None, None,
                       dict.fromkeys(requirements or {}),
                       dict.fromkeys(requirements or {}, "the run ended before its first row"))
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
        extra = {"max_abs_roll_deg": float(np.degrees(np.abs(c("roll")[:own]).max())),
                 "max_abs_pitch_deg": float(np.degrees(np.abs(c("pitch")[:own]).max()))}
    sigma = c("sigma_min_B")[:own]
    undecided: dict = {}
    if judged(result.status):
        values = evaluate(requirements or {}, result, result.theorem1, signals or {}, undecided)
    else:  # only a judged run has requirement values (mjtrack.verdict.statuses): an error is not a violation
        values = {name: None for name in requirements or {}}
        undecided = {name: f"the run ended {result.status}, which has no requirement values" for name in values}
    t_own = c("t")[:own]
    return _record(result, scenario, vehicle, plant, duration, float(err[last]), last != -1,
                   float(err[:own][_final_window(t_own)].mean()), final,
                   float(np.nanmin(sigma)) if np.isfinite(sigma).any() else None, values, undecided, **extra)


def _record(result, scenario, vehicle, plant, duration, final_error, last_is_valid, mean_last, final, min_sigma,
            requirements, undecided, **extra) -> dict:
    return {
        "scenario": scenario,
        "vehicle": vehicle,
        "plant": plant,
        "status": result.status,
        "message": result.message,
        # why it ended and the facts behind it, as fields; the message is made from them (mjtrack.sim.outcome)
        "outcome": result.outcome.record() if result.outcome is not None else None,
        "duration_s": duration,
        "steps": result.steps,
        "wall_time_s": result.wall_time_s,
        # compiling the loop (a cold cache: "compiled") or loading it, apart from wall_time_s
        "compile_time_s": result.compile_time_s,
        "compiled": result.compiled,
        "isolation": result.isolation,
        "final_position_error_m": final_error,
        # the time of the row ``final`` and the final error describe: the run's end, or the last valid step
        "final_is_last_valid_step": last_is_valid,
        "mean_position_error_last_10pct_m": mean_last,
        "max_position_error_m": float(result.max_position_error),
        "final": final,
        "max_abs_u1": float(result.max_abs_u1),
        "max_abs_u2": float(result.max_abs_u2),
        "min_sigma_B": min_sigma,
        **extra,
        # Theorem 1's verdict for this run's gains on the nominal model (mjtrack.verdict.theorem1); None without the law
        "theorem1": result.theorem1,
        "requirements": requirements,
        "requirements_undecided": undecided,
    }


def write_summary(directory: Path, name: str, summary: dict) -> None:
    """Write ``summary`` as ``directory/name`` (through ``files.write``); NaN and Inf are not JSON: null."""
    from . import files

    clean = json.loads(json.dumps(summary, default=float), parse_constant=lambda _: None)
    files.write(directory, name, json.dumps(clean, indent=2) + "\n")


def write_log(directory: Path, name: str, result: Result) -> None:
    from . import files

    with files.opened(directory, name) as f:
        np.savetxt(f, result.log, delimiter=",", header=",".join(result.columns), comments="", fmt="%.17g")


def core_columns(dim: int) -> list[str]:
    """Columns every log.csv of a ``dim``-D vehicle has, and that figures and videos read."""
    axes = "xyz"[:dim]
    attitude = ["yaw"] if dim == 2 else ["roll", "pitch", "yaw"]
    vel = ["u", "v", "w"][:dim]
    rates = ["r"] if dim == 2 else ["p", "q", "r"]
    return ["t", *axes, *attitude, *(f"{a}_d" for a in axes), *(f"{a}dot_d" for a in axes),
            *(f"e_{a}" for a in axes), *vel, *rates, "u1", "V3", "qpos_0"]


def _bad(name: str, problem: str):
    from ..errors import ConfigError

    return ConfigError(name, problem)


def read_log(directory: Path, name: str = "log.csv") -> tuple[list[str], np.ndarray]:
    """The columns and rows of ``directory/name``, a log.csv written by ``write_log`` (read by ``files.read_bytes``).

    Raises
    ------
    ConfigError
        Naming the file and what is wrong with it: unreadable, empty, no rows,
        missing columns, ragged or non-numeric rows.
    """
    from . import files

    path = Path(directory) / name
    try:
        header, _, text = files.read_bytes(directory, name).decode("utf-8").partition("\n")
    except UnicodeDecodeError:
        raise _bad(str(path), "is not a text file: not a log that mjtrack wrote") from None
    except (OSError, ValueError) as exc:
        raise _bad(str(path), f"cannot read it ({getattr(exc, 'strerror', None) or exc})") from None
    columns = header.strip().split(",")
    if not header.strip():
        raise _bad(str(path), "is empty: not a log that mjtrack wrote")
    dim = 3 if "z" in columns else 2
    missing = [c for c in core_columns(dim) if c not in columns]
    if missing:
        raise _bad(str(path), f"lacks the columns {', '.join(missing)}: not a log that mjtrack wrote")
    if not text.strip():
        raise _bad(str(path), "has a header but no rows")
    try:
        data = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2)
    except ValueError as exc:
        raise _bad(str(path), f"has a malformed row (truncated or not numbers): {str(exc).splitlines()[0]}") from None
    if data.shape[1] != len(columns):
        raise _bad(str(path), f"has {data.shape[1]} values per row for {len(columns)} columns")
    wrong = _times_wrong(data[:, columns.index("t")])
    if wrong:
        raise _bad(str(path), f"has a time column {wrong}: not a log that mjtrack wrote")
    return columns, data


def _times_wrong(t: np.ndarray, until: float = math.inf) -> str | None:
    """What is wrong with a log's (or frames') times, or None: they are finite, from 0, never decreasing, and
    end by ``until`` (the run's duration): every figure's axis and every video's frame count comes from them."""
    if not np.isfinite(t).all():
        return "that is not finite"
    if t[0] < 0 or (np.diff(t) < 0).any():
        return "that runs backwards or starts before 0"
    if t[-1] > until * (1 + 1e-9):
        return f"that ends at {t[-1]:.6g} s, after the run's end at {until:.6g} s"
    return None


class RunDir:
    """A finished run directory, read and checked: its log, summary, scenario name and saved frames."""

    def __init__(self, columns, data, summary, frames):
        self.columns, self.data, self.summary, self.frames = columns, data, summary, frames

    @property
    def name(self) -> str:
        return str(self.summary.get("scenario", "run"))


def read_run(d: Path, need_scenario: bool = False) -> RunDir:
    """Read a run directory for ``plot`` or ``render``; every problem is a one-line ConfigError."""
    if not is_dir("dir", d):
        raise _bad("dir", f"{d} is not a directory")
    from .rundir import mark_kind

    kind = mark_kind(d)
    if kind == "comparison":  # its runs are inside it, one directory per controller
        runs = sorted(p.name for p in d.iterdir() if mark_kind(p) == "run")
        raise _bad("dir", f"{d} is an mjtrack comparison directory: give one of its runs, "
                          f"{', '.join(str(d / r) for r in runs) or '(none)'}")
    if kind not in (None, "run"):
        raise _bad("dir", f"{d} is an mjtrack {kind} directory, not a run directory")
    needed = ["log.csv", "summary.json"] + (["scenario.toml"] if need_scenario else [])
    from . import files

    for name in needed:
        if not (d / name).is_file():
            raise _bad("dir", f"{d} is not a run directory (no {name})")
    if need_scenario:  # render loads it by path: a link (to a file outside) or a FIFO is refused here first
        try:
            files.read_bytes(d, "scenario.toml")
        except (OSError, ValueError) as exc:
            raise _bad(str(d / "scenario.toml"), f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    # what plot and render draw into a directory mjtrack marked is listed as mjtrack's: drawn from its files alone
    files.check_sources(d, ["log.csv", "summary.json", "frames.npy", "scenario.toml"])
    columns, data = read_log(d)  # log.csv and summary.json through the one reader too

    try:
        summary = files.read_json(d / "summary.json")
    except (OSError, ValueError) as exc:
        raise _bad(str(d / "summary.json"), f"is not mjtrack's ({exc.strerror if isinstance(exc, OSError) else exc})") from None
    duration = summary.get("duration_s") if isinstance(summary, dict) else None
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 < duration < math.inf:
        raise _bad(str(d / "summary.json"), f"has duration_s = {duration!r}: not mjtrack's (a positive number)")
    steps = summary.get("steps")
    # the last step's time is round(duration / dt) dt, up to half a step past the duration
    until = duration + (duration / steps if isinstance(steps, int) and not isinstance(steps, bool) and steps > 0 else 0)
    wrong = _times_wrong(data[:, columns.index("t")], until)
    if wrong:
        raise _bad(str(d / "log.csv"), f"has a time column {wrong}: not a log that mjtrack wrote")
    frames = None
    fpath = d / "frames.npy"
    try:
        raw = files.read_bytes(d, fpath.name)
    except FileNotFoundError:
        raw = None
    except (OSError, ValueError) as exc:
        raise _bad(str(fpath), f"cannot read it ({getattr(exc, 'strerror', None) or exc})") from None
    if raw is not None:
        try:
            frames = _array(raw)
        except (OSError, ValueError, EOFError) as exc:
            raise _bad(str(fpath), f"is not a readable array ({str(exc).splitlines()[0]})") from None
        from ..support.logformat import frame_layout

        width = frame_layout(3 if "z" in columns else 2, sum(c.startswith("qpos_") for c in columns))["qpos"][1]
        if frames.ndim != 2 or frames.shape[1] != width or len(frames) == 0 \
                or not np.issubdtype(frames.dtype, np.floating):
            raise _bad(str(fpath), f"has shape {frames.shape} {frames.dtype}; expected (frames, {width}) floats")
        wrong = _times_wrong(frames[:, 0], until)
        if wrong:
            raise _bad(str(fpath), f"has a time column {wrong}: not frames that mjtrack wrote")
    return RunDir(columns, data, summary, frames)



def _array(raw: bytes) -> np.ndarray:
    """An .npy file's array, once its header's shape and type are those of the bytes that follow: a 128-byte
    file can claim 256 TiB, and ``np.load`` allocates what the header says before it reads."""
    f = io.BytesIO(raw)
    version = np.lib.format.read_magic(f)
    shape, fortran, dtype = (np.lib.format.read_array_header_1_0 if version == (1, 0) else
                             np.lib.format.read_array_header_2_0)(f)
    if dtype.hasobject:
        raise ValueError("it holds Python objects")
    if int(np.prod(shape, dtype=object)) * dtype.itemsize != len(raw) - f.tell():
        raise ValueError(f"its header claims shape {shape} of {dtype}, which is not the {len(raw) - f.tell()} bytes "
                         "it holds")
    return np.load(io.BytesIO(raw), allow_pickle=False)
