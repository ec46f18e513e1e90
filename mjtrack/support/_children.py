"""Child processes mjtrack starts (campaign workers, isolated controllers): they die with their parent,
and their end is told in words."""

from __future__ import annotations

import os
import signal
import sys

#: prctl's PR_SET_PDEATHSIG (linux/prctl.h): the signal the kernel sends a process when its parent dies.
PR_SET_PDEATHSIG = 1


def die_with(parent: int | None) -> None:
    """Have the kernel kill this child when its parent dies (Linux), and leave now if it already has
    (``parent`` None: a child whose parent is outside its PID namespace, where getppid() says 0).

    A forked child inherits the parent's ends of every pipe, so it would never see its own pipe close:
    after a ``kill -KILL`` of a campaign, its workers lived on (120 s and counting). Elsewhere the pipe
    is still the only sign.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
        except (OSError, AttributeError):
            pass
    if parent is not None and os.getppid() != parent:
        os._exit(0)


def describe_exit(code: int | None) -> str:
    """A child's ``exitcode`` (multiprocessing's: negative for a signal) in words."""
    if code is None:
        return "it vanished"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"
