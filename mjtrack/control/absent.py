"""Stand-ins for the controllers a compiled loop leaves out (``mjtrack.support.specialise``'s ``without``).

numba compiles every function a function can reach, so the loop that runs the paper's law would
also compile the shipped baselines, and the baselines' loop the law. Each variant binds the
other's imports to these names instead. Their types are the real ones' (numba has to type the
branches that call them), but the runner never takes those branches in that variant; if it did,
each raises at once rather than return numbers.
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit


@njit
def unpack(C, I):
    """Stands in for ``kernel.unpack``: there are no law's constants to unpack."""
    return 0


@njit
def law_of(F, ref, p, R, v, w, u1_flow):
    """Stands in for ``kernel.law_of``."""
    if F == 0:
        raise RuntimeError("this compiled loop was built without the paper's law")
    return np.full(0, np.nan), np.full(0, np.nan)


@njit
def control_step_into(F, layout, A, Ainv, lo, hi, clip, ref, qpos, qvel, ctrl_out, u_max, u, info):
    """Stands in for ``hotloop.control_step_into``."""
    law_of(F, ref, qpos, A, qvel, qvel, np.nan)


@njit
def step(kind, P, X, t, ref, p, R, v, w):
    """Stands in for ``compiled.step``."""
    if kind >= 0:
        raise RuntimeError("this compiled loop was built without the baselines")
    return np.full(0, np.nan)
