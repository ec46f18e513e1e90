"""Mutants of the margins verdict (mjtrack/margins/levels.py), each applied alone: do the fast tests kill it?

    python docs/tools/margins_mutants.py

Each mutant is a bug the bracket or a level's outcome could plausibly have. The file is restored
after each, and after an interrupt.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LEVELS = ROOT / "mjtrack" / "margins" / "levels.py"
MUTANTS = [
    ('status == "ok" and math.isfinite(r)', "math.isfinite(r)"),  # a diverged run holds its level
    ("if any(r < 0 for r, _ in runs):", "if any(r <= 0 for r, _ in runs):"),  # a robustness of 0 breaks
    ("            if self.outcomes[t] != HELD:\n                break\n", ""),  # held past a broken level
    ("return b is None or not any(o == HELD and t > b for t, o in self.outcomes.items())", "return True"),
    ("if c - h <= self.tolerance:", "if c - h <= 2 * self.tolerance:"),  # a bracket twice the tolerance
    ("        if j - i <= 1:", "        if j - i <= 2:"),  # a lattice bracket two points wide
    ("return min((t for t, o in self.outcomes.items() if o == BROKEN), default=None)",
     "return max((t for t, o in self.outcomes.items() if o == BROKEN), default=None)"),  # the farthest broken
]


def main() -> int:
    original = LEVELS.read_text()
    survived = 0
    try:
        for old, new in MUTANTS:
            assert old in original, old
            LEVELS.write_text(original.replace(old, new, 1))
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "tests/test_margins.py", "-m",
                                "not physics", "-p", "no:cacheprovider"], capture_output=True, text=True, cwd=ROOT)
            killed = r.returncode != 0
            survived += not killed
            print("killed  " if killed else "SURVIVED", "|", old.strip().splitlines()[0][:70], "->", new.strip()[:40])
    finally:
        LEVELS.write_text(original)
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
