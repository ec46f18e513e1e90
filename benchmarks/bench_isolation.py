"""What running a user's controller in its own process costs, side by side in one process.

    python benchmarks/bench_isolation.py --json

A ``controller.type = "python"`` controller lives in a forked child by default
(``mjtrack/control/isolate.py``): the plant, the verdict and the log stay in mjtrack's process,
which sends the child the measured state at every control step and reads u back (a pipe's round
trip and memory the two share). ``controller.isolation = "none"`` runs it in mjtrack's own process.
Two controllers that cost almost nothing, so that the difference is the isolation: ``Hold`` (Python
evaluates its ``compute``) and ``HoldCompiled`` (its numba ``kernel``: in-process, the compiled
loop calls it without Python). Each runs ``hovercraft_unicycle_lookahead``'s vehicle and reference
(1 kHz control) in both modes, alternately, several rounds; the medians are reported. Times are
``runner.run`` end to end as the caller sees it (the fork, the child's build, every round trip).

per controller:
steps_per_s_process, steps_per_s_none:  simulated steps per wall-clock second
ratio:                                  process / none
overhead_us_per_control_step:           the extra wall time of one control step, from the two medians
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402


class Hold:
    """u = [u1, 0] at every call: the controller costs nothing, so the difference is the isolation."""

    def __init__(self, u1=0.3):
        self.u = np.array([u1, 0.0])

    def reset(self):
        pass

    def compute(self, t, p, R, v, w, ref, model):
        return self.u


@njit(cache=True)
def step(kind, P, X, t, ref, p, R, v, w):
    u = np.zeros(2)
    u[0] = P[0]
    return u


class HoldCompiled(Hold):
    """``Hold`` with a compiled step (``mjtrack.control.protocol.kernel``)."""

    def kernel(self, model, ref0):
        return __name__, np.array([self.u[0]]), np.zeros(1)


def _setup(target: str, isolation: str, duration: float):
    raw = scenario.load(ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml",
                        [f"duration={duration}", f'controller={{type="python", target="bench_isolation:{target}", '
                                                 f'isolation="{isolation}"}}'])
    return scenario.build(raw)


def _rate(target: str, isolation: str, duration: float) -> tuple[float, int]:
    setup = _setup(target, isolation, duration)
    plant = runner.make_plant(setup, "mujoco")
    t0 = time.perf_counter()
    res = runner.run(setup, plant)
    wall = time.perf_counter() - t0
    assert res.status == "ok", res.message
    return res.steps / wall, res.steps // setup.control_every


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    out = {"rounds": args.rounds, "duration_s": args.duration}
    for target in ("Hold", "HoldCompiled"):
        for iso in ("process", "none"):
            _rate(target, iso, 0.01)  # compile and import, off the clock
        rates, controls = {"process": [], "none": []}, 0
        for _ in range(args.rounds):
            for iso in rates:
                rate, controls = _rate(target, iso, args.duration)
                rates[iso].append(rate)
        p, n = statistics.median(rates["process"]), statistics.median(rates["none"])
        steps = round(args.duration / 1e-3)
        out[target] = {"steps_per_s_process": p, "steps_per_s_none": n, "ratio": p / n,
                       "overhead_us_per_control_step": (steps / p - steps / n) / max(controls, 1) * 1e6}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for target in ("Hold", "HoldCompiled"):
            o = out[target]
            print(f"{target}: isolated {o['steps_per_s_process']:.0f} steps/s, in-process {o['steps_per_s_none']:.0f}: "
                  f"ratio {o['ratio']:.3f}, {o['overhead_us_per_control_step']:.1f} us per control step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
