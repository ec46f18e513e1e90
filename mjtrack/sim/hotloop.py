"""One compiled control step for the runner: read the state, evaluate the law, command the actuators.

Everything a step does between two ``mj_step`` calls runs here, in one
compiled call that writes the actuator commands straight into the plant's
buffer. The law itself stays in ``control/kernel.py``; this module only
composes the layers (plant layout -> law -> actuator map), as the runner does.
Like the kernel it is a template, specialised per vehicle (``mjtrack.support.specialise``):
the loop (``mjtrack.sim.loop``) inlines ``control_step_into``, which writes u and the law's info into
the run's own arrays, and the continuous-time plant (``plants/flow.py``) ``control_step_of``, which
returns new ones; ``specialise.control_step(vehicle)`` gives the same step to Python.

Under saturation the applied u1 differs from alpha_1, and alpha-dot must be
taken along the flow the vehicle actually follows, driven by the applied u1.
That u1 depends on u2 through the actuator mixer, and u2 on alpha-dot: an
algebraic loop. It is resolved as a fixed point of the clip map,
u1 <- [A clip(A^-1 u(u1))]_1, started from alpha_1; it settles in a few
iterations (paper-notes N8). Unsaturated, the first evaluation is already the
fixed point and nothing is iterated.
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from ..control.kernel import law_into, outputs, unpack  # mjtrack: specialise
from ..support.linalg import clamp, mv_to
from ..plants.base import planar_read_to, spatial_read_to
from ..support.scratch import buffer, matrix

#: Fixed-point iterations of the saturated u1 at most, and the relative change that ends them.
SAT_ITERATIONS, SAT_TOL = 20, 1e-13


@njit
def _clip(ctrl, Ainv, lo, hi, u):
    """A^-1 u into ``ctrl``, held to [lo, hi]; whether any command was."""
    return clamp(mv_to(ctrl, Ainv, u), lo, hi)


@njit
def control_step(C, I, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max):
    """u and the law's info at (qpos, qvel); the commands go into ``ctrl_out``, |u| into ``u_max``.

    With ``clip``, commands are held to [lo, hi] and u is recomputed from them, so the
    logged u is what the actuators deliver; alpha-dot then follows the delivered u1.
    """
    return control_step_of(unpack(C, I), layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max)


@njit(inline=True)
def control_step_of(F, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max):
    """``control_step`` with the law's constants unpacked (``F = kernel.unpack(C, I)``)."""
    u, info = outputs(F)
    control_step_into(F, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max, u, info)
    return u, info


@njit(inline=True)  # inlined into the loop: one generation of the law's code fewer
def control_step_into(F, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max, u, info):
    """``control_step_of`` written into ``u`` and ``info``, which the caller owns: the loop's, which keep the
    law's last output between control steps, so a step allocates nothing."""
    dim = 2 if layout == 0 else 3
    nw = 1 if layout == 0 else 3
    s = buffer(np.float64)  # the state read on this call's stack: no heap, no reference counts
    p, R = s[0:dim], matrix(s, dim, dim, dim)
    v, w = s[dim + dim * dim:2 * dim + dim * dim], s[2 * dim + dim * dim:2 * dim + dim * dim + nw]
    if layout == 0:
        planar_read_to(p, R, v, w, qpos, qvel)
    elif layout == 1:
        spatial_read_to(p, R, v, w, qpos, qvel)
    else:
        raise ValueError("unknown layout")
    law_into(F, ref, p, R, v, w, np.nan, u, info)
    if not clip:
        mv_to(ctrl_out, Ainv, u)
    else:
        k = 2 * dim + dim * dim + nw
        ctrl, applied = s[k:k + ctrl_out.shape[0]], s[k + ctrl_out.shape[0]:k + ctrl_out.shape[0] + u.shape[0]]
        hit = _clip(ctrl, Ainv, lo, hi, u)
        mv_to(applied, A, ctrl)
        u1_flow = u[0]  # alpha-dot was taken along this u1
        for _ in range(SAT_ITERATIONS):
            if not hit or abs(applied[0] - u1_flow) <= SAT_TOL * max(1.0, abs(applied[0])):
                break
            u1_flow = applied[0]
            law_into(F, ref, p, R, v, w, u1_flow, u, info)
            hit = _clip(ctrl, Ainv, lo, hi, u)
            mv_to(applied, A, ctrl)
        u[:] = applied
        ctrl_out[:] = ctrl
    for i in range(u.shape[0]):
        u_max[i] = max(u_max[i], abs(u[i]))
