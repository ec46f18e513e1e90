"""One compiled control step for the runner: read the state, evaluate the law, command the actuators.

Everything a step does between two ``mj_step`` calls runs here, in one
compiled call that writes the actuator commands straight into the plant's
buffer. The law itself stays in ``control/kernel.py``; this module only
composes the layers (plant layout -> law -> actuator map), as the runner does.
"""

from __future__ import annotations


from ._jit import njit
from .control import kernel
from .linalg import mv
from .plants.base import planar_read, spatial_read


@njit
def control_step(C, I, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max):
    """u and the law's info at (qpos, qvel); the commands go into ``ctrl_out``, |u| into ``u_max``.

    With ``clip``, commands are held to [lo, hi] and u is recomputed from them, so the
    logged u is what the actuators deliver.
    """
    if layout == 0:
        p, R, v, w = planar_read(qpos, qvel)
    elif layout == 1:
        p, R, v, w = spatial_read(qpos, qvel)
    else:
        raise ValueError("unknown layout")
    u, info = kernel.law(C, I, ref, p, R, v, w)
    ctrl = mv(Ainv, u)
    if clip:
        for i in range(ctrl.shape[0]):
            ctrl[i] = min(max(ctrl[i], lo[i]), hi[i])
        u = mv(A, ctrl)
    ctrl_out[:] = ctrl
    for i in range(u.shape[0]):
        u_max[i] = max(u_max[i], abs(u[i]))
    return u, info
