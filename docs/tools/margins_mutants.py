"""Mutants of the margins verdict (mjtrack/studies/margins/levels.py), each applied alone: do the fast tests kill it?

    python docs/tools/margins_mutants.py

Each mutant is a bug the bracket or a level's outcome could plausibly have. It is applied to a copy
of the checkout (``mutate.main``).
"""

from __future__ import annotations

from mutate import main

LEVELS, TESTS = "mjtrack/studies/margins/levels.py", ["tests/test_margins.py", "-m", "not physics"]
MUTANTS = [
    (LEVELS, 'status == "ok" and math.isfinite(r)', "math.isfinite(r)", TESTS),  # a diverged run holds its level
    (LEVELS, "and r < 0 for r, status in runs):", "and r <= 0 for r, status in runs):", TESTS),  # a robustness of 0 breaks
    (LEVELS, "            if self.outcomes[t] != HELD:\n                break\n", "", TESTS),  # held past a broken level
    (LEVELS, "return b is None or not any(o == HELD and t > b for t, o in self.outcomes.items())", "return True", TESTS),
    (LEVELS, "if c - h <= self.tolerance:", "if c - h <= 2 * self.tolerance:", TESTS),  # a bracket twice the tolerance
    (LEVELS, "    return sorted({round(n * k / SPLIT) for k in range(1, SPLIT)} - {0, n})",
     "    return [] if n <= 2 else sorted({round(n * k / SPLIT) for k in range(1, SPLIT)} - {0, n})",
     TESTS),  # a lattice bracket two intervals wide never split
    (LEVELS, "return min((t for t, o in self.outcomes.items() if o == BROKEN), default=None)",
     "return max((t for t, o in self.outcomes.items() if o == BROKEN), default=None)", TESTS),  # the farthest broken
]


if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
