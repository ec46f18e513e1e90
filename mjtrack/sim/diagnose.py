"""Why a run diverged, found by experiment: its first seconds rerun in continuous time from the same start.

A sampled run (MuJoCo, or the held-input ODE) that diverges under the paper's law has one of two
causes that its log cannot tell apart: the sampled loop (a control period too long for the gains,
or the engine's integration), or the law itself (Assumption 2 failing along the trajectory, the
actuators' limits, a mismatch the law does not tolerate). The continuous-time plant runs the same
law, on the same model and mismatch, inside an adaptive integrator: if it stays bounded over the
same stretch, the sampling was the cause; if it diverges too, the law was.

The rerun covers the diverged run's simulated time and a tenth more (at least ten control periods),
never more than the scenario's duration, and stops after ``BUDGET_S`` seconds of wall time, when
the cause is reported as undetermined. So it costs at most ``BUDGET_S`` per diverged ``mjtrack run``
(and, on a cold cache only, the continuous plant's compile before the clock starts);
campaigns do not rerun (their diverged samples can each be replayed with ``--sample I``).
"""

from __future__ import annotations

import dataclasses
import time

from .outcome import Rerun

#: Wall-clock limit of the continuous rerun (s).
BUDGET_S = 30.0


def divergence_cause(setup, result, plant: str) -> Rerun | None:
    """The continuous rerun's verdict on a diverged run of the paper's law, or None when there is none to make.

    Returns
    -------
    Rerun or None
        Its cause ("sampled loop": the rerun stayed bounded; "the law": it diverged too; else
        "undetermined"), and the rerun's facts (``mjtrack.sim.outcome.Rerun``).
    """
    if result.status != "diverged" or setup.law is None or plant == "continuous":
        return None
    from .runner import make_plant, run

    t_end = float(result.column("t")[-1])
    period = setup.control_every * setup.timestep
    until = min(setup.duration, max(1.1 * t_end, t_end + 10 * period))
    # One step first, off the clock: on a cold cache it compiles the continuous plant (about a minute).
    first = dataclasses.replace(setup, duration=setup.timestep)
    run(first, make_plant(first, "continuous"))
    probe = dataclasses.replace(setup, duration=until)
    t0 = time.perf_counter()
    rerun = run(probe, make_plant(probe, "continuous"), deadline=t0 + BUDGET_S)
    wall = time.perf_counter() - t0
    cause = {"ok": "sampled loop", "diverged": "the law"}.get(rerun.status, "undetermined")
    return Rerun(cause, until, rerun.status, rerun.message, float(rerun.max_position_error), wall, BUDGET_S)
