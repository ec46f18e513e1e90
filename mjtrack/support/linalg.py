"""Small linear algebra for the hot path: closed-form solves and dtype-generic products.

np.linalg.solve costs microseconds per call on systems this small, mostly in
dispatch; Cramer's rule costs nanoseconds once compiled. numba's ``@`` needs
both operands of one dtype, while the law's complex step multiplies real
constants by complex states, so the products here take any mix.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .scratch import buffer, matrix


@njit
def mv_to(out, A, x):
    """out = A @ x, written in place (any dtype mix; ``out`` of the product's dtype): no allocation."""
    for i in range(A.shape[0]):
        s = 0.0
        for j in range(A.shape[1]):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit
def mtv_to(out, A, x):
    """out = A' @ x, written in place (the transpose is a view)."""
    return mv_to(out, A.T, x)


@njit
def dot(a, b):
    """a . b for real vectors of any layout, summed in order (numba's ``@`` warns on a strided view, such
    as a column of R)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit
def row_dot(A, i, x):
    """Row i of A times x, summed in order from 0.0, as ``mv_to`` sums it: a scalar, no array."""
    s = 0.0
    for j in range(A.shape[1]):
        s += A[i, j] * x[j]
    return s


@njit
def eye_times(n, c):
    """c I, n x n, in c's dtype (real or complex): one array, where ``c * np.eye(n)`` makes two."""
    return eye_times_to(np.full((n, n), c * 0.0), c)


@njit
def eye_times_to(D, c):
    """c I written into the square ``D`` (c * 0 off the diagonal, as ``eye_times``)."""
    z = c * 0.0
    for i in range(D.shape[0]):
        for j in range(D.shape[1]):
            D[i, j] = c if i == j else z
    return D


@njit
def clamp(x, lo, hi):
    """x held to the box [lo, hi] in place; whether any entry moved (an actuator at its limit)."""
    hit = False
    for i in range(x.shape[0]):
        c = min(max(x[i], lo[i]), hi[i])
        hit = hit or c != x[i]
        x[i] = c
    return hit


@njit
def mv(A, x):
    """A @ x for a matrix and a vector of any mix of real and complex dtypes."""
    return mv_to(np.full(A.shape[0], A[0, 0] * x[0] * 0.0), A, x)


@njit
def mtv(A, x):
    """A' @ x (any dtype mix); the transpose is a view, not a copy."""
    return mv(A.T, x)


@njit
def mm_to(out, A, B):
    """out = A @ B, written in place (any dtype mix)."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            s = 0.0
            for r in range(A.shape[1]):
                s += A[i, r] * B[r, j]
            out[i, j] = s
    return out


@njit
def mm(A, B):
    """A @ B (any dtype mix)."""
    return mm_to(np.full((A.shape[0], B.shape[1]), A[0, 0] * B[0, 0] * 0.0), A, B)


@njit
def det_small(A):
    """Determinant of a 1x1, 2x2 or 3x3 matrix."""
    n = A.shape[0]
    if n == 1:
        return A[0, 0]
    if n == 2:
        return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit
def solve_small(A, b):
    """x with A x = b for a square A of size 1 to 3 (Cramer's rule).

    Raises
    ------
    np.linalg.LinAlgError
        If A is exactly singular.
    """
    d = det_small(A)
    if d == 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return solve_small_to(np.full(A.shape[0], A[0, 0] * b[0] * 0.0), A, b, d)


@njit
def solve_small_to(out, A, b, d):
    """out = A^-1 b by Cramer's rule, in place, for a square A of size 1 to 3 with d = det A != 0."""
    n = A.shape[0]
    if n == 1:
        out[0] = b[0] / d
    elif n == 2:
        out[0] = (A[1, 1] * b[0] - A[0, 1] * b[1]) / d
        out[1] = (A[0, 0] * b[1] - A[1, 0] * b[0]) / d
    else:  # Cramer's rule with the cofactors written out: no copy of A per column
        out[0] = (b[0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (b[1] * A[2, 2] - A[1, 2] * b[2])
                  + A[0, 2] * (b[1] * A[2, 1] - A[1, 1] * b[2])) / d
        out[1] = (A[0, 0] * (b[1] * A[2, 2] - A[1, 2] * b[2]) - b[0] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
                  + A[0, 2] * (A[1, 0] * b[2] - b[1] * A[2, 0])) / d
        out[2] = (A[0, 0] * (A[1, 1] * b[2] - b[1] * A[2, 1]) - A[0, 1] * (A[1, 0] * b[2] - b[1] * A[2, 0])
                  + b[0] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])) / d
    return out


@njit
def sym_eigmin(S):
    """The smallest eigenvalue of a real symmetric matrix, in closed form for sizes 1 to 3.

    LAPACK's eigvalsh costs microseconds per call on matrices this small (the law takes it twice
    per step); the closed forms cost nanoseconds. Size 3 is the trigonometric solution of the
    characteristic cubic (Smith, CACM 4(4), 1961), exact for a diagonal S; larger sizes call LAPACK.
    """
    n = S.shape[0]
    if n == 1:
        return S[0, 0]
    if n == 2:
        mean, half = 0.5 * (S[0, 0] + S[1, 1]), 0.5 * (S[0, 0] - S[1, 1])
        return mean - np.sqrt(half * half + S[0, 1] * S[0, 1])
    if n != 3:
        return np.linalg.eigvalsh(S).min()
    off = S[0, 1] ** 2 + S[0, 2] ** 2 + S[1, 2] ** 2
    if off == 0.0:
        return min(S[0, 0], S[1, 1], S[2, 2])
    q = (S[0, 0] + S[1, 1] + S[2, 2]) / 3.0
    a, b, c = S[0, 0] - q, S[1, 1] - q, S[2, 2] - q
    p = np.sqrt((a * a + b * b + c * c + 2.0 * off) / 6.0)
    # det((S - q I) / p) / 2, the cosine of three times the eigenvalues' angle
    r = (a * (b * c - S[1, 2] ** 2) - S[0, 1] * (S[0, 1] * c - S[1, 2] * S[0, 2])
         + S[0, 2] * (S[0, 1] * S[1, 2] - b * S[0, 2])) / (2.0 * p ** 3)
    r = min(1.0, max(-1.0, r))
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)


#: The backward error allowed for forming B B' and factorising it, relative to its trace (which bounds its
#: norm): 64 machine epsilons, above the n m eps and the Cholesky's few n eps for n <= 3, m <= 4.
GRAM_SLACK = 64 * 2.220446049250313e-16


@njit
def surely_full_rank(b, n, m, tol):
    """Whether the n x m matrix B stored row-major in ``b`` (n <= m, n <= 3) certainly has
    sigma_min(B) > tol max(sigma_max(B), 1), the SVD test of ``AguiarHespanha.check_rank``.

    sigma_min^2 is the smallest eigenvalue of G = B B', and sigma_max^2 <= trace G. So the test holds
    if G - c I is positive definite for c = tol^2 max(trace G, 1): a Cholesky factorisation, which is
    backward stable, succeeds on it less ``GRAM_SLACK`` trace G more, the rounding of G and of the
    factorisation (Higham, Accuracy and Stability, Thm 10.7). False where that cannot be certified
    (near the tolerance, or a non-finite B): the SVD decides. No heap: the loop calls it.
    """
    s = buffer(np.float64)
    G = matrix(s, 0, n, n)
    trace = 0.0
    for i in range(n):
        for j in range(i + 1):
            acc = 0.0
            for k in range(m):
                acc += b[i * m + k] * b[j * m + k]
            G[i, j] = acc
        trace += G[i, i]
    if not np.isfinite(trace):
        return False
    c = tol * tol * max(trace, 1.0) + GRAM_SLACK * trace
    for j in range(n):  # Cholesky of G - c I in G's lower triangle
        d = G[j, j] - c
        for k in range(j):
            d -= G[j, k] * G[j, k]
        if not d > 0.0:
            return False
        G[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            acc = G[i, j]
            for k in range(j):
                acc -= G[i, k] * G[j, k]
            G[i, j] = acc / G[j, j]
    return True
