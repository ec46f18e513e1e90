"""The one status table: what each way a run can end means, and which of them carry the vehicle's numbers.

Every count, optimizer and figure asks ``judged`` before it reads a robustness, a Theorem 1 verdict or a
requirement value: only a run that simulated to its end (``ok``) or until the loop itself stopped the
vehicle (``diverged``: a non-finite state, an error over the limit, B's rank lost, a MuJoCo warning)
has them. A run the controller's failure or the wall clock cut short (``error``, ``timeout``) stopped
for a reason that is not the vehicle's, and one that never ran (``invalid``, ``lost``) has no data:
a robustness read from either would count a crash as a violation.
"""

from __future__ import annotations

import math

#: status -> what it means. The first four a run's summary.json can hold; a campaign's rows add the last two.
MEANINGS = {
    "ok": "simulated to its end",
    "diverged": "the loop stopped the vehicle (non-finite state, error over the limit, B's rank lost, a MuJoCo warning)",
    "error": "the controller failed, or its process died",
    "timeout": "the wall-time limit cut it short",
    "invalid": "its drawn scenario was refused before it ran",
    "lost": "its worker died or the cluster lost it",
}
STATUSES = tuple(MEANINGS)
#: The statuses whose runs carry a robustness, a verdict and requirement values (and a trace).
JUDGED = ("ok", "diverged")
#: Statuses that say nothing about the sample itself: ``--resume`` reruns them; every other status is final.
RETRIED = ("timeout", "lost")


def judged(status: str) -> bool:
    """Whether a run that ended with ``status`` has a robustness, a verdict and requirement values."""
    return status in JUDGED


def value(row: dict, column: str) -> float:
    """The number in ``row[column]`` (a value, or runs.csv's text), NaN where the row's status is not
    ``judged``, or the cell is empty, None or not finite."""
    if not judged(row.get("status", "")):
        return math.nan
    cell = row.get(column)
    if cell is None or cell == "" or isinstance(cell, bool):
        return math.nan
    try:
        out = float(cell)
    except (TypeError, ValueError):
        return math.nan
    return out if math.isfinite(out) else math.nan
