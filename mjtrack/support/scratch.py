"""Scratch memory on a compiled function's stack frame: no heap block and no reference count.

A numba array is a heap block with an atomic reference count, and each view of it counts too:
perf gave numba's ``NRT_incref`` and ``NRT_decref`` 9.5 % of a hovercraft run's samples, most of
them on the law's work arrays and their views (docs/speed.md). An array over stack memory
(``numba.carray`` of an ``alloca``) has no meminfo, so neither it nor its views count.

``buffer`` is inlined into its caller's numba IR, so the ``alloca`` lands in the caller's entry
block: the memory lives for one call of the caller, and nothing made from it may outlive that call
(``kernel.law_of`` returns fresh arrays). Under MJTRACK_NO_JIT=1 it is ``np.empty``.

Arrays the caller owns count too, at every pass to an inlined helper and every slice: after the
work arrays moved here, perf still gave ``NRT_incref`` and ``NRT_decref`` 27 % of the law's own
samples, on its constants and its arguments. ``borrowed`` gives a view of such an array without its
meminfo, for the length of a call whose caller holds the original; ``matrix`` is a 2-D view of a 1-D
buffer without numba's reshape, which calls a C helper (7 % of the law's samples) at every view.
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
    from numba.core.imputils import impl_ret_borrowed
    from numba.extending import intrinsic
    from numba.np.arrayobj import populate_array

    @intrinsic
    def _alloca(typingctx, dtype):
        elem = dtype.instance_type if isinstance(dtype, types.NumberClass) else dtype.dtype
        sig = types.CPointer(elem)(dtype)

        def codegen(context, builder, signature, args):
            return cgutils.alloca_once(builder, context.get_value_type(elem), size=CAPACITY)

        return sig, codegen

    @intrinsic
    def _view2(typingctx, buf, start, rows, cols):
        """A (rows, cols) C-contiguous view of a contiguous 1-D array from element ``start``, sharing its
        meminfo as numpy's views do (none for a ``buffer``)."""
        if not (isinstance(buf, types.Array) and buf.ndim == 1 and buf.layout == "C"):
            return None
        ret = types.Array(buf.dtype, 2, "C")
        sig = ret(buf, types.intp, types.intp, types.intp)

        def codegen(context, builder, signature, args):
            src = context.make_array(buf)(context, builder, args[0])
            out = context.make_array(ret)(context, builder)
            size = src.itemsize
            populate_array(out, data=builder.gep(src.data, [args[1]]),
                           shape=cgutils.pack_array(builder, [args[2], args[3]]),
                           strides=cgutils.pack_array(builder, [builder.mul(args[3], size), size]),
                           itemsize=size, meminfo=src.meminfo)
            return impl_ret_borrowed(context, builder, ret, out._getvalue())

        return sig, codegen

    def _unowned(context, builder, typ, value):
        if isinstance(typ, types.Array):
            ary = context.make_array(typ)(context, builder, value)
            ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
            return ary._getvalue()
        if isinstance(typ, types.BaseTuple):
            for i, t in enumerate(typ):
                value = builder.insert_value(value, _unowned(context, builder, t, builder.extract_value(value, i)), i)
        return value

    @intrinsic
    def borrowed(typingctx, x):
        """``x`` with every array in it (``x`` itself, or a tuple's members) without its meminfo: the same
        data, shape and strides, and no reference count. Anything else in ``x`` is unchanged.

        Valid while the arrays it borrows from live, so only for arrays the caller holds for the whole
        call (a compiled function's arguments), and never returned from that call.
        """
        return x(x), lambda context, builder, signature, args: _unowned(context, builder, x, args[0])

    @intrinsic
    def owner(typingctx, arr):
        """The address of ``arr``'s meminfo, its reference-counted owner: 0 for an array that counts nothing."""
        if not isinstance(arr, types.Array):
            return None

        def codegen(context, builder, signature, args):
            ary = context.make_array(arr)(context, builder, args[0])
            return builder.ptrtoint(ary.meminfo, context.get_value_type(types.intp))

        return types.intp(arr), codegen

    @njit(inline=True)
    def buffer(dtype):
        """CAPACITY uninitialised elements of ``dtype`` on the caller's stack frame."""
        return carray(_alloca(dtype), (CAPACITY,))

    @njit(inline=True)
    def matrix(buf, start, rows, cols):
        """``buf[start:start + rows * cols].reshape((rows, cols))`` for a contiguous 1-D ``buf``,
        without numba's reshape."""
        if start < 0 or rows < 0 or cols < 0 or start + rows * cols > buf.shape[0]:
            raise IndexError("matrix past the end of its buffer")
        return _view2(buf, start, rows, cols)
else:
    def buffer(dtype):
        """CAPACITY uninitialised elements of ``dtype`` (the interpreter's stand-in: a heap array)."""
        return np.empty(CAPACITY, dtype=dtype)

    def borrowed(x):
        """The interpreter's stand-in: ``x`` itself."""
        return x

    def owner(arr):
        """The interpreter's stand-in: 0, as nothing is reference-counted by numba here."""
        return 0

    def matrix(buf, start, rows, cols):
        """The interpreter's stand-in: a reshaped slice."""
        if start < 0 or rows < 0 or cols < 0 or start + rows * cols > buf.shape[0]:
            raise IndexError("matrix past the end of its buffer")
        return buf[start:start + rows * cols].reshape((rows, cols))
