"""libmujoco's C entry points for compiled code: ``mj_step`` by symbol, mjData's arrays, the global callbacks.

The mujoco wheel ships ``libmujoco.so`` beside its bindings, and ``MjModel._address`` and
``MjData._address`` give the C pointers the bindings wrap. Compiled code calls
``mj_step(m, d)`` and ``mj_factorM(m, d)`` by *symbol name* (``numba.types.ExternalFunction``,
resolved by LLVM in the library loaded here), not by a ctypes address: an address is baked
into the machine code and differs per process, so numba would refuse to cache it; a symbol is
resolved afresh at each load. A pointer and an ``intp`` pass in the same register under the
x86-64 and AArch64 C ABIs, so the pointers travel as integers.

``field_offsets`` finds where mjData keeps the pointer to each of its arrays, by looking for
the array's address (which the bindings know) in the struct. The layout is fixed by the
MuJoCo build (pinned to one minor version in pyproject.toml) and every lookup is checked to
find its pointer exactly once; ``None`` is returned otherwise, and callers keep the slower
Python route.

Under ``MJTRACK_NO_JIT=1`` the same names are ctypes functions, callable from plain Python.
"""

from __future__ import annotations

import ctypes
import threading
from contextlib import contextmanager
from pathlib import Path

import mujoco
import numpy as np

from ..support._jit import JIT

_candidates = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*")) or \
    sorted(Path(mujoco.__file__).parent.glob("libmujoco*.dylib"))
LIBRARY = str(_candidates[0]) if _candidates else None
LIB = ctypes.CDLL(LIBRARY) if LIBRARY else None
#: True when compiled code can call libmujoco (the wheel ships it beside the bindings).
AVAILABLE = LIB is not None

if AVAILABLE:  # callable from Python, at any JIT setting
    mj_step_ctypes, mj_factorM_ctypes = LIB.mj_step, LIB.mj_factorM
    for _f in (mj_step_ctypes, mj_factorM_ctypes):
        _f.argtypes, _f.restype = (ctypes.c_void_p, ctypes.c_void_p), None

if JIT and AVAILABLE:
    import llvmlite.binding as _llvm
    from llvmlite import ir as _ir
    from numba import types as _types
    from numba.extending import intrinsic as _intrinsic

    _llvm.load_library_permanently(LIBRARY)
    _MD = _types.void(_types.intp, _types.intp)
    mj_step = _types.ExternalFunction("mj_step", _MD)
    mj_factorM = _types.ExternalFunction("mj_factorM", _MD)

    @_intrinsic
    def load_address(typingctx, addr):
        """The pointer stored at ``addr``, as an integer (C: ``*(void **) addr``)."""
        def codegen(context, builder, sig, args):
            return builder.load(builder.inttoptr(args[0], _ir.IntType(64).as_pointer()))
        return _types.intp(_types.intp), codegen

    @_intrinsic
    def float_pointer(typingctx, addr):
        """``addr`` as a ``double *``, for ``numba.carray``."""
        def codegen(context, builder, sig, args):
            return builder.inttoptr(args[0], context.get_value_type(_types.CPointer(_types.float64)))
        return _types.CPointer(_types.float64)(_types.intp), codegen
elif AVAILABLE:
    mj_step, mj_factorM = mj_step_ctypes, mj_factorM_ctypes
    load_address = float_pointer = None
else:  # pragma: no cover - every supported wheel ships the library
    mj_step = mj_factorM = load_address = float_pointer = None

#: How far into mjData the pointer fields are looked for (MuJoCo 3-4 keep them within the first ~330 kB).
_SEARCH_BYTES = 1 << 21
_CHUNK = 4096  # entries read at a time, so the search never runs far past the last field it needs
_OFFSETS: dict[tuple[str, ...], tuple[int, ...] | None] = {}


def _neighbours(name: str) -> tuple[str | None, str | None]:
    """The mjData fields declared just before and after ``name`` (MuJoCo's own introspection tables)."""
    try:
        from mujoco.introspect import structs
    except ImportError:  # pragma: no cover - the pinned wheel ships them
        return None, None
    fields = [f.name for f in structs.STRUCTS["mjData"].fields]
    if name not in fields:
        return None, None
    i = fields.index(name)
    return (fields[i - 1] if i > 0 else None), (fields[i + 1] if i + 1 < len(fields) else None)


def _address_of(data, name):
    value = getattr(data, name, None) if name else None
    return value.ctypes.data if isinstance(value, np.ndarray) and value.size else None


def field_offsets(data: mujoco.MjData, names: tuple[str, ...]) -> tuple[int, ...] | None:
    """Byte offsets in mjData of the pointers to the arrays ``names`` (e.g. ``("M", "qvel")``).

    A pointer can appear more than once (``qpos`` opens the arena, so ``buffer`` and ``arena``
    hold its address too); a candidate is then kept only if the pointer beside it is the
    neighbouring field's, as MuJoCo declares them. None when any field is not pinned down to
    exactly one offset (a MuJoCo whose layout this search does not cover).
    """
    if names in _OFFSETS:
        return _OFFSETS[names]
    targets = {_address_of(data, n): n for n in names}
    if None in targets or len(targets) != len(names):  # an empty array, or two sharing an address
        _OFFSETS[names] = None
        return None
    want = np.array(sorted(targets), dtype=np.uint64)
    found: dict[str, list[int]] = {n: [] for n in names}
    base = data._address
    for start in range(0, _SEARCH_BYTES // 8, _CHUNK):
        # A copy, not a view: past mjData's own struct the search reads the heap, where np.isin's temporaries
        # may be allocated; a view changed under isin and indexed past its table (IndexError, once in CI).
        block = np.frombuffer(ctypes.string_at(base + 8 * start, 8 * _CHUNK), dtype=np.uint64)
        for i in np.flatnonzero(np.isin(block, want)):
            found[targets[int(block[i])]].append(8 * (start + int(i)))
        if all(found.values()):
            break

    def pointer_at(offset):
        return ctypes.c_void_p.from_address(base + offset).value

    for name, hits in found.items():
        if len(hits) > 1:
            before, after = (_address_of(data, n) for n in _neighbours(name))
            found[name] = [o for o in hits if (after is not None and pointer_at(o + 8) == after)
                           or (before is not None and pointer_at(o - 8) == before)]
    result = tuple(found[n][0] for n in names) if all(len(v) == 1 for v in found.values()) else None
    _OFFSETS[names] = result
    return result


@contextmanager
def _callback(name: str, address: int | None):
    """libmujoco's global callback ``name`` set to the C function at ``address`` (None: none) for the
    block, then restored."""
    slot = ctypes.c_void_p.in_dll(LIB, name)
    previous = slot.value
    slot.value = address
    try:
        yield
    finally:
        slot.value = previous


def control_callback(address: int):
    """libmujoco's ``mjcb_control`` set to the C function at ``address`` for the block, then restored.

    The callback is process-global: MuJoCo's compiler runs ``mj_forward`` too, so no model may be
    compiled inside the block (see ``plants/added_mass.py``).
    """
    return _callback("mjcb_control", address)


_TIMERS_OFF = {"depth": 0, "saved": None}
_TIMERS_LOCK = threading.Lock()


@contextmanager
def stage_timers_off():
    """MuJoCo's stage timers (``mjcb_time``) off for the block, then back as they were.

    The mujoco bindings install a clock in ``mjcb_time`` at import, and ``mj_step`` reads it at the
    start and end of every stage: with RK4's four evaluations that is a clock read every microsecond
    or so, a third of a hovercraft step on these machines (docs/speed.md). Nothing here reads
    ``mjData.timer``, and the timer feeds no physics. Nested or concurrent blocks share one switch:
    the first in turns it off, the last out restores it.
    """
    if LIB is None:
        yield
        return
    slot = ctypes.c_void_p.in_dll(LIB, "mjcb_time")
    with _TIMERS_LOCK:
        if _TIMERS_OFF["depth"] == 0:
            _TIMERS_OFF["saved"] = slot.value
            slot.value = None
        _TIMERS_OFF["depth"] += 1
    try:
        yield
    finally:
        with _TIMERS_LOCK:
            _TIMERS_OFF["depth"] -= 1
            if _TIMERS_OFF["depth"] == 0:
                slot.value = _TIMERS_OFF["saved"]
