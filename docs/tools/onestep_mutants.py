"""Mutants of the one-step map's verdict (mjtrack/sim/onestep.py, mjtrack/sim/sampling.py), each applied alone:
do the fast tests of tests/test_onestep.py kill it?

    python docs/tools/onestep_mutants.py

Each mutant is a bug the map, its verdict or its use could plausibly have. It is applied to a copy of the
checkout (``mutate.main``).
"""

from __future__ import annotations

from mutate import main

ONESTEP, ANALYSIS = "mjtrack/sim/onestep.py", "mjtrack/sim/sampling.py"
TESTS = ["tests/test_onestep.py", "-m", "not physics"]
MUTANTS = [
    # the raw rule: a radius over 1 diverges, neutral and transient modes included
    (ONESTEP, "return not self.excess_rate_per_s <= limit or self.diverged_s is not None",
     "return not self.spectral_radius <= 1.0 or self.diverged_s is not None", TESTS),
    (ONESTEP, "limit = max(EXCESS_LIMIT, PERIOD_FLOOR / self.period_s)", "limit = 10 * EXCESS_LIMIT", TESTS),
    # no reference: what the loop closed at every step grows too is blamed on the hold
    (ONESTEP, "grown = math.log(r) if math.isnan(r_ref) else math.log(r) - max(math.log(r_ref), 0.0)",
     "grown = math.log(r)", TESTS),
    (ONESTEP, "            if kink <= KINK_TOL:\n                break\n", "            break\n", TESTS),  # kinks kept
    (ONESTEP, "if small > 0.3 * gap:", "if small > 0.0:", TESTS),  # curvature called a kink
    (ONESTEP, "            if j % E == 0:\n", "            if True:\n", TESTS),  # no hold: the law every step
    (ONESTEP, "due = next((c for s, c in reversed(cmds) if s + d <= j), idle)", "due = cmds[-1][1]", TESTS),  # no delay
    (ONESTEP, "jac[:, i] = (up - down) / (2 * h)", "jac[:, i] = (up - down) / h", TESTS),  # a difference off by 2
    (ANALYSIS, "            if here.diverges:  # the longest period", "            if False:  # the longest period",
     TESTS),  # no suggestion
]


if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
