"""Where a command's wall time went: named phases, each with the part numba spent compiling.

numba broadcasts ``"numba:compile"`` around every compile that its cache could not answer (a load from
the cache fires nothing), nested compiles within the outermost one; a ``TimingListener`` sums the
outermost spans. So a phase's compiling is measured, not inferred from a cold cache.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field


@dataclass
class Phases:
    """The phases of one command, in the order they ran.

    Attributes
    ----------
    start : float
        ``time.perf_counter()`` when the process began (Python's start-up is the first phase).
    spent : dict
        phase name -> (seconds, of which numba compiled, what it compiled), in the order the phases ran.
    """

    start: float = field(default_factory=lambda: time.perf_counter() - _age())
    spent: dict[str, tuple[float, float, str]] = field(default_factory=dict)

    def __post_init__(self):
        self.spent["starting Python"] = (time.perf_counter() - self.start, 0.0, "")

    @contextlib.contextmanager
    def phase(self, name: str, compiles: str = "code"):
        """Time the block as phase ``name``; ``compiles`` says what numba compiles in it, if it does."""
        t0 = time.perf_counter()
        with _compiles() as compiled:
            try:
                yield
            finally:  # a phase entered again (building, around the estimate) adds to itself, never replaces
                seconds, compiling, _ = self.spent.get(name, (0.0, 0.0, compiles))
                self.spent[name] = (seconds + time.perf_counter() - t0, compiling + compiled(), compiles)

    def sentence(self) -> str:
        """"T s in all: a s importing, b s compiling the law, ..." with every second of the wall time in it.

        Each phase's compiling is named apart from the rest of it; what no phase holds (parsing the
        arguments, the checks between phases) is "other".
        """
        total = time.perf_counter() - self.start
        parts, accounted = [], 0.0
        for name, (seconds, compiling, what) in self.spent.items():
            accounted += seconds
            if compiling >= 0.05:
                parts.append(f"{compiling:.1f} s compiling {what}")
            parts.append(f"{seconds - compiling:.1f} s {name}")
        other = total - accounted
        if other >= 0.05:
            parts.append(f"{other:.1f} s other")
        cached = " (numba caches what it compiled)" if any(c >= 0.05 for _, c, _ in self.spent.values()) else ""
        return f"{total:.1f} s in all: {', '.join(parts)}{cached}"


def _age() -> float:
    """Seconds since this process began (the kernel's start time; 0 where /proc does not say)."""
    try:
        with open("/proc/self/stat", "rb") as f:
            began = int(f.read().rsplit(b")", 1)[1].split()[19])  # field 22, starttime, in clock ticks
        with open("/proc/uptime", "rb") as f:
            now = float(f.read().split()[0])
        return max(0.0, now - began / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


@contextlib.contextmanager
def _compiles():
    """A function giving the seconds numba compiled while the block ran (0 without numba)."""
    try:
        from numba.core import event
    except ImportError:  # MJTRACK_NO_JIT without numba installed
        yield lambda: 0.0
        return
    listener = event.TimingListener()
    with event.install_listener("numba:compile", listener):
        yield lambda: listener.duration if listener.done else 0.0
