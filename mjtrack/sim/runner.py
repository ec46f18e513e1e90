"""The closed loop: fixed physics step, zero-order-hold control, decimated logging, divergence stop."""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..support import _signals, specialise
from ..control import protocol
from ..control.kernel import no_law
from ..plants.disturbance import noisy
from ..control.law import LawOutput
from ..errors import ControllerFailure, RankError
from ..support.geometry import norms
from ..support.logformat import log_columns
from .loopdata import LoopState, settings
from .outcome import BLOWUP_FACTOR, Blowup, Outcome, Reason
from ..plants.base import Plant, layout_for
from ..plants.mujoco import MujocoPlant
from ..inputs.scenario import Setup
from ..verdict.theorem1 import N_STATE, Verdict

PLANTS = ("mujoco", "ode", "continuous")

#: Steps of reference evaluated at once (p_d and three derivatives, vectorized).
REFERENCE_CHUNK = 8192


def make_plant(setup: Setup, kind: str) -> Plant:
    """The plant of ``kind`` (one of ``PLANTS``) for a validated scenario."""
    layout = layout_for(setup.vehicle.model.dim)
    if kind == "mujoco":
        return MujocoPlant(setup.vehicle.mjmodel, layout, setup.timestep, setup.integrator, setup.actuator_limits,
                           setup.added_mass)
    current = np.array(setup.raw.get("environment", {}).get("current", [0.0, 0.0, 0.0]), dtype=float)
    if kind == "ode":  # scipy.integrate is slow to import: only where it is used
        from ..plants.ode import OdePlant

        return OdePlant(setup.vehicle.model, layout, setup.timestep, current=current)
    if kind == "continuous":
        from .continuous import ContinuousPlant

        return ContinuousPlant(setup, layout, current=current)
    raise ValueError(f"plant must be one of {PLANTS}")


@dataclass
class Result:
    """What a run produced: the log, the status, and the metrics for summary.json."""

    columns: list[str]
    log: np.ndarray
    status: str
    message: str
    steps: int
    wall_time_s: float
    max_position_error: float
    max_abs_u1: float
    max_abs_u2: float
    frames: np.ndarray | None = None
    """Rows (t, p_d, |p - p_d|, qpos) at every frame step, when frames were requested."""
    theorem1: dict | None = None
    """Theorem 1's verdict on the run (``mjtrack.verdict.theorem1.Verdict.record``), for the paper's law."""
    compile_time_s: float = 0.0
    """Compiling the loop for this run's types, or loading it from numba's cache: not in ``wall_time_s``."""
    compiled: bool = False
    """Whether that was a compile (a cold cache) rather than a load."""
    last_valid: int = -1
    """The index of the last row whose state is the plant's own: -2 where the last row is the state
    MuJoCo reset to after a warning, or a non-finite one, and -1 otherwise."""
    isolation: str | None = None
    """Where a user's controller ran (``controller.type = "python"``): "namespaces" (a child in namespaces of
    its own: ``mjtrack.control.isolate``), "process" (a child without them: it could signal mjtrack), or "none"
    (mjtrack's own process); None for the paper's law and the built-in baselines."""
    outcome: Outcome | None = None
    """Why the run ended and the facts behind it; ``status`` and ``message`` are its status and sentence."""

    def column(self, name: str) -> np.ndarray:
        return self.log[:, self.columns.index(name)]

    @property
    def own_rows(self) -> int:
        """How many rows, from the first, are the vehicle's own motion: all but the last where that one is the
        state MuJoCo reset to or a non-finite one (``last_valid``). What is judged reads only these."""
        return max(0, len(self.log) + self.last_valid + 1)

    def position_error(self) -> np.ndarray:
        """||p - p_d|| = ||e|| at every logged row."""
        axes = [a for a in "xyz" if f"e_{a}" in self.columns]
        return norms(np.column_stack([self.column(f"e_{a}") for a in axes]))


def compile_loop(fn, args: tuple) -> tuple[float, bool]:
    """Compile the numba function ``fn`` for the types of ``args``, or load it from the cache, so that a run
    reports it apart from its simulation: (seconds, whether numba compiled rather than loaded). Where ``fn``
    is ready already the seconds are a lookup's (microseconds); (0, False) where it is plain Python
    (MJTRACK_NO_JIT=1)."""
    if not hasattr(fn, "compile"):
        return 0.0, False
    from numba import typeof

    misses = sum(fn.stats.cache_misses.values())
    t0 = time.perf_counter()
    fn.compile(tuple(typeof(a) for a in args))
    return time.perf_counter() - t0, sum(fn.stats.cache_misses.values()) > misses


def buffer_shapes(setup: Setup, frame_every: int | None) -> dict:
    """name -> (shape, dtype) of the arrays a run writes its results into as it goes: the log, the frames,
    the loop's float and integer state (``mjtrack.sim.loop``'s S and SI) and the largest inputs so far."""
    from . import loop as loop_mod

    model = setup.controller_model
    n_steps = setup.n_steps
    columns = log_columns(model.dim, model.actuators.names, len(setup.qpos0), len(model.actuated))
    nf = n_steps // frame_every + 2 if frame_every else 0
    return {"rows": ((n_steps // setup.log_every + 2, len(columns)), np.float64),
            "frames": ((nf, 2 + model.dim + len(setup.qpos0)), np.float64),
            "s": ((loop_mod.N_S,), np.float64), "si": ((loop_mod.N_SI,), np.int64),
            "u_max": ((model.actuators.A.shape[0],), np.float64)}


def run(setup: Setup, plant: Plant, progress: Callable[[int, int], None] | None = None,
        frame_every: int | None = None, deadline: float | None = None,
        compile_only: bool = False) -> Result | None:
    """Simulate a scenario in closed loop.

    The control is computed at t_k = k dt for every ``control_every``-th step and
    held in between; a row is logged every ``log_every`` steps and at the end.
    The run stops with status "diverged" on a non-finite state, a position
    error above ``limits.max_position_error``, a loss of rank of B, or any
    warning from MuJoCo (which resets a state it finds invalid, so nothing
    after it is the vehicle's motion). The message says which came first,
    and whether V3 had already grown without bound (the sampled loop blew up)
    before B lost rank.

    The steps run in one compiled loop (``mjtrack.sim.loop``), which calls MuJoCo itself;
    Python wakes between segments of ``REFERENCE_CHUNK`` steps (progress, signals, the
    wall-time limit). A plant without an engine (the ODEs) is stepped from here.

    Parameters
    ----------
    setup : Setup
        A validated scenario.
    plant : Plant
        Where the vehicle lives (MuJoCo, the held-input ODE, or the continuous-time ODE).
    progress : callable, optional
        Called as ``progress(steps_done, steps_total)`` between segments.
    frame_every : int, optional
        Record the full qpos every this many steps, for rendering exactly this run.
    deadline : float, optional
        A ``time.perf_counter()`` value: past it, the run stops with status "timeout".
    compile_only : bool
        Compile (or load) the loop for this run's types, in this process, and return None: no step
        runs, and nothing of the controller's is called but its ``kernel`` (a campaign's warm-up).

    Returns
    -------
    Result
    """
    from ..control.isolate import Isolated

    # A user's controller (isolation "process") lives in a child process that only answers u; the
    # plant, the verdict and the log stay here, in this loop, where its code cannot reach them.
    isolated = isinstance(setup.controller, Isolated)
    plant.reset(setup.qpos0, setup.qvel0)
    ctl = _controller(setup, isolated, compile_only)
    loop = specialise.for_vehicle(specialise.LOOP, setup.controller_model,
                                  specialise.LAW_LOOP if not ctl.kind else specialise.BASELINE_LOOP
                                  if ctl.module is None else specialise.user_loop(ctl.module))
    built = _state(setup, plant, loop, ctl, frame_every)
    t0 = time.perf_counter()
    session, message = _session(setup, isolated, compile_only, ctl, built, loop, deadline)
    try:
        ended = _segments(setup, plant, loop, ctl, built, session, message, progress, deadline, compile_only)
    finally:
        if session is not None:
            session.close()
    if ended is None:  # compile_only
        return None
    return _result(setup, plant, loop, built, ended, time.perf_counter() - t0, isolated, frame_every)


@dataclass
class _Controller:
    """The controller as the loop sees it: ``kind`` a compiled baseline's (0: the law, Python's or an
    isolated one), its constants ``P`` and state ``X``, the module of a user's compiled step, and the copy
    of the nominal model it is handed."""

    kind: int
    P: np.ndarray
    X: np.ndarray
    module: str | None
    own_model: object


def _controller(setup: Setup, isolated: bool, compile_only: bool) -> _Controller:
    """A controller in mjtrack's process reset, and its ``kernel`` asked for; what the loop is given of it."""
    model = setup.controller_model
    # The controller's own copy of the nominal model: what it writes there stays out of the loop's A,
    # limits and verdict, which read the setup's. (The law and open-loop are not handed it; an isolated
    # controller's child has its own by the fork.)
    own_model = copy.deepcopy(model) if setup.controller is not None and not isolated else model
    kind, P, X, module = 0, np.zeros(0), np.zeros(0), None
    if setup.controller is not None and not isolated:
        if not compile_only:
            protocol.reset(setup.controller)
        kind, P, X, module = protocol.kernel(setup.controller, own_model, setup.reference.table(np.zeros(1))[0])
    return _Controller(kind, P, X, module, own_model)


#: The entries of the law's ``info`` (``kernel.TAIL``) the loop reads, by name (``_Built.at``).
_READ = ("error", "health", "rank", "V3", "damping_min")


@dataclass
class _Built:
    """One run's loop state (``LoopState``) and what Python reads of it between segments and at the end."""

    arrays: LoopState
    columns: list[str]
    verdict: Verdict | None
    at: dict[str, int]
    n_steps: int
    layout: object
    clip: bool


def _settings(setup: Setup, engine: bool, clip: bool, ctl: _Controller, at: dict[str, int], n_steps: int,
              frame_every: int | None, marker: int, marker_z: float) -> tuple[np.ndarray, np.ndarray]:
    """The loop's settings (``loopdata.settings``), by name."""
    law, dim = setup.law, setup.controller_model.dim
    return settings(
        has_law=law is not None, layout=layout_for(dim).kind, clip=bool(clip), control_every=setup.control_every,
        log_every=setup.log_every, frame_every=frame_every or 0, n_steps=n_steps, error_at=at["error"],
        health_at=at["health"], rank_at=at["rank"], v3_at=at["V3"], damping_at=at["damping_min"],
        noise=setup.noise is not None,
        delay_steps=setup.delay.steps if setup.delay is not None else 0, mocap=marker, dim=dim,
        engine=engine, external=setup.controller is not None and ctl.kind == 0, builtin=ctl.kind,
        b_at=law.slice_of("B")[0] if law is not None else 0, b_cols=law.B_shape[1] if law is not None else 0,
        dt=setup.timestep, max_position_error=setup.max_position_error,
        rank_tol=law.rank_tol if law is not None else 0.0, blowup_factor=BLOWUP_FACTOR, marker_z=marker_z)


def _state(setup: Setup, plant: Plant, loop, ctl: _Controller, frame_every: int | None) -> _Built:
    """The arrays the loop reads and writes across its segments, made and filled for the run's start."""
    new = {name: np.zeros(shape, dtype) for name, (shape, dtype) in buffer_shapes(setup, frame_every).items()}
    model = setup.controller_model
    dim, law, acts = model.dim, setup.law, model.actuators
    lo, hi, clip = setup.command_limits()
    n_steps = setup.n_steps
    noise, delay = setup.noise, setup.delay
    columns = log_columns(dim, acts.names, len(setup.qpos0), len(model.actuated))
    rows = new["rows"]
    rows[:] = np.nan
    ctrl = plant.ctrl_buffer()
    ctrl[:] = setup.commands if setup.commands is not None else 0.0
    cmd = ctrl if delay is None else np.zeros_like(ctrl)  # what the law writes; the delay line feeds ctrl
    with np.errstate(over="ignore"):  # open-loop commands may be huge; MuJoCo then warns and the run stops
        u = acts.inputs(ctrl)
    u_max = new["u_max"]
    u_max[:] = np.abs(u) if law is None else 0.0
    if law is not None:
        C, I = law.packed
        info = np.zeros(law.info_size)
        at = {k: law.index(k) for k in _READ}
        verdict = Verdict(setup.certificate, setup.timestep, plant.kind, setup.max_position_error)
    else:
        (C, I), info, at = no_law(), np.zeros(0), dict.fromkeys(_READ, 0)
        verdict = None
    vstate = verdict.state if verdict is not None else np.zeros(N_STATE)
    if noise is not None:
        noise.reset()
    if delay is not None:
        delay.reset(len(ctrl))
        due, cmds, ring = delay.due, delay.cmds, delay.ring
    else:
        due, cmds, ring = np.zeros(1, dtype=np.int64), np.zeros((1, len(ctrl))), np.zeros(2, dtype=np.int64)
    engine = plant.engine()
    if engine is not None:
        qpos, qvel = plant.generalized()  # MjData's own arrays: mj_step updates them in place
        m_addr, d_addr, warnings, mocap_pos, marker, marker_z = engine
    else:
        qpos, qvel = (np.array(a, dtype=float) for a in plant.generalized())
        m_addr = d_addr = 0
        # A strided view, as MjData's counters are: numba types it as MuJoCo's (layout 'A'), so both plants
        # run one compiled loop. Two elements at least: a one-element view counts as contiguous ('C').
        warnings = np.zeros(4, dtype=np.int32)[::2]
        mocap_pos, marker, marker_z = np.zeros((1, 3)), -1, 0.0
    cfg, cfgf = _settings(setup, engine is not None, bool(clip), ctl, at, n_steps, frame_every, marker, marker_z)
    s = new["s"]
    s[:] = np.nan
    s[[loop.MAX_ERR, loop.ERR]] = 0.0
    si = new["si"]
    si[:] = 0
    arrays = LoopState(cfg=cfg, cfgf=cfgf, C=C, I=I, A=acts.A, Ainv=acts.commands(np.eye(len(acts.names))), lo=lo,
                       hi=hi, qpos=qpos, qvel=qvel, ctrl=ctrl, cmd=cmd, u=u, info=info, u_max=u_max, m=m_addr,
                       d=d_addr, warnings=warnings, sig=noise.sigmas if noise is not None else np.zeros(4), due=due,
                       cmds=cmds, ring=ring, rows=rows, info_rows=np.zeros((len(rows), len(info))),
                       frames=new["frames"], mocap_pos=mocap_pos, s=s, si=si, verdict=vstate, P=ctl.P, X=ctl.X)
    return _Built(arrays, columns, verdict, at, n_steps, layout_for(dim), bool(clip))


def _session(setup: Setup, isolated: bool, compile_only: bool, ctl: _Controller, built: _Built, loop,
             deadline: float | None):
    """(session, message): an isolated controller's child, built, reset and (a kernel's step) compiled on the
    run's clock, or None; and why the run ends at its start, if it does ("" if not)."""
    from .session import Session

    # The parent measures what the child takes, it does not ask. A campaign's warm-up (compile_only) starts one
    # too where it has a kernel, whose step the child's compile checks and caches.
    if not isolated or (compile_only and not setup.controller.has_kernel):
        return None, ""
    st = built.arrays
    session = Session(setup.controller, ctl.own_model, setup.reference.table(np.zeros(1))[0], len(st.u),
                      setup.controller_model.dim)
    why = session.start(deadline)
    if why is None:
        return session, ""
    st.si[loop.STATUS] = loop.TIMEOUT if why == "timeout" else loop.FAILED  # the loop's first call logs and ends
    return session, "" if why == "timeout" else why


@dataclass
class _Ended:
    """How the segments ended: the step reached, the loop's compile, and what ended the run, in words."""

    k: int
    compile_s: float | None
    compiled: bool
    message: str
    v3_rank: float | None


def _segments(setup: Setup, plant: Plant, loop, ctl: _Controller, built: _Built, session, message: str,
              progress, deadline: float | None, compile_only: bool) -> _Ended | None:
    """The loop run segment by segment: each of its return codes answered here (a controller's u, the rank
    check's SVD, a Python plant's step), progress, signals and the wall-time limit between; None for
    ``compile_only``, once the loop is compiled or loaded."""
    st, layout, dt, ce, le = built.arrays, built.layout, setup.timestep, setup.control_every, setup.log_every
    si, qpos, qvel, noise, n_steps = st.si, st.qpos, st.qvel, setup.noise, built.n_steps
    law, dim = setup.law, setup.controller_model.dim
    v3_rank, compile_s, compiled = None, None, False
    k, resume = 0, 0
    table, chunk_at, z, z_base = None, 0, np.zeros((1, 1)), 0
    # A signal is raised between segments, never inside compiled code.
    with plant.stepping(), _signals.deferred():
        while True:
            if table is None or k - chunk_at >= len(table):
                chunk_at = k
                times = np.arange(k, min(k + REFERENCE_CHUNK, n_steps + 1)) * dt
                table = np.ascontiguousarray(setup.reference.table(times))
                if noise is not None:  # the draws of this chunk's control steps, in order
                    z_base = -(-chunk_at // ce)
                    z = noise.draws(max(0, (chunk_at + len(table) - 1) // ce - z_base + 1), dim)
            args = (k, chunk_at + len(table), resume, table, chunk_at, z, z_base, st)
            if compile_s is None:
                compile_s, compiled = compile_loop(loop.advance, args)
                if compile_only:
                    return None
            try:
                code = loop.advance(*args)
            except Exception as exc:  # only a user's compiled step raises in there (numba's ZeroDivisionError...)
                if ctl.module is None:
                    raise
                si[loop.STATUS] = loop.FAILED
                message = (f"the controller {type(setup.controller).__name__}'s compiled step raised "
                           f"{type(exc).__name__} at or after t = {int(si[loop.K]) * dt:.3f} s: {protocol.line(exc)}")
                break
            resume = 0
            k = int(si[loop.K])
            if code == loop.DONE:
                break
            if code == loop.CONTROL and si[loop.STATUS] != loop.OK:  # it ended already (its child, at start)
                resume = 1
                continue
            if code == loop.CONTROL:  # a controller other than the law: evaluated here, then the step goes on
                state = (qpos, qvel) if noise is None else noisy(qpos, qvel, dim, st.sig, z[k // ce - z_base])
                try:
                    measured = layout.from_generalized(k * dt, *state)
                    if session is not None:  # its own deadline: a Dask worker's thread takes no SIGALRM
                        wanted = session.evaluate(k * dt, measured, table[k - chunk_at], len(st.u))
                    else:
                        with _signals.alarm(deadline):
                            wanted = protocol.evaluate(setup.controller, k * dt, measured, table[k - chunk_at],
                                                       ctl.own_model, len(st.u))
                except _signals.Deadline:  # the controller blocked past the wall-time limit
                    si[loop.STATUS] = loop.TIMEOUT
                    resume = 1
                    continue
                except ControllerFailure as exc:  # the run ends here, with what was simulated up to it
                    si[loop.STATUS] = loop.FAILED
                    message = str(exc)
                    resume = 1
                    continue
                if not np.isfinite(wanted).all():  # as the compiled loop ends it, before a clip could hide it
                    si[loop.STATUS] = loop.NONFINITE
                    resume = 1
                    continue
                # the commands and the inputs they deliver (into u), as the loop does for a compiled controller
                loop.command(st.A, st.Ainv, st.lo, st.hi, built.clip, wanted, st.cmd, st.u, st.u_max)
                resume = 1
                continue
            if code == loop.RANK_CHECK:
                try:
                    law.check_rank(LawOutput(st.u, st.info, law).B)
                except RankError as exc:
                    si[loop.STATUS] = loop.SINGULAR
                    message, v3_rank = str(exc), float(st.info[built.at["V3"]])
                resume = 1
                continue
            if code == loop.STEP:
                plant.step(st.ctrl)
                qpos[:], qvel[:] = plant.generalized()
                k += 1
                if k % le and k - chunk_at < len(table):
                    continue  # an ODE plant wakes Python every step anyway: report at log rows
            if progress is not None:
                progress(k, n_steps)
            _signals.check()
            if plant.warnings and si[loop.STATUS] == loop.OK:  # a warning MuJoCo did not count
                si[loop.STATUS] = loop.WARNED
            elif deadline is not None and si[loop.STATUS] == loop.OK and time.perf_counter() > deadline:
                si[loop.STATUS] = loop.TIMEOUT  # the next call writes the last row and ends the run
    if plant.warnings and si[loop.STATUS] == loop.OK:  # uncounted, and raised after the last wake-up
        si[loop.STATUS] = loop.WARNED
    elif deadline is not None and si[loop.STATUS] == loop.OK and time.perf_counter() > deadline:
        si[loop.STATUS] = loop.TIMEOUT  # a run shorter than one segment overran the limit too
    return _Ended(k, compile_s, compiled, message, v3_rank)


def _result(setup: Setup, plant: Plant, loop, built: _Built, ended: _Ended, elapsed: float, isolated: bool,
            frame_every: int | None) -> Result:
    """The run's ``Result``: its rows with the law's log terms, its outcome and sentence, and Theorem 1's record."""
    from ..control.isolate import sandboxed

    st, columns, law, dim = built.arrays, built.columns, setup.law, setup.controller_model.dim
    s, si, message = st.s, st.si, ended.message
    wall = elapsed - (ended.compile_s or 0.0)
    n_rows, t = int(si[loop.ROWS]), ended.k * setup.timestep
    rows, info_rows = st.rows[:n_rows], st.info_rows[:n_rows]
    if law is not None:
        for name, values in zip(("V3", "V3_dot", "sigma_min_B"), law.log_terms(info_rows)):
            rows[:, columns.index(name)] = values
    if int(si[loop.STATUS]) == loop.FAILED and not message:  # the loop refused a user's compiled step's answer
        message = (f"the controller {type(setup.controller).__name__}'s compiled step returned other than the "
                   f"{len(st.u)} inputs [u1, u2] at t = {t:.3f} s")
    outcome = _outcome(loop, int(si[loop.STATUS]), t, s, setup, plant.warnings, message, ended.v3_rank)
    status = outcome.status
    record = None
    if built.verdict is not None:
        e0 = float(norms(rows[:1, columns.index("e_x"):columns.index("e_x") + dim])[0]) if n_rows else math.nan
        record = built.verdict.record(status, e0)
    # After a warning MuJoCo has reset the state the last row logs; a non-finite row is no state at all.
    last_valid = -2 if int(si[loop.STATUS]) in (loop.WARNED, loop.NONFINITE) and n_rows > 1 else -1
    where = None
    if isolated:
        where = "namespaces" if sandboxed() else "process"
    elif setup.raw.get("controller", {}).get("type") == "python":
        where = "none"
    return Result(columns, rows, status, outcome.sentence(), ended.k, wall, float(s[loop.MAX_ERR]),
                  float(st.u_max[0]), float(st.u_max[1:].max()),
                  st.frames[:int(si[loop.FRAMES])] if frame_every else None, record, ended.compile_s or 0.0,
                  ended.compiled, last_valid, where, outcome)


def _blowup(loop, s) -> Blowup | None:
    """The state when V3 first exceeded BLOWUP_FACTOR V3(0), as the loop recorded it, else None."""
    if math.isnan(s[loop.BLOW_T]):
        return None
    return Blowup(float(s[loop.BLOW_T]), float(s[loop.BLOW_V3]), float(s[loop.V3_0]), float(s[loop.BLOW_RANK]),
                  bool(s[loop.BLOW_SAT]))


def _outcome(loop, code, t, s, setup, warnings, message, v3_rank) -> Outcome:
    """The outcome of the loop's final status code, with the facts the loop recorded."""
    blowup = _blowup(loop, s)
    facts = dict(blowup=blowup, v3_0=float(s[loop.V3_0]) if setup.law is not None else None)
    if code == loop.OK:
        return Outcome(Reason.REACHED_END, t)
    if code == loop.WARNED:
        return Outcome(Reason.MUJOCO_WARNED, t, (warnings or [""])[0], **facts)
    if code == loop.NONFINITE:
        return Outcome(Reason.NON_FINITE, t, **facts)
    if code == loop.TOO_FAR:
        return Outcome(Reason.TOO_FAR, t, error_m=float(s[loop.ERR]), limit_m=setup.max_position_error, **facts)
    if code == loop.SINGULAR:
        return Outcome(Reason.RANK_LOST, t, message, v3=v3_rank, **facts)
    if code == loop.FAILED:
        return Outcome(Reason.CONTROLLER_FAILED, t, message)
    return Outcome(Reason.WALL_TIME, t)


#: ``run`` as this module defines it, for a caller whose runs are not "the run" (the sampling estimate's
#: run-ahead, ``mjtrack.sim.onestep``): a test that wraps ``run`` to act on the run itself sees only that.
advance = run
