"""The class's equations of motion (2a)-(2b), compiled: a template specialised per vehicle.

    M v'  = -S(w) M v + f_v1(v, R) + f_v2(v, R) w + g1 u1            (2a)
    J w'  = -S(v) M v - S(w) J w + f_w(v, w, R) + G2 u2               (2b, the Munk term as N3 reads it)

The vehicle's forces come from ``mjtrack.vehicles.slot``; ``mjtrack.specialise`` binds them to one
vehicle's module. Python callers use ``mjtrack.vehicles.dynamics``.
"""

from __future__ import annotations

from .._jit import njit
from ..geometry import moment_cross, omega_cross
from ..linalg import mv
from .slot import forces_v, forces_w  # mjtrack: specialise


@njit
def torque_drift(prm, M, J, v, w, R):
    """-S(v) M v - S(w) J w + f_w: the right side of (2b) without G2 u2 (N3)."""
    return -moment_cross(v, mv(M, v)) - moment_cross(w, mv(J, w)) + forces_w(prm, v, w, R)


@njit
def v_dot(prm, M, Minv, g1, v, w, R, u1):
    """dv/dt from (2a)."""
    fv1, fv2 = forces_v(prm, v, R)
    return v_dot_with(M, Minv, g1, v, w, fv1, fv2, u1)


@njit
def v_dot_with(M, Minv, g1, v, w, fv1, fv2, u1):
    """dv/dt from (2a) with the forces f_v1, f_v2 at (v, R) already evaluated (the law has them)."""
    return mv(Minv, -omega_cross(w, mv(M, v)) + fv1 + mv(fv2, w) + g1 * u1)
