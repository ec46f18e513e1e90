"""The project's one JIT switch.

The hot path (the law, the vehicles' forces, the small linear algebra) is
plain numpy-style Python compiled by numba, cached on disk, in nopython mode
and without fastmath, so results stay IEEE-exact and repeatable. Setting
MJTRACK_NO_JIT=1 runs the same source as ordinary Python (slow, for debugging
and for checking the compiled code against the interpreter).
"""

import os

JIT = os.environ.get("MJTRACK_NO_JIT") != "1"

if JIT:
    from numba import njit as _njit

    def njit(fn):
        return _njit(cache=True, nogil=True)(fn)
else:
    def njit(fn):
        return fn


def cache_is_cold() -> bool:
    """True when the law's compiled code is not cached yet (the first run compiles it, ~1 min)."""
    if not JIT:
        return False
    from pathlib import Path

    cache = Path(__file__).resolve().parent / "control" / "__pycache__"
    return not any(cache.glob("kernel.law-*.nbi"))
