"""Where to look next along one direction: the bracket of the farthest level that held and the nearest that broke.

A direction (or a ray) is a path t in [0, 1] from the nominal point (t = 0) to the far end (t = 1).
Its search runs in stages, every level of a stage at once: first a scan of ``SCAN + 1`` evenly
spaced levels, then, each stage, ``SPLIT - 1`` levels evenly inside the bracket (h, c), where h is
the farthest level such that every level evaluated from 0 up to it held and c the nearest level
past h that did not. It stops when the bracket is narrower than the tolerance (in t), or holds two
neighbouring points of a lattice. Nothing here assumes that a level past one that broke breaks too:
a held level found past a broken one makes the direction non-monotone, and it is reported, never
hidden (``Bracket.monotone``).

An outcome (``outcome``) is ``HELD`` (every run of the level ended ``ok`` and kept the objective),
``BROKEN`` (a run violated it: its robustness is below zero, whatever ended the run after) or
``UNDECIDED`` (no violation, and a run that did not end ``ok``: it diverged, MuJoCo warned about or
reset it, its controller failed, it timed out or its draw was invalid). A run that diverged with its
bound still kept has not kept it: the bound held only up to where the run stopped being the
vehicle's motion. An undecided level is not a level that held: it ends the held stretch like a
broken one, but it is never ``broken_at``.
"""

from __future__ import annotations

import functools
import math

from ...verdict.statuses import judged

HELD, BROKEN, UNDECIDED = "held", "broken", "undecided"


def outcome(runs) -> str:
    """A level's outcome from its runs, each (robustness, status); NaN robustness: the run has none.

    Broken takes a judged run's violation (``mjtrack.verdict.statuses``: an error or a timeout breaks nothing);
    held, every run ``ok`` with a robustness; anything else is undecided."""
    runs = list(runs)
    if any(judged(status) and r < 0 for r, status in runs):
        return BROKEN
    return HELD if runs and all(status == "ok" and math.isfinite(r) for r, status in runs) else UNDECIDED
#: Intervals of the first stage's scan.
SCAN = 8
#: Intervals each later stage cuts the bracket into.
SPLIT = 4


class Bracket:
    """One direction's levels and outcomes, along t in [0, 1].

    Parameters
    ----------
    tolerance : float
        Stop when the bracket is at most this wide, in t.
    points : int or None
        None for a continuous direction; else the number of lattice points, at t = i / (points - 1).
    """

    def __init__(self, tolerance: float, points: int | None = None):
        if points is not None and points < 2:
            raise ValueError("a lattice direction needs two points at least")
        self.tolerance, self.points = tolerance, points
        self.outcomes: dict[float, str] = {}

    def _t(self, i: int) -> float:
        return i / (self.points - 1)

    def _index(self, t: float) -> int:
        return round(t * (self.points - 1))

    def record(self, t: float, outcome: str) -> None:
        if outcome not in (HELD, BROKEN, UNDECIDED):
            raise ValueError(f"unknown outcome {outcome!r}")
        self.outcomes[t] = outcome

    @property
    def held_up_to(self) -> float | None:
        """The farthest level such that every level evaluated from 0 up to it held; None if 0 did not."""
        h = None
        for t in sorted(self.outcomes):
            if self.outcomes[t] != HELD:
                break
            h = t
        return h

    @property
    def broken_at(self) -> float | None:
        """The nearest level that broke, wherever it is; None if none did."""
        return min((t for t, o in self.outcomes.items() if o == BROKEN), default=None)

    @property
    def monotone(self) -> bool:
        """False where a level broke nearer than a level that held."""
        b = self.broken_at
        return b is None or not any(o == HELD and t > b for t, o in self.outcomes.items())

    def _gap(self) -> tuple[float, float] | None:
        """(h, c): the held stretch's end and the next level evaluated past it; None when nothing lies past h."""
        h = self.held_up_to
        if h is None:
            return None
        past = [t for t in self.outcomes if t > h]
        return (h, min(past)) if past else None

    def next(self) -> list[float]:
        """The levels of the next stage, nearest first; [] when the search is done."""
        if not self.outcomes:
            if self.points is None:
                return [j / SCAN for j in range(SCAN + 1)]
            return [self._t(i) for i in self._scan()]
        gap = self._gap()
        if gap is None:
            return []
        h, c = gap
        if self.points is None:
            if c - h <= self.tolerance:
                return []
            return [h + (c - h) * k / SPLIT for k in range(1, SPLIT)]
        i, j = self._index(h), self._index(c)
        return [self._t(i + k) for k in _inside(j - i)]

    def _scan(self) -> list[int]:
        """A lattice's first stage: the indices of SCAN + 1 evenly spaced levels, each once."""
        return sorted({round(j * (self.points - 1) / SCAN) for j in range(SCAN + 1)})

    def stages_at_most(self) -> int:
        """An upper bound on the stages this search can take (the scan included).

        A continuous direction's is the stages it takes: the scan leaves a bracket 1 / SCAN wide, and each stage
        narrows it SPLIT times. A lattice's is the most stages its search can take, exactly: the scan, then the
        most a bracket between two of its levels can take (``_closing``)."""
        if self.points is None:
            width = 1.0 / SCAN
            return 1 + max(0, math.ceil(math.log(max(width / max(self.tolerance, 1e-300), 1.0)) / math.log(SPLIT)))
        scan = self._scan()
        return 1 + max(_closing(b - a) for a, b in zip(scan, scan[1:]))


def _inside(n: int) -> list[int]:
    """The levels a stage evaluates inside a lattice bracket n intervals wide, as offsets from its held end: SPLIT - 1
    evenly spaced lattice points, each once and neither end (none when the ends are neighbours: 1 / SPLIT rounds to 0
    and (SPLIT - 1) / SPLIT to 1)."""
    return sorted({round(n * k / SPLIT) for k in range(1, SPLIT)} - {0, n})


@functools.cache
def _closing(n: int) -> int:
    """The most stages that close a lattice bracket n intervals wide. A stage evaluates ``_inside(n)``, and the next
    bracket can be any of the pieces they cut it into (a held level, then one that did not hold: nothing is assumed
    of the levels' order), so the worst is a stage more than the worst piece's."""
    ends = [0, *_inside(n), n]
    return 0 if n <= 1 else 1 + max(_closing(b - a) for a, b in zip(ends, ends[1:]))
