"""Mutants of the margins verdict (mjtrack/margins/levels.py), each applied alone: do the fast tests kill it?

    python docs/tools/margins_mutants.py

Each mutant is a bug the bracket or a level's outcome could plausibly have. It is applied to a copy
of the checkout in a temporary folder, never to the checkout itself: a run of mjtrack started
meanwhile would import the mutant (it did once, and a margins record measured a diverged level as
held).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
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
    survived = 0
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "mjtrack-mutants"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".git", "runs", "__pycache__", "*.egg-info"))
        levels = copy / "mjtrack" / "margins" / "levels.py"
        original = levels.read_text()
        env = {**os.environ, "PYTHONPATH": str(copy)}  # the copy's mjtrack, not the installed checkout's
        for old, new in MUTANTS:
            assert old in original, old
            levels.write_text(original.replace(old, new, 1))
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "tests/test_margins.py", "-m",
                                "not physics", "-p", "no:cacheprovider"], capture_output=True, text=True, cwd=copy,
                               env=env)
            killed = r.returncode != 0
            survived += not killed
            print("killed  " if killed else "SURVIVED", "|", old.strip().splitlines()[0][:70], "->", new.strip()[:40])
        levels.write_text(original)
        r = subprocess.run([sys.executable, "-c", "import mjtrack; print(mjtrack.__file__)"], capture_output=True,
                           text=True, cwd=copy, env=env)
        assert r.stdout.startswith(str(copy)), r.stdout  # the tests ran on the copy
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
