"""mjtrack.support.scratch: stack buffers, 2-D views without numba's reshape, and arrays borrowed for one call.

Each helper trades a reference count for a rule the caller keeps; these tests pin down which arrays
still count (so a view of the heap cannot outlive its memory) and which do not (so the law's hot path
does no atomic counting).
"""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from mjtrack.support._jit import JIT, njit
from mjtrack.support.scratch import borrowed, buffer, matrix, owner

needs_jit = pytest.mark.skipif(not JIT, reason="meminfo exists only in compiled code (MJTRACK_NO_JIT=1)")


@njit
def _views(a, start, rows, cols):
    return matrix(a, start, rows, cols).copy()


@pytest.mark.parametrize("start, rows, cols", [(0, 2, 3), (3, 3, 3), (11, 1, 1), (4, 0, 3), (12, 0, 0)])
def test_matrix_is_the_reshaped_slice(start, rows, cols):
    a = np.arange(12.0) * 1.5
    assert_array_equal(_views(a, start, rows, cols), a[start:start + rows * cols].reshape((rows, cols)))


@pytest.mark.parametrize("start, rows, cols", [(11, 1, 2), (-1, 1, 1), (0, 4, 4), (0, -1, 3)])
def test_matrix_past_its_buffer_is_an_index_error(start, rows, cols):
    # matrix builds the view from a pointer, with no bounds of numpy's to fall back on.
    with pytest.raises(IndexError, match="past the end"):
        _views(np.arange(12.0), start, rows, cols)


@njit
def _owners(heap):
    stack = buffer(np.float64)
    b = borrowed(heap)
    t = borrowed((heap, 3, heap[2:]))
    return (owner(heap), owner(matrix(heap, 1, 2, 2)), owner(b), owner(b[1:]), owner(matrix(b, 0, 2, 2)),
            owner(t[0]), owner(t[2]), t[1], owner(stack), owner(matrix(stack, 4, 3, 3)))


@needs_jit
def test_borrowed_arrays_and_stack_views_count_nothing_and_heap_views_count_their_owner():
    (heap, heap_view, b, b_slice, b_view, t0, t2, three, stack, stack_view) = _owners(np.arange(8.0))
    assert heap != 0
    assert heap_view == heap  # a view of the heap keeps its memory alive, as numpy's views do
    assert b == b_slice == b_view == 0  # nothing made from a borrowed array is counted
    assert t0 == t2 == 0 and three == 3  # a tuple's arrays are borrowed, its other members unchanged
    assert stack == stack_view == 0


@njit
def _heap_view():
    return matrix(np.arange(9.0), 0, 3, 3)  # the only reference to the heap block is the view's


def test_a_view_of_a_temporary_outlives_the_temporary():
    view = _heap_view()
    np.ones((100, 9)) * 7.0  # reuse freed memory, were the block freed
    assert_array_equal(view, np.arange(9.0).reshape((3, 3)))
