"""Scratch memory on a compiled function's stack frame: no heap block and no reference count.

A numba array is a heap block with an atomic reference count, and each view of it counts too:
perf gave numba's ``NRT_incref`` and ``NRT_decref`` 9.5 % of a hovercraft run's samples, most of
them on the law's work arrays and their views (docs/speed.md). An array over stack memory
(``numba.carray`` of an ``alloca``) has no meminfo, so neither it nor its views count.

``buffer`` is inlined into its caller's numba IR, so the ``alloca`` lands in the caller's entry
block: the memory lives for one call of the caller, and nothing made from it may outlive that call
(``kernel.law_of`` returns fresh arrays). Under MJTRACK_NO_JIT=1 it is ``np.empty``.
"""

from __future__ import annotations

import numpy as np

from ._jit import JIT, njit

#: Elements per buffer. The law's largest work array, a spatial vehicle with three actuated rates,
#: needs 137 (``kernel.law_of`` falls back to the heap past this).
CAPACITY = 256

if JIT:
    from numba import carray, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _alloca(typingctx, dtype):
        elem = dtype.instance_type if isinstance(dtype, types.NumberClass) else dtype.dtype
        sig = types.CPointer(elem)(dtype)

        def codegen(context, builder, signature, args):
            return cgutils.alloca_once(builder, context.get_value_type(elem), size=CAPACITY)

        return sig, codegen

    @njit(inline=True)
    def buffer(dtype):
        """CAPACITY uninitialised elements of ``dtype`` on the caller's stack frame."""
        return carray(_alloca(dtype), (CAPACITY,))
else:
    def buffer(dtype):
        """CAPACITY uninitialised elements of ``dtype`` (the interpreter's stand-in: a heap array)."""
        return np.empty(CAPACITY, dtype=dtype)
