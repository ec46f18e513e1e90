"""Run mutants of mjtrack's code, each applied alone to a copy of the checkout: does a test kill it?

A mutant is (file, old text, new text, the pytest arguments that should kill it). Each is applied to a
copy of the checkout in a temporary folder, never to the checkout itself: a run of mjtrack started
meanwhile would import the mutant (it did once, and a margins record measured a diverged level as
held). Used by ``margins_mutants.py`` and ``hostile_mutants.py``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main(mutants: list[tuple[str, str, str, list[str]]]) -> int:
    """Apply each mutant alone, run its tests on the copy, and print killed or SURVIVED; 1 if any survived."""
    survived = 0
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "mjtrack-mutants"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".git", ".venv", "runs", "__pycache__", "*.egg-info"))
        env = {**os.environ, "PYTHONPATH": str(copy)}  # the copy's mjtrack, not the installed checkout's
        for tests in {tuple(m[3]) for m in mutants}:  # each selection passes unmutated: else every kill is void
            if _pytest(list(tests), copy, env) != 0:
                raise SystemExit(f"the tests {list(tests)} fail without a mutant: nothing they kill counts")
        for rel, old, new, tests in mutants:
            path = copy / rel
            original = path.read_text()
            assert original.count(old) == 1, (rel, old)
            path.write_text(original.replace(old, new, 1))
            try:
                code = _pytest(tests, copy, env)
            finally:
                path.write_text(original)
            if code not in (0, 1):  # a usage or collection error is no kill: the tests did not run
                raise SystemExit(f"pytest exited {code} on the mutant of {rel}: fix its test selection {tests}")
            killed = code == 1
            survived += not killed
            print("killed  " if killed else "SURVIVED", "|", rel, "|", old.strip().splitlines()[0][:60], "->",
                  new.strip().splitlines()[0][:40] if new.strip() else "(deleted)", flush=True)
        r = subprocess.run([sys.executable, "-c", "import mjtrack; print(mjtrack.__file__)"], capture_output=True,
                           text=True, cwd=copy, env=env)
        assert r.stdout.startswith(str(copy)), r.stdout  # the tests ran on the copy
    print(f"{len(mutants) - survived} of {len(mutants)} killed")
    return 1 if survived else 0


#: Seconds a mutant's tests may take: past it, they hang on the mutant, which is a failure CI would see.
LIMIT_S = 900


def _pytest(tests: list[str], copy: Path, env: dict) -> int:
    """pytest's exit code on ``tests`` in ``copy``: 1 (failed) also where they overran ``LIMIT_S``."""
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
                           capture_output=True, text=True, cwd=copy, env=env, timeout=LIMIT_S)
    except subprocess.TimeoutExpired:
        return 1
    # 0 without pytest's summary is no pass: the mutant let a user's os._exit(0) end the test process itself
    return 1 if r.returncode == 0 and not re.search(r"\b\d+ passed\b", r.stdout) else r.returncode
