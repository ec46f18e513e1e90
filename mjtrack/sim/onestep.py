"""The sampled loop's own one-step map on MuJoCo, linearised: whether a control period is too long, from the loop.

One control period of the loop as it runs maps the state at a control instant to the state at the next:
the law evaluated on the state, its inputs turned into actuator commands (clipped as the runner clips
them), the commands held over ``control_every`` calls of ``mj_step`` (MuJoCo's integrator, contacts,
fluid model and the AUV's added-mass completion included), behind the input delay if the scenario has
one. With a delay of d steps the commands still in the line are state too: the map acts on
x = (qpos, qvel, the last ceil(d / T) commands). Its Jacobian is taken by central differences, in
MuJoCo's tangent space (``mj_integratePos``, ``mj_differentiatePos``: a free joint's quaternion
perturbed on SO(3), never off the unit sphere).

The verdict is not "spectral radius > 1" (docs/sampling.md has the measurements behind each choice):

- **Against a reference, not against 1.** The paper's law controls position only: a quadrotor's yaw, a
  ship's sway and a vehicle's transient leave modes at rho ~ 1, or slowly above it (``ship_circle``
  1.0009 a period, ``auv_helix`` 1.0018 three periods in), at every period, in runs that stay bounded.
  So each point is also linearised over the same interval from the same state with the loop closed and
  integrated ``REFINE`` times finer (the law at every fine step: the loop without the hold, nearly
  continuous, MuJoCo's model all the same), and what the hold adds is the excess growth rate
  ``(ln rho - max(ln rho_ref, 0)) / period``, per second. The period diverges where that exceeds
  ``EXCESS_LIMIT`` and the growth a period exceeds ``PERIOD_FLOOR``.
- **Off kinks and clip boundaries.** Section 5's |v| v has no derivative at v = 0 (a start at rest), and a
  clipped command is piecewise in the state: a central difference straddling either is the mean of two
  slopes, whose eigenvalues belong to neither (``auv_helix`` at rest: 1.445, a false alarm). Where the
  one-sided differences disagree by more than ``KINK_TOL`` the point is moved one period on, up to
  ``MOVE_ON`` times, and dropped (named in ``skipped_s``) if it is still on one.

This is a local, first-order prediction at a few points of the start: a loop that leaves their
neighbourhood (a large transient, saturation reached later) can still break elsewhere, and sensor noise
is left out.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

#: Relative step of the central differences (of a state entry's magnitude, at least 1).
STEP = 1e-6
#: Control periods the loop is run from its start before the linearisations: the start, then doubling, so
#: that a loop that stiffens in its transient is caught there (issue 42's REMUS-sized AUV: at 0.5 ms its map
#: stays within 1.005 for 100 periods, as the yaw rate spins up, and reaches 1.5 at 120; issue 20's 25.5 kg
#: AUV shows nothing up to 240 periods and 1.11 at 960, before its blow-up at 1128).
AT_PERIODS = (0, 3, 10, 30, 60, 120, 240, 480, 960)
#: Longest period ``largest_period`` tries, in control periods of the scenario's.
MAX_FACTOR = 64
#: The reference map closes the loop at least this many times a period: at every physics step for a
#: period of REFINE steps or more, and on a physics step divided by ceil(REFINE / T) below.
REFINE = 4
#: Excess growth rate (1/s) over the reference past which a period is predicted to diverge
#: (docs/sampling.md: the hold's own modes cross it steeply; neutral and transient modes stay far below).
EXCESS_LIMIT = 1.0
#: ... and past this excess growth per period (ln rho - max(ln rho_ref, 0)): two maps linearised apart agree to
#: no better near a kink or in a fast transient (KINK_TOL accepts a 1 % disagreement of one-sided slopes), and
#: over a 0.1 ms period 1e-4 of it would read as 1 /s (the REMUS-sized AUV at a 0.1 ms step, docs/sampling.md).
PERIOD_FLOOR = 1e-3
#: One-sided differences that disagree by more than this (relative to the columns' size) mark a kink.
KINK_TOL = 1e-2
#: Periods a point on a kink is moved on before it is dropped.
MOVE_ON = 3


@dataclass
class OneStep:
    """The one-step map's verdict at one control period.

    Attributes
    ----------
    control_every : int
        The period, in physics steps.
    period_s : float
        The period (s).
    spectral_radius : float
        The largest |eigenvalue| of the map's Jacobian over the points used (inf where a period left
        double precision or MuJoCo warned).
    reference_radius : float
        The same, over the same interval, of the loop closed at every (fine) physics step: computed only at
        points where ln(rho) / period alone exceeds ``EXCESS_LIMIT`` (0 where none did).
    excess_rate_per_s : float
        The largest (ln rho - max(ln rho_ref, 0)) / period over the points used.
    at_s, skipped_s : list of float
        The times linearised at, and those dropped as on a kink or clip boundary.
    diverged_s : float or None
        Where the loop itself, run from its start at this period to reach the later points, stopped being
        finite or MuJoCo warned (the excess is then inf): the divergence seen, not predicted.
    unavailable : str or None
        Set by ``evaluated`` where a Jacobian was not finite (a perturbation left the finite range within
        one period): no eigenvalue is computed, and the period counts as diverging in ``largest_period``.
    """

    control_every: int
    period_s: float
    spectral_radius: float
    reference_radius: float
    excess_rate_per_s: float
    at_s: list = field(default_factory=list)
    skipped_s: list = field(default_factory=list)
    diverged_s: float | None = None
    unavailable: str | None = None

    @property
    def diverges(self) -> bool:
        """Whether the hold adds a mode growing faster than ``EXCESS_LIMIT`` /s and ``PERIOD_FLOOR`` a period (NaN
        counts as diverging), or the loop run to reach the later points diverged on its way."""
        limit = max(EXCESS_LIMIT, PERIOD_FLOOR / self.period_s)
        return not self.excess_rate_per_s <= limit or self.diverged_s is not None


class _Map:
    """One control period of the loop on its own copy of the model, from a state the caller gives.

    ``reference`` makes the reference: the physics step divided by ``refine``, the law at every fine step,
    over the same interval (``control_every`` physics steps), the delay kept in seconds."""

    def __init__(self, setup, control_every: int, refine: int = 1, reference: bool = False):
        from ..plants.base import layout_for
        from ..plants.mujoco import MujocoPlant

        self.setup, self.T = setup, control_every
        self.dt = setup.timestep / refine
        # a copy: MujocoPlant sets the step and the limits on the model it is given, and the run's is shared
        self.plant = MujocoPlant(copy.copy(setup.vehicle.mjmodel), layout_for(setup.vehicle.model.dim), self.dt,
                                 setup.integrator, setup.actuator_limits, setup.added_mass)
        self.m, self.d = self.plant.model, self.plant.data
        self.layout = layout_for(setup.vehicle.model.dim)
        self.acts = setup.vehicle.model.actuators
        self.lo, self.hi, self.clip = setup.command_limits()
        self.every = 1 if reference else control_every  # fine steps per control step
        self.steps = control_every * refine  # fine steps per map
        self.delay = (setup.delay.steps if setup.delay is not None else 0) * refine
        self.queued = -(-self.delay // self.every) if self.delay else 0  # commands in the line at a control instant
        self.na = self.m.nu

    def command(self, t: float, qpos, qvel) -> np.ndarray:
        st = self.layout.from_generalized(t, qpos, qvel)
        u, _ = self.setup.law.step(self.setup.reference(t), st.p, st.R, st.v, st.w)
        cmd = self.acts.commands(u)
        return np.clip(cmd, self.lo, self.hi) if self.clip else cmd

    def __call__(self, t0: float, qpos, qvel, line: np.ndarray, periods: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The state one map after time t0 (a control instant): (qpos, qvel, the line's commands, oldest first).

        ``line`` holds the ``queued`` commands computed at the control instants before t0; the one computed at
        instant i reaches the actuators ``delay`` fine steps later, and before any has, they are idle (as
        ``InputDelay``)."""
        E, d = self.every, self.delay
        self.plant.reset(qpos, qvel)
        cmds = [((i - self.queued) * E, c) for i, c in enumerate(line)]  # (the fine step it was computed at, it)
        idle = np.zeros(self.na)
        for j in range(self.steps * periods):  # ``periods`` maps in a row, on one reset (the run-ahead)
            if j % E == 0:
                cmds.append((j, self.command(t0 + j * self.dt, self.d.qpos, self.d.qvel)))
                del cmds[:max(0, len(cmds) - self.queued - 1)]  # what no later step can still be due
            due = next((c for s, c in reversed(cmds) if s + d <= j), idle)
            self.plant.step(due)
            if self.plant.warnings:
                break
        qp, qv = self.d.qpos.copy(), self.d.qvel.copy()
        if self.plant.warnings:  # MuJoCo reset a state it found invalid: nothing after is the vehicle's motion
            qp[:], qv[:] = np.nan, np.nan
        tail = np.array([c for _, c in cmds[len(cmds) - self.queued:]]) if self.queued else np.zeros((0, self.na))
        return qp, qv, tail.reshape(self.queued, self.na)


def _flat(m, qpos_ref, qpos, qvel, line) -> np.ndarray:
    dq = np.zeros(m.nv)
    mujoco.mj_differentiatePos(m, dq, 1.0, qpos_ref, qpos)
    return np.concatenate((dq, qvel, line.ravel()))


def _perturbed(f: _Map, t0: float, qpos, qvel, line, i: int, h: float) -> np.ndarray:
    m, nv = f.m, f.m.nv
    qp, qv, ln = qpos.copy(), qvel.copy(), line.copy()
    if i < nv:
        dq = np.zeros(nv)
        dq[i] = h
        mujoco.mj_integratePos(m, qp, dq, 1.0)
    elif i < 2 * nv:
        qv[i - nv] += h
    else:
        ln.ravel()[i - 2 * nv] += h
    return qp, qv, ln


def _gap(fwd, bwd) -> float:
    return float(np.abs(fwd - bwd).max() / max(1.0, np.abs(fwd).max(), np.abs(bwd).max()))


def jacobian(f: _Map, t0: float, qpos, qvel, line) -> tuple[np.ndarray, float]:
    """The map's Jacobian at a state by central differences, and its largest kink: how far a column's one-sided
    differences disagree (||D+ - D-|| relative to the larger of ||D+||, ||D-||, 1) where that gap exceeds
    ``KINK_TOL`` and does not shrink with the step. Smooth, the gap is about h |f''| and falls tenfold with
    h; on a kink or a clip boundary it is the jump in slope, whatever h (0 where no column has one)."""
    m, nv = f.m, f.m.nv
    qp0, qv0, l0 = f(t0, qpos, qvel, line)
    mid = _flat(m, qp0, qp0, qv0, l0)
    size = 2 * nv + line.size
    scale = np.concatenate((np.zeros(nv), np.abs(qvel), np.abs(line.ravel())))
    jac, kink = np.empty((size, size)), 0.0
    for i in range(size):
        h = STEP * max(1.0, scale[i])
        up, down = (_flat(m, qp0, *f(t0, *_perturbed(f, t0, qpos, qvel, line, i, s * h))) for s in (1.0, -1.0))
        jac[:, i] = (up - down) / (2 * h)
        gap = _gap((up - mid) / h, (mid - down) / h)
        if gap > KINK_TOL:  # a kink, or only curvature? a tenth of the step tells
            up, down = (_flat(m, qp0, *f(t0, *_perturbed(f, t0, qpos, qvel, line, i, s * h / 10))) for s in (1.0, -1.0))
            small = _gap((up - mid) / (h / 10), (mid - down) / (h / 10))
            if small > 0.3 * gap:  # curvature would have fallen to 0.1: a third of it is a jump
                kink = max(kink, small)
    return jac, kink


def _radius(name: str, jac: np.ndarray, where: str) -> float:
    from ..verdict.analysis import finite_array

    return float(np.abs(np.linalg.eigvals(finite_array(name, jac, where))).max())


def _fine_line(line: np.ndarray, T: int, refine: int, queued: int) -> np.ndarray:
    """The reference's delay line from the loop's: each held command repeated over the fine instants it covers."""
    if not queued:
        return np.zeros((0, line.shape[1]))
    per = np.repeat(line, T * refine, axis=0)
    return per[len(per) - queued:] if len(per) >= queued else np.vstack([np.zeros((queued - len(per), line.shape[1])), per])


def spectral_radius(setup, control_every: int | None = None, at_periods=AT_PERIODS, refine: int | None = None,
                    always_reference: bool = False, map_class=None) -> OneStep:
    """The one-step map's verdict for ``setup``'s loop at ``control_every`` physics steps per control step
    (default: the scenario's), over the states the loop reaches at ``at_periods`` control periods from its
    start (each moved on past a kink, up to ``MOVE_ON`` periods).

    Raises ``ConfigError`` (from ``finite_array``) where a Jacobian is not finite: the state left double
    precision or MuJoCo warned along a perturbed period; ``estimate`` turns that into "unavailable".
    """
    T = setup.control_every if control_every is None else int(control_every)
    refine = -(-REFINE // T) if refine is None else refine
    map_class = map_class or _Map  # tests give a plant of their own, closed by a law of their own
    f, g = map_class(setup, T), map_class(setup, T, refine, reference=True)
    dt = setup.timestep
    last = max(0, int(round(setup.duration / (T * dt))) - 1)  # the last control instant of the run
    qpos, qvel = setup.qpos0.copy(), setup.qvel0.copy()
    line = np.zeros((f.queued, f.na))
    rho = ref = 0.0
    excess, at, skipped, k, diverged = -math.inf, [], [], 0, None
    done = -1  # the last control instant linearised at
    for target in sorted({min(p, last) for p in at_periods}):
        if target <= done:
            continue
        target = max(target, k)
        for tries in range(MOVE_ON + 1):
            if k < target:
                ahead = _compiled_ahead(setup, T, target) if map_class is _Map and not f.queued and target - k > 8 \
                    else None
                qpos, qvel, line = ahead if ahead is not None else f(k * T * dt, qpos, qvel, line, periods=target - k)
                if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
                    diverged = target * T * dt  # by then (MuJoCo's warning, or a state past double precision)
                k = target
            if diverged is not None:
                break
            t0 = k * T * dt
            jac, kink = jacobian(f, t0, qpos, qvel, line)
            if kink <= KINK_TOL:
                break
            skipped.append(t0)
            target = min(k + 1, last)
            if target == k:
                break
        if diverged is not None:
            break
        if kink > KINK_TOL:
            continue
        done = k
        r = _radius("onestep", jac, f"the one-step map's Jacobian at t = {t0:g} s")
        r_ref = math.nan
        if always_reference or not r > 0 or math.log(r) / (T * dt) > max(EXCESS_LIMIT, PERIOD_FLOOR / (T * dt)):  # the reference can only lower the excess
            fine, _ = jacobian(g, t0, qpos, qvel, _fine_line(line, T, refine, g.queued))
            r_ref = _radius("onestep", fine, f"the reference map's Jacobian at t = {t0:g} s")
        rho = max(rho, r)
        ref = ref if math.isnan(r_ref) else max(ref, r_ref)
        grown = math.log(r) if math.isnan(r_ref) else math.log(r) - max(math.log(r_ref), 0.0)
        excess = max(excess, grown / (T * dt) if r > 0 else -math.inf)
        at.append(t0)
    return OneStep(T, T * dt, rho, ref, excess, at, skipped, diverged)


def _compiled_ahead(setup, T: int, periods: int):
    """(qpos, qvel, an empty line) after ``periods`` control periods of T physics steps from the start, run by
    the compiled loop itself (``runner.run``, about 20x faster than stepping the map from Python, which was
    most of the estimate's cost: docs/sampling.md); NaN where that run did not end ok. Without sensor noise,
    as the map: the estimate is of the loop, not of one draw of the noise. Not for a delay, whose line of
    commands the runner keeps to itself (the map's own stepping serves there)."""
    import dataclasses

    from .runner import advance, make_plant

    ahead = dataclasses.replace(setup, control_every=T, duration=periods * T * setup.timestep, noise=None)
    plant = make_plant(ahead, "mujoco")
    result = advance(ahead, plant)
    qpos, qvel = plant.data.qpos.copy(), plant.data.qvel.copy()
    if result.status != "ok":
        qpos[:], qvel[:] = np.nan, np.nan
    return qpos, qvel, np.zeros((0, plant.model.nu))


def evaluated(setup, T: int, **kw) -> OneStep:
    """``spectral_radius`` at T, or, where a Jacobian there is not finite, a ``OneStep`` that says so (NaN
    radius, ``unavailable`` set, ``diverges`` true)."""
    from ..errors import ConfigError

    try:
        with np.errstate(all="ignore"):
            return spectral_radius(setup, T, **kw)
    except ConfigError as exc:
        return OneStep(T, T * setup.timestep, math.nan, math.nan, math.nan, unavailable=exc.message)


def bracket(holds, T0: int, cap: int) -> tuple[int, int | None]:
    """(the largest whole T found to hold, 0 if none; the smallest found not to, None if none up to ``cap``):
    ``holds(T)`` at T0, then doubled up to ``cap`` while it holds (or halved down to 1 while it does not), then
    bisected. Assumes one change from holding to not, as a margin does; ``docs/tools/onestep_margins.py``
    brackets real runs with it too."""
    good, bad = (T0, None) if holds(T0) else (0, T0)
    if bad is None:
        T = good
        while T < cap:
            T = min(2 * T, cap)
            if not holds(T):
                bad = T
                break
            good = T
    else:
        T = bad
        while T > 1:
            T //= 2
            if holds(T):
                good = T
                break
            bad = T
    if bad is not None:
        while bad - good > 1:
            mid = (good + bad) // 2
            if holds(mid):
                good = mid
            else:
                bad = mid
    return good, bad


def largest_period(setup, max_factor: int = MAX_FACTOR, evaluate=None, known: OneStep | None = None) -> dict:
    """The longest control period, in whole physics steps, that the one-step map predicts to hold (its
    ``diverges`` false): doubled from the scenario's until it diverges (or ``max_factor`` times it), or
    halved until it holds, then bisected. Assumes, as the bracket does, one change from holding to diverging.

    Returns
    -------
    dict
        ``largest_stable_period_s`` (None if even one physics step diverges), ``first_unstable_period_s``
        (None if none up to the cap), ``evaluations`` (the number of periods evaluated) and ``here`` (the
        scenario's own period's ``OneStep``; ``known``, if given, is taken as it).
    """
    evaluate = evaluate or (lambda T: evaluated(setup, T))
    cache = {} if known is None else {known.control_every: known}

    def stable(T):
        if T not in cache:
            cache[T] = evaluate(T)
        return not cache[T].diverges

    T0 = setup.control_every
    good, bad = bracket(stable, T0, max(1, T0 * max_factor))
    dt = setup.timestep
    return {"largest_stable_period_s": good * dt if good else None,
            "first_unstable_period_s": bad * dt if bad is not None else None, "evaluations": len(cache),
            "here": cache[T0]}
