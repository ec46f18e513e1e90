"""Digests of files, and the checkout mjtrack runs from: the facts a record and the isolation both ask for.

``mjtrack.inputs.provenance`` writes them into every record; ``mjtrack.control.isolate`` names a controller's
numba cache by its files' digests, seals the checkout, and asks git once before any user's code can write
git's configuration.
"""

from __future__ import annotations

import functools
import hashlib
import os
import stat
import subprocess
from pathlib import Path

#: The directory that holds mjtrack's package: a checkout of its own when it has .git and pyproject.toml.
CHECKOUT = Path(__file__).resolve().parents[2]


def sha(path: Path, length: int = 16) -> str:
    """The SHA-256 of the regular file at ``path`` (its first ``length`` hex digits), or a phrase that is
    never a digest: ``not found``, ``not a regular file`` or ``unreadable (...)``. Opened without blocking,
    so a FIFO put where an input was (a report remade after the run hashes it again) is a value, not a hang."""
    h = hashlib.sha256()
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        return "not found"
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return "not a regular file"
        with os.fdopen(fd, "rb", closefd=False) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    finally:
        os.close(fd)
    return h.hexdigest()[:length]


def hashes(files) -> dict[str, str]:
    """path -> SHA-256 of ``files`` now (a build's, before a user's controller runs: ``Setup.input_sha256``)."""
    return {str(f): sha(Path(f), 64) for f in files}


#: git without the user's and the system's configuration, and without the hooks a repository's own may
#: name: a user's controller could have written either (``mjtrack.control.isolate`` asks ``git`` before
#: it runs one, and this is the second fence).
_GIT_ENV = {"GIT_CONFIG_GLOBAL": os.devnull, "GIT_CONFIG_NOSYSTEM": "1", "GIT_TERMINAL_PROMPT": "0"}
_GIT_SAFE = ["-c", "core.fsmonitor=false", "-c", f"core.hooksPath={os.devnull}", "-c", "core.untrackedCache=false"]


def _git(args: list[str]) -> str | None:
    try:
        out = subprocess.run(["git", *_GIT_SAFE, "-C", str(CHECKOUT), *args], capture_output=True, text=True,
                             timeout=10, env={**os.environ, **_GIT_ENV})
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.cache
def git() -> dict | None:
    """{"commit", "dirty"} when mjtrack runs from a git checkout of its own, else None (an installed wheel).

    ``dirty`` counts tracked files only: a run's own outputs under the checkout do not make it dirty.
    Asked once per process: the code that runs is the one imported, whatever the checkout does later,
    and a comparison or a replay writes several records.
    """
    if not (CHECKOUT / ".git").exists() or not (CHECKOUT / "pyproject.toml").is_file():
        return None
    commit = _git(["rev-parse", "HEAD"])
    if commit is None:
        return None
    status = _git(["status", "--porcelain", "--untracked-files=no"])
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}

