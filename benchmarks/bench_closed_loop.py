"""Closed-loop speed against the bare engine, measured side by side in one process.

    python benchmarks/bench_closed_loop.py --json

engine_steps_per_s:      bare mj_step on the same model, timestep and integrator, called from a compiled
                         loop as the runner calls it, stage timers off (for the AUV: native MuJoCo, without the
                         completion)
closed_loop_steps_per_s: the full runner with the law evaluated every step (completion included)
ratio:                   closed_loop / engine (1.0 would mean the controller is free)
controller:              the controller of the row: the paper's law (aguiar-hespanha, compiled into the loop)
                         or a shipped baseline (lookahead, geometric-se3, los-pid), each compiled into the
                         loop too (mjtrack.control.compiled)
realtime_factor:         simulated seconds per wall-clock second, closed loop
engine_us_per_step:      1e6 / engine_steps_per_s
engine_with_timers_us_per_step: the same bare loop with MuJoCo's stage timers on, as the mujoco bindings
                         leave them at import (a run turns them off: plants.engine.stage_timers_off)
law_us_per_call:         one evaluation of the compiled law as the loop calls it (kernel.law_of, its
                         constants unpacked once), timed in a compiled loop at the run's initial state
completion_us_per_step:  AUV only: mj_step with the compiled added-mass completion minus bare mj_step
plumbing_us_per_step:    what is left of a closed-loop step: closed-loop time less the engine, the
                         completion and the law (reading the state, the actuator map, checks, logging)

The two are measured alternately, several rounds, and the medians reported, so
machine noise hits both alike.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402

CASES = {"hovercraft_unicycle": ROOT / "scenarios" / "hovercraft_unicycle.toml",
         "auv_helix": ROOT / "scenarios" / "auv_helix.toml",
         "quadrotor_helix": ROOT / "scenarios" / "quadrotor_helix.toml",
         "ship_circle": ROOT / "scenarios" / "ship_circle.toml"}
#: One row per baseline controller, on the shipped case that runs it.
BASELINES = {"hovercraft_unicycle_lookahead": ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml",
             "quadrotor_helix_geometric": ROOT / "scenarios" / "quadrotor_helix_geometric.toml",
             "auv_helix_los": ROOT / "scenarios" / "auv_helix_los.toml"}


def _compiled_loops():
    """A compiled bare mj_step loop and a compiled law loop (made on first use; numba compiles in ~1 s)."""
    from numba import njit

    from mjtrack.plants import engine

    step = engine.mj_step

    @njit
    def steps(m, d, n):
        for _ in range(n):
            step(m, d)

    return steps


_STEPS = None


def engine_rate(setup, steps: int, completed: bool = False, timers: bool = False) -> float:
    """Bare mj_step from compiled code, with MuJoCo's stage timers off as a run has them (``timers``: on, as
    the mujoco bindings leave them); with ``completed``, with the added-mass completion's cfunc installed."""
    from mjtrack.plants import engine

    global _STEPS
    _STEPS = _STEPS or _compiled_loops()
    plant = runner.make_plant(setup, "mujoco")
    plant.reset(setup.qpos0, setup.qvel0)
    m, d = plant.model, plant.data
    d.ctrl[:] = 0.1
    _STEPS(m._address, d._address, 1)
    ctx = contextlib.ExitStack()
    if not timers:
        ctx.enter_context(engine.stage_timers_off())
    if completed:
        ctx.enter_context(plant.completion.stepping())
    with ctx:
        t0 = time.perf_counter()
        _STEPS(m._address, d._address, steps)
        return steps / (time.perf_counter() - t0)


def law_us(setup, calls: int = 20000) -> float:
    """Microseconds per call of the vehicle's compiled law, at the scenario's initial state."""
    from numba import njit

    kernel = setup.law.kernel
    law_of, unpack = kernel.law_of, kernel.unpack

    @njit
    def many(C, I, ref, p, R, v, w, n):
        F = unpack(C, I)
        s = 0.0
        for _ in range(n):
            s += law_of(F, ref, p, R, v, w, np.nan)[0][0]
        return s

    plant = runner.make_plant(setup, "mujoco")
    plant.reset(setup.qpos0, setup.qvel0)
    st = plant.state()
    ref = np.ascontiguousarray(setup.reference.table(np.array([0.0]))[0])
    C, I = setup.law.packed
    many(C, I, ref, st.p, st.R, st.v, st.w, 10)
    t0 = time.perf_counter()
    many(C, I, ref, st.p, st.R, st.v, st.w, calls)
    return (time.perf_counter() - t0) / calls * 1e6


def closed_loop_rate(path: Path, seconds: float) -> float:
    setup = scenario.build(scenario.load(path, [f"duration={seconds}"]))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    return result.steps / result.wall_time_s


def bench(name: str, path: Path, seconds: float, rounds: int) -> dict:
    setup = scenario.build(scenario.load(path, [f"duration={seconds}"]))
    steps = int(round(seconds / setup.timestep))
    completes = setup.added_mass == "complete"
    engine, closed, completed, timed = [], [], [], []
    for _ in range(rounds):
        engine.append(engine_rate(setup, steps))
        timed.append(engine_rate(setup, steps, timers=True))
        closed.append(closed_loop_rate(path, seconds))
        if completes:
            completed.append(engine_rate(setup, steps, completed=True))
    e, c = statistics.median(engine), statistics.median(closed)
    lw = statistics.median(law_us(setup) for _ in range(rounds)) if setup.law is not None else 0.0
    completion = 1e6 / statistics.median(completed) - 1e6 / e if completes else 0.0
    extra = {"completion_us_per_step": completion} if completes else {}
    return {
        "scenario": name,
        "controller": setup.raw["controller"]["type"],
        "timestep_s": setup.timestep,
        "integrator": setup.integrator,
        "engine_steps_per_s": e,
        "closed_loop_steps_per_s": c,
        "ratio": c / e,
        "realtime_factor": c * setup.timestep,
        "engine_us_per_step": 1e6 / e,
        "engine_with_timers_us_per_step": 1e6 / statistics.median(timed),
        "law_us_per_call": lw if setup.law is not None else None,
        "controller_and_plumbing_us_per_step": 1e6 / c - 1e6 / e,
        "plumbing_us_per_step": 1e6 / c - 1e6 / e - completion - lw / setup.control_every,
        "rounds": rounds,
        "simulated_s_per_round": seconds,
        **extra,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--case", action="append", choices=[*CASES, *BASELINES],
                   help="only this case (repeatable; default: every case)")
    args = p.parse_args()
    cases = {n: path for n, path in {**CASES, **BASELINES}.items() if not args.case or n in args.case}
    results = [bench(n, path, args.seconds, args.rounds) for n, path in cases.items()]
    out = results[0] if len(results) == 1 else {"cases": results}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for r in results:
            print(f"{r['scenario']} ({r['controller']}): engine {r['engine_steps_per_s']:.0f} steps/s, closed loop "
                  f"{r['closed_loop_steps_per_s']:.0f} steps/s, ratio {r['ratio']:.3f}, "
                  f"real-time factor {r['realtime_factor']:.2f}")


if __name__ == "__main__":
    main()
