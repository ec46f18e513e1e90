"""The project's one JIT switch.

The hot path (the law, the vehicles' forces, the small linear algebra) is
plain numpy-style Python compiled by numba, cached on disk, in nopython mode
and without fastmath, so results stay IEEE-exact and repeatable. Setting
MJTRACK_NO_JIT=1 runs the same source as ordinary Python (slow, for debugging
and for checking the compiled code against the interpreter).

numba's cache checks only the source file of the function it caches, not of
the functions it calls and inlines, so a change to the law would leave the
runner's cached step stale. The cache therefore lives in a directory named
after a hash of every mjtrack source file and the numba version.
"""

import hashlib
import os
from pathlib import Path

JIT = os.environ.get("MJTRACK_NO_JIT") != "1"
_PACKAGE = Path(__file__).resolve().parent


def _source_hash() -> str:
    h = hashlib.sha256()
    for f in sorted(_PACKAGE.rglob("*.py")):
        h.update(f.relative_to(_PACKAGE).as_posix().encode())
        h.update(f.read_bytes())
    try:
        from importlib.metadata import version

        h.update(version("numba").encode())
    except Exception:
        pass
    return h.hexdigest()[:16]


#: A hash of every mjtrack source file and the numba version: names the cache, and a campaign's inputs.
SOURCE_HASH = _source_hash()
CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjtrack" / f"numba-{SOURCE_HASH}"

if JIT:
    os.environ.setdefault("NUMBA_CACHE_DIR", str(CACHE_DIR))
    from numba import njit as _njit

    def njit(fn=None, *, inline=False):
        """Compile ``fn`` (cached, nogil). ``inline=True`` inlines it into its callers' numba IR: it
        then has no machine code of its own, so a large callee is generated once per entry point
        instead of once more for itself (``mjtrack.control.kernel``)."""
        if fn is None:
            return lambda f: njit(f, inline=inline)
        return _njit(cache=True, nogil=True, inline="always" if inline else "never")(fn)
else:
    def njit(fn=None, *, inline=False):
        return fn if fn is not None else (lambda f: f)


#: numba's index files of the two entry points a run compiles: the law Python calls, and the loop.
#: The names follow ``mjtrack.specialise.specialised_name`` and the functions' names.
COMPILED_RUN = ("*kernel__*.law_of-*.nbi", "*loop__*.advance-*.nbi")


def cache_is_cold() -> bool:
    """True when no vehicle's law and loop are both cached yet (the first run compiles them, ~25 s)."""
    if not JIT:
        return False
    cache = Path(os.environ.get("NUMBA_CACHE_DIR", CACHE_DIR))
    return not all(any(cache.rglob(pattern)) for pattern in COMPILED_RUN)
