"""The closed loop in continuous time, compiled whole (a template): the law's control step, then (1)-(2).

``closed_loop_dot`` is ``ContinuousPlant``'s (``mjtrack.sim.continuous``) whole right side in one compiled call:
``mjtrack.sim.hotloop``'s control step (its clip and fixed point included) on the state, then
``mjtrack.plants.flow``'s vector field. Its copy binds the law's imports to the controller's nominal vehicle
and the field's to the plant's true one (``specialise.closed_loop``), which may have other forces.
"""

from __future__ import annotations

import numpy as np

from ..control.kernel import unpack  # mjtrack: specialise
from ..plants.flow import qvel_of, state_dot  # mjtrack: specialise
from ..support._jit import njit
from ..support.scratch import borrowed, matrix
from ..vehicles.block import vehicle_block, vehicle_of
from .hotloop import control_step_of  # mjtrack: specialise


#: ``closed_loop_dot``'s integer constants (``Ki``), in order: the layout, len(qpos), the inputs u2 (G2's
#: columns), the actuators, whether commands are clipped, and whether a current flows.
INT_CONSTANTS = ("layout", "nq", "nu2", "nact", "clip", "has_current")
#: ``Ki``'s entries by index, as named in ``INT_CONSTANTS`` (tests/test_loop.py holds each to its name's index).
LAYOUT, NQ, NU2, NACT, CLIP, HAS_CURRENT = range(len(INT_CONSTANTS))


def closed_loop_constants(vehicle, layout: int, nq: int, current, has_current: bool, A, Ainv, lo, hi,
                          clip: bool) -> tuple[np.ndarray, np.ndarray]:
    """(K, Ki): ``closed_loop_dot``'s constants, the true ``vehicle``'s block (``vehicles.block``) then G2,
    M_RB, the current and the actuator map, as one float and one int array (numba's dispatch costs per
    argument, at every one of LSODA's evaluations)."""
    values = dict(layout=layout, nq=nq, nu2=vehicle.G2.shape[1], nact=A.shape[1], clip=clip, has_current=has_current)
    Ki = np.array([int(values[k]) for k in INT_CONSTANTS], dtype=np.int64)
    K = np.concatenate([vehicle_block(vehicle), *(np.ravel(np.asarray(a, dtype=float)) for a in
                                                  (vehicle.G2, vehicle.rigid_mass, current, A, Ainv, lo, hi))])
    return K, Ki


@njit
def closed_loop_dot(C, I, K, Ki, ref, y, ctrl, u_max):
    """dy/dt of (1)-(2) closed through the law at y, with p_d and its derivatives ``ref``: ``hotloop``'s
    control step (its clip and fixed point included) on the state y holds, then ``state_dot``; the commands go
    into ``ctrl`` and |u| into ``u_max``, as the control step's do. One compiled call per evaluation."""
    C, I, K, Ki, ref, y, ctrl, u_max = borrowed((C, I, K, Ki, ref, y, ctrl, u_max))
    layout, nq, nu2, nact = Ki[LAYOUT], Ki[NQ], Ki[NU2], Ki[NACT]
    prm, M, Minv, g1, J, Jinv, k = vehicle_of(K)
    n, nw, nin = M.shape[0], J.shape[0], 1 + nu2
    G2 = matrix(K, k, nw, nu2)
    k += nw * nu2
    Mrb = matrix(K, k, n, n)
    k += n * n
    current = K[k:k + n]
    k += n
    A, Ainv = matrix(K, k, nin, nact), matrix(K, k + nin * nact, nact, nin)
    k += 2 * nin * nact
    lo, hi = K[k:k + nact], K[k + nact:k + 2 * nact]
    u, _ = control_step_of(unpack(C, I), layout, A, Ainv, lo, hi, Ki[CLIP] != 0, ref, y[:nq], qvel_of(layout, nq, y),
                           ctrl, u_max)
    return state_dot(layout, nq, prm, M, Minv, g1, J, Jinv, G2, Mrb, current, Ki[HAS_CURRENT] != 0, y, u)
