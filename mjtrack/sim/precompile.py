"""Fill numba's cache ahead of the first run: every shipped vehicle's law and loops, in parallel.

A cold cache makes the first run of each vehicle compile its law and its loop (a minute or more
each, ``docs/speed.md``). ``mjtrack compile`` does that once, for one shipped scenario of each
(vehicle, controller) pair, or for the scenarios named, in as many processes as asked, so that later runs, the test suite's
workers and a campaign's all load the compiled code instead of each compiling it again. Each
target is a few steps of that scenario on MuJoCo and, for the paper's law, on the ODE plant (its
compiled vector field): the same calls a real run makes, so the same cache entries.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from ..support import shipped
from ..inputs import tomlfile

#: Seconds simulated per target: enough for every branch of the loop to be typed, a few steps.
DURATION = "duration=0.01"


def targets() -> list[Path]:
    """One shipped scenario for each (vehicle, controller type) pair the shipped scenarios hold."""
    seen, out = set(), []
    for path in sorted(shipped.scenarios_dir().glob("*.toml")):
        raw = tomlfile.read_toml(path, "scenario")[0]
        key = (raw.get("vehicle"), raw.get("controller", {}).get("type"))
        if None not in key and key not in seen:
            seen.add(key)
            out.append(path)
    return out


def compile_target(path: Path) -> tuple[str, float]:
    """Run the scenario file ``path`` for a few steps on each plant it compiles code for: (its name, seconds)."""
    from . import runner
    from ..inputs import scenario

    t0 = time.perf_counter()
    setup = scenario.build(scenario.load(path, [DURATION]))
    for plant in ("mujoco", "ode") if setup.law is not None else ("mujoco",):
        runner.run(setup, runner.make_plant(setup, plant))
    return path.stem, time.perf_counter() - t0


def compile_all(jobs: int, paths: list[Path], report=None) -> list[tuple[str, float]]:
    """``compile_target`` for each of ``paths`` (``targets()``, say), ``jobs`` at a time, in fresh processes
    (spawned, not forked, and killed with this one); ``report(name, seconds)`` as each ends."""
    import os

    from ..support._children import die_with

    done = []
    pool = ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=get_context("spawn"),
                               initializer=die_with, initargs=(os.getpid(),))
    try:
        for future in as_completed([pool.submit(compile_target, path) for path in paths]):
            done.append(future.result())
            if report is not None:
                report(*done[-1])
    except BaseException:  # an interrupt, or a target that failed: no child compiles on without us
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return done
