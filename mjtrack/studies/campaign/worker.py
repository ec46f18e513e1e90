"""One sample, start to finish: draw, validate, simulate, summarise. A pure function of (campaign, index).

This is what a local worker process or a Dask worker runs. It never raises for a sample's own
failure: a draw the scenario rejects is ``invalid``, an exception is ``error``, and the row says why.
Wall time is the only value that differs between two runs of one sample.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...support import _signals
from ...sim import runner
from ...verdict import theorem1
from ...inputs import scenario as scenario_mod
from ...errors import ConfigError, MjtrackError
from ...outputs import files
from ...outputs.save import save_run
from ...outputs.summary import summarize
from .sample import plant_for, scenario_for
from .spec import Campaign

#: Points of each run's decimated ||e(t)|| and V3(t) in traces.npz, on a uniform grid over the duration.
TRACE_POINTS = 256
#: Summary metrics copied into each row, in order (max_abs_roll_deg only for spatial vehicles), then
#: Theorem 1's verdict as dotted columns (``mjtrack.verdict.theorem1.COLUMNS``).
METRICS = ("final_position_error_m", "mean_position_error_last_10pct_m", "max_position_error_m", "max_abs_u1",
           "max_abs_u2", "min_sigma_B", "max_abs_roll_deg", *theorem1.COLUMNS)


#: The prefix of each requirement's robustness column (``requirements.settles``).
REQUIREMENT = "requirements."

#: One sample at a time per process: MuJoCo's warning handler (plants/mujoco.py) and the added-mass
#: completion's mjcb_control callback are process-global, so two runs in two threads of one process
#: (a ``dask worker`` with --nthreads > 1) would see each other's warnings and callbacks.
PROCESS_LOCK = threading.Lock()


@dataclass
class Outcome:
    """What one sample sends back: its row (key -> value) and its decimated trace (3 x TRACE_POINTS or None)."""

    sample: int
    row: dict
    trace: np.ndarray | None


def _trace(result, duration: float) -> np.ndarray | None:
    if not len(result.log):  # a controller whose child died before its first row: no trace (and not traced)
        return None
    err = result.position_error()
    t = result.column("t")
    grid = np.linspace(0.0, duration, TRACE_POINTS)
    inside = grid <= t[-1] + 1e-12
    out = np.full((3, TRACE_POINTS), np.nan)
    out[0] = grid
    out[1, inside] = np.interp(grid[inside], t, err)
    v3 = result.column("V3")
    ok = np.isfinite(v3)
    if ok.any():
        out[2, inside] = np.interp(grid[inside], t[ok], v3[ok])
    return out.astype(np.float32)


def _head(camp: Campaign, i: int, values: dict | None = None) -> tuple[dict, dict, str]:
    """(raw scenario, the row's first columns: sample, seed, the drawn values, and the plant) of sample ``i``
    (with ``values`` instead of its draws, when a search chose them)."""
    raw, values, seed = scenario_for(camp, i, values)
    return raw, {"sample": i, "seed": seed, **values}, plant_for(camp, values)


def simulate(raw: dict, deadline: float | None = None, plant: str = "mujoco"):
    """(setup, result, summary) of a drawn scenario on ``plant``; raises ConfigError for an invalid draw."""
    scenario_mod.check(raw)
    setup = scenario_mod.build(raw)
    result = runner.run(setup, runner.make_plant(setup, plant), deadline=deadline)
    return setup, result, summarize(result, setup.name, setup.vehicle.name, plant, setup.duration,
                                          setup.requirements, setup.signals)


def run_sample(camp: Campaign, i: int, keep_logs: str | None = None, values: dict | None = None) -> Outcome:
    """Run sample ``i`` (with ``values`` for its draws, if given) and return its row; ``keep_logs`` names a
    directory for ``<i>/`` run directories."""
    with PROCESS_LOCK:
        return _run_sample(camp, i, keep_logs, values)


def _run_sample(camp: Campaign, i: int, keep_logs: str | None, values: dict | None) -> Outcome:
    t0 = time.perf_counter()
    raw, row, plant = _head(camp, i, values)
    trace = None
    try:
        deadline = None if camp.timeout_s is None else t0 + camp.timeout_s
        setup, result, summary = simulate(raw, deadline, plant)
        row.update(status=summary["status"], message=summary["message"])
        row.update({k: summary.get(k) for k in METRICS if not k.startswith("theorem1.")})
        row.update(theorem1.flatten(summary["theorem1"]))
        row.update({f"{REQUIREMENT}{k}": v for k, v in summary["requirements"].items()})
        trace = _trace(result, setup.duration)
        if keep_logs is not None:
            # as lean as the figures: a page per sample is `mjtrack report DIR/runs/<i>` away
            try:
                dest = Path(keep_logs) / str(i)
                if os.path.lexists(dest) and not files.listed_run(dest.parent.parent, f"runs/{i}"):
                    raise files.UnsafeOutput(f"{dest} holds what the campaign's manifest does not list there; it "
                                             "was left as it is")
                save_run(dest, result, summary, scenario_mod.dumps(raw), setup.name, force=True,
                         figures=False, report=False)
            except (OSError, MjtrackError) as exc:  # a full disk, a link in the way: the run is what it was
                note = f"its log was not kept under --keep-logs ({getattr(exc, 'strerror', None) or exc})"
                row["message"] = f"{row['message']}; {note}" if row["message"] else note
    except ConfigError as exc:
        row.update(status="invalid", message=str(exc))
    except (KeyboardInterrupt, SystemExit, _signals.Terminated):
        raise
    except BaseException as exc:  # a sample's failure is a row, never the campaign's end
        where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        at = f" at {Path(where.filename).name}:{where.lineno}" if where else ""
        row.update(status="error", message=f"{type(exc).__name__}: {exc}{at}".replace("\n", " "))
    row["wall_time_s"] = time.perf_counter() - t0
    return Outcome(i, row, trace)


def failed(camp: Campaign, i: int, status: str, message: str, wall_time_s: float = math.nan,
           values: dict | None = None) -> Outcome:
    """The row of a sample that never returned (its worker died, or it overran a hard time limit)."""
    _, row, _ = _head(camp, i, values)
    return Outcome(i, {**row, "status": status, "message": message, "wall_time_s": wall_time_s}, None)
