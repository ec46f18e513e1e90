"""The closed loop compiled whole: control, zero-order hold, ``mj_step``, logging and the stop checks.

``advance`` runs physics steps k_begin .. k_end - 1 of a run without returning to Python:
at each step it reads the state, evaluates the law every ``control_every`` steps (through
the sensor noise and into the delay line, if any), folds the step into Theorem 1's verdict
(``mjtrack.verdict.theorem1``: the true ||e|| at every step, the true V3 at every control step),
checks for divergence, logs a row every ``log_every`` steps, and calls MuJoCo's ``mj_step``
through libmujoco (``plants/engine.py``). Python (``mjtrack.sim.runner``) sets the run up, wakes
between segments of a few thousand steps for the progress bar, signals and the wall-time
limit, and turns the final state into a ``Result``.

It returns early in four cases, each with the step in ``si[K]``: the run ended (``DONE``,
its last row written), B of (3) looks singular by its cheap test and needs the SVD in
``AguiarHespanha.check_rank`` (``RANK_CHECK``; call again with ``resume=1`` to finish that
step), a controller other than the law is due (``CONTROL``: Python evaluates it, writes
``cmd`` and ``u``, and calls again with ``resume=1``; ``mjtrack.control.protocol``), or there
is no engine to step (``STEP``: a Python plant, e.g. the ODE, steps and calls again at k + 1).

The run's state lives in three arrays the caller owns (``s``, ``si``, and the
verdict's), so a run resumes exactly where a segment stopped. Under ``MJTRACK_NO_JIT=1``
this same function runs as plain Python, ``mj_step`` being a ctypes call. The module is a
template (``mjtrack.support.specialise``), bound to one vehicle's law.
"""

from __future__ import annotations

import math

from ..support._jit import njit
from ..control.compiled import step as builtin_step  # mjtrack: specialise
from ..control.kernel import law_of, unpack  # mjtrack: specialise
from ..plants.disturbance import delay_push, delay_release, noisy
from .hotloop import control_step_into  # mjtrack: specialise
from ..support.linalg import clamp, mtv, mv, surely_full_rank
from ..support.logformat import ROW
from .loopdata import FLOAT_SETTINGS, FLOAT_STATE, INT_SETTINGS, INT_STATE
from ..plants.base import planar_read, spatial_read
from ..plants.engine import mj_step
from ..support.scratch import borrowed
from ..verdict.theorem1 import decay_update, error_update

#: Integer settings (``cfg``), by index: ``loopdata.INT_SETTINGS`` names them, and ``loopdata.settings``
#: fills them by name. These constants, here and below, spell their declaration's names out for the reader;
#: tests/test_loop.py holds each to its name's index there.
HAS_LAW, LAYOUT, CLIP, CONTROL_EVERY, LOG_EVERY, FRAME_EVERY, N_STEPS, ERROR_AT, HEALTH_AT, RANK_AT, V3_AT, \
    NOISE, DELAY_STEPS, MOCAP, DIM, ENGINE, EXTERNAL, DAMPING_AT, BUILTIN, B_AT, B_COLS = range(len(INT_SETTINGS))
#: Float settings (``cfgf``), by index (``loopdata.FLOAT_SETTINGS``).
DT, MAX_POSITION_ERROR, RANK_TOL, BLOWUP_FACTOR, MARKER_Z = range(len(FLOAT_SETTINGS))
#: Integer run state (``si``), by index (``loopdata.INT_STATE``).
K, STATUS, ROWS, FRAMES = range(len(INT_STATE))
N_SI = len(INT_STATE)
#: Float run state (``s``), by index (``loopdata.FLOAT_STATE``); the blow-up's entries are NaN until it happens.
MAX_ERR, ERR, V3_0, V3_PEAK, RANK0, BLOW_T, BLOW_V3, BLOW_RANK, BLOW_SAT = range(len(FLOAT_STATE))
N_S = len(FLOAT_STATE)
#: How many of log.csv's blocks (``logformat.ROW``) lie between the commands and qpos: the law's terms (V3,
#: V3_dot, sigma_min_B), which ``log_row`` leaves to the runner, which fills them by name.
LAW_TERMS = [b for b, _ in ROW].index("qpos") - [b for b, _ in ROW].index("ctrl") - 1
#: Statuses: running (OK), or why the run stopped (FAILED: a controller of the protocol failed; Python sets it).
OK, WARNED, NONFINITE, TOO_FAR, SINGULAR, TIMEOUT, FAILED = range(7)
#: What ``advance`` returned for.
DONE, SEGMENT, RANK_CHECK, STEP, CONTROL = range(5)


@njit
def read(layout, qpos, qvel):
    """(p, R, v, w) from the layout's (qpos, qvel): 0 planar, 1 a free joint."""
    if layout == 0:
        return planar_read(qpos, qvel)
    return spatial_read(qpos, qvel)


@njit
def _distance(p, q):
    s = 0.0
    for i in range(p.shape[0]):
        s += (p[i] - q[i]) ** 2
    return math.sqrt(s)


@njit
def command(A, Ainv, lo, hi, clip, wanted, cmd, u, u_max):
    """The actuator commands A^-1 u for the inputs ``wanted`` (clipped to [lo, hi] with ``clip``) into
    ``cmd``, the inputs they deliver into ``u``, and |u| into ``u_max``: the protocol's step, as
    ``mjtrack.sim.runner`` does it for a controller Python evaluates."""
    ctrl = mv(Ainv, wanted)
    if clip:
        clamp(ctrl, lo, hi)
    cmd[:] = ctrl
    u[:] = mv(A, ctrl)
    for i in range(u.shape[0]):
        u_max[i] = max(u_max[i], abs(u[i]))


@njit
def log_row(row, layout, dim, t, qpos, qvel, ref, u, ctrl):
    """One row of log.csv, ``logformat.ROW``'s blocks in order, but for the law's terms (V3, V3_dot, sigma_min_B),
    left as they are."""
    p, R, v, w = read(layout, qpos, qvel)
    row[0] = t
    j = 1
    row[j:j + dim] = p
    j += dim
    if layout == 0:
        row[j] = qpos[2]
        j += 1
    else:  # (roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll), as geometry.rot_to_euler
        row[j] = math.atan2(R[2, 1], R[2, 2])
        row[j + 1] = -math.asin(min(max(R[2, 0], -1.0), 1.0))
        row[j + 2] = math.atan2(R[1, 0], R[0, 0])
        j += 3
    row[j:j + dim] = ref[0]
    j += dim
    row[j:j + dim] = ref[1]
    j += dim
    row[j:j + dim] = mtv(R, p - ref[0])  # e
    j += dim
    row[j:j + dim] = v
    j += dim
    row[j:j + w.shape[0]] = w
    j += w.shape[0]
    row[j:j + u.shape[0]] = u
    j += u.shape[0]
    row[j:j + ctrl.shape[0]] = ctrl
    j += ctrl.shape[0] + LAW_TERMS
    row[j:j + qpos.shape[0]] = qpos


@njit
def advance(k_begin, k_end, resume, table, chunk_at, z, z_base, st):
    """Run steps k_begin .. k_end - 1 (see the module's notes); returns DONE, SEGMENT, RANK_CHECK or STEP.

    ``st`` is the run's ``loopdata.LoopState``: its settings and every array it keeps across segments.

    ``table[k - chunk_at]`` is p_d and its three derivatives at step k; ``z[k // control_every - z_base]``
    the noise draws of the control step k; ``warnings`` MuJoCo's warning counters (mjData.warning.number).
    ``ctrl`` is what the actuators hold, ``cmd`` what the law writes (the same array without a delay);
    ``u`` and ``info`` keep the law's last output between control steps. ``cfg[BUILTIN]``, when not 0,
    names a shipped baseline (``mjtrack.control.compiled.KINDS``) evaluated here, with its constants
    ``P`` and its state ``X``.
    """
    # The caller holds st, table and z for this call: views of their arrays without reference counts, each
    # of which would be counted atomically at every use in every step (mjtrack.support.scratch).
    st, table, z = borrowed((st, table, z))
    cfg, cfgf, C, I, A, Ainv, lo, hi = st.cfg, st.cfgf, st.C, st.I, st.A, st.Ainv, st.lo, st.hi
    qpos, qvel, ctrl, cmd, u, info, u_max = st.qpos, st.qvel, st.ctrl, st.cmd, st.u, st.info, st.u_max
    m, d, warnings, sig, due, cmds, ring = st.m, st.d, st.warnings, st.sig, st.due, st.cmds, st.ring
    rows, info_rows, frames, mocap_pos, s, si, verdict = st.rows, st.info_rows, st.frames, st.mocap_pos, st.s, st.si, \
        st.verdict
    P, X = st.P, st.X
    has_law, layout, clip, ce, le = cfg[HAS_LAW] != 0, cfg[LAYOUT], cfg[CLIP] != 0, cfg[CONTROL_EVERY], cfg[LOG_EVERY]
    fe, n_steps, dim, delay = cfg[FRAME_EVERY], cfg[N_STEPS], cfg[DIM], cfg[DELAY_STEPS]
    error_at, health_at, rank_at, v3_at = cfg[ERROR_AT], cfg[HEALTH_AT], cfg[RANK_AT], cfg[V3_AT]
    damping_at = cfg[DAMPING_AT]
    dt, emax = cfgf[DT], cfgf[MAX_POSITION_ERROR]
    F = unpack(C, I)
    for k in range(k_begin, k_end):
        t = k * dt
        ref = table[k - chunk_at]
        err, health = 0.0, 0.0
        if warnings.sum() > 0:  # MuJoCo warned in the step to t: it may have reset the state
            si[STATUS] = WARNED
            p, R, v, w = read(layout, qpos, qvel)
            err = _distance(p, ref[0])
        elif has_law and k % ce == 0:
            if not (resume != 0 and k == k_begin):
                if cfg[NOISE] != 0:
                    qpos_m, qvel_m = noisy(qpos, qvel, dim, sig, z[k // ce - z_base])
                else:
                    qpos_m, qvel_m = qpos, qvel
                control_step_into(F, layout, A, Ainv, lo, hi, clip, ref, qpos_m, qvel_m, cmd, u_max, u, info)
                if delay > 0:
                    delay_push(due, cmds, ring, k + delay, cmd)
                v3 = info[v3_at]
                if cfg[NOISE] != 0:  # the theorem is about the true state: V3 and the damping there
                    p, R, v, w = read(layout, qpos, qvel)
                    _, info_true = law_of(F, ref, p, R, v, w, math.nan)
                    decay_update(verdict, t, info_true[v3_at], info_true[damping_at])
                else:
                    decay_update(verdict, t, v3, info[damping_at])
                if k == 0:
                    s[V3_0] = v3
                    s[V3_PEAK] = v3
                    s[RANK0] = info[rank_at]
                elif v3 > s[V3_PEAK]:
                    s[V3_PEAK] = v3
                    if math.isnan(s[BLOW_T]) and v3 > cfgf[BLOWUP_FACTOR] * max(s[V3_0], 1e-12):
                        saturated = False
                        if clip:
                            for i in range(cmd.shape[0]):
                                saturated = saturated or cmd[i] <= lo[i] or cmd[i] >= hi[i]
                        s[BLOW_T] = t
                        s[BLOW_V3] = v3
                        s[BLOW_RANK] = info[rank_at] / s[RANK0] if s[RANK0] > 0 else math.nan
                        s[BLOW_SAT] = 1.0 if saturated else 0.0
                # Cheap tests first (|det B| against B's scale, then sigma_min(B) from B B'); the SVD, in
                # Python, decides where neither certifies B (the quadrotor's |det B| is 8.5e-10 at full rank).
                if not info[rank_at] > cfgf[RANK_TOL] and \
                        not surely_full_rank(info[cfg[B_AT]:], dim, cfg[B_COLS], cfgf[RANK_TOL]):
                    si[K] = k
                    return RANK_CHECK
            health = info[health_at]
            if cfg[NOISE] != 0:  # info's error is the measured one
                p, R, v, w = read(layout, qpos, qvel)
                err = _distance(p, ref[0])
            else:
                err = info[error_at]
        elif cfg[BUILTIN] != 0 and k % ce == 0:  # a shipped baseline, compiled: as the protocol's CONTROL, inline
            if cfg[NOISE] != 0:
                qpos_m, qvel_m = noisy(qpos, qvel, dim, sig, z[k // ce - z_base])
            else:
                qpos_m, qvel_m = qpos, qvel
            p, R, v, w = read(layout, qpos_m, qvel_m)
            # a copy of p_d's row: a user's step that writes ref must not move the target the error is read from
            wanted = builtin_step(cfg[BUILTIN], P, X, t, ref.copy(), p, R, v, w)
            if wanted.shape[0] != u.shape[0]:  # a user's step: the run ends here, as for the protocol's checks
                si[STATUS] = FAILED
                wanted = u.copy()
            else:
                command(A, Ainv, lo, hi, clip, wanted, cmd, u, u_max)
            if delay > 0:
                delay_push(due, cmds, ring, k + delay, cmd)
            p, R, v, w = read(layout, qpos, qvel)
            err = _distance(p, ref[0])
            health = err + v.sum() + w.sum() + u.sum() + wanted.sum()  # a NaN the clip would hide, too
        elif cfg[EXTERNAL] != 0 and k % ce == 0:
            if not (resume != 0 and k == k_begin):
                si[K] = k
                return CONTROL
            if delay > 0:
                delay_push(due, cmds, ring, k + delay, cmd)
            p, R, v, w = read(layout, qpos, qvel)
            err = _distance(p, ref[0])
            health = err + v.sum() + w.sum() + u.sum()
        else:
            p, R, v, w = read(layout, qpos, qvel)
            err = _distance(p, ref[0])
            health = err + v.sum() + w.sum()
        if si[STATUS] == OK:
            if not math.isfinite(health):
                si[STATUS] = NONFINITE
                err = math.inf
            elif err > emax:
                si[STATUS] = TOO_FAR
        s[ERR] = err
        if has_law and si[STATUS] != WARNED and math.isfinite(err):  # Theorem 1's error bound, every step
            error_update(verdict, t, err)
        if delay > 0:  # before logging: a row shows the commands held over [t_k, t_k+1)
            delay_release(due, cmds, ring, k, ctrl)
        if si[STATUS] != WARNED and err > s[MAX_ERR]:  # the state MuJoCo reset to is not the vehicle's (pass 15)
            s[MAX_ERR] = err
        final = k == n_steps or si[STATUS] != OK
        if fe > 0 and k % fe == 0:
            f = frames[si[FRAMES]]  # logformat.FRAME's blocks; tests/test_logformat.py holds the two to each other
            f[0] = t
            f[1:1 + dim] = ref[0]
            f[1 + dim] = err
            f[2 + dim:] = qpos
            si[FRAMES] += 1
        if k % le == 0 or final:
            n = si[ROWS]
            log_row(rows[n], layout, dim, t, qpos, qvel, ref, u, ctrl)
            if has_law:
                info_rows[n, :] = info
            si[ROWS] = n + 1
            mocap = cfg[MOCAP]
            if mocap >= 0:  # the scene's reference marker, visual only
                mocap_pos[mocap, :dim] = ref[0]
                if dim == 2:
                    mocap_pos[mocap, 2] = cfgf[MARKER_Z]
        if final:
            si[K] = k
            return DONE
        if cfg[ENGINE] == 0:
            si[K] = k
            return STEP
        mj_step(m, d)
    si[K] = k_end
    return SEGMENT
