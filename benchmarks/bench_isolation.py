"""What running a user's controller in its own process costs, side by side in one process.

    python benchmarks/bench_isolation.py --json

A ``controller.type = "python"`` controller's run goes on in a forked child by default
(``mjtrack/control/isolate.py``); ``controller.isolation = "none"`` runs it in mjtrack's own process.
Both run ``hovercraft_unicycle_lookahead``'s vehicle and reference under the same trivial
controller (``Hold`` below), alternately, several rounds; the medians are reported. Times are
``runner.run`` end to end as the caller sees it (the fork, the child's run, its Result sent back).

steps_per_s_process, steps_per_s_none: simulated steps per wall-clock second (1 kHz control)
ratio:                                 process / none
overhead_ms_per_run:                   the extra wall time of one isolated run, from the two medians
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from mjtrack import runner, scenario  # noqa: E402


class Hold:
    """u = [u1, 0] at every call: the controller costs nothing, so the difference is the isolation."""

    def __init__(self, u1=0.3):
        self.u = np.array([u1, 0.0])

    def reset(self):
        pass

    def compute(self, t, p, R, v, w, ref, model):
        return self.u


def _setup(isolation: str, duration: float):
    raw = scenario.load(ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml",
                        [f"duration={duration}", 'controller={type="python", target="bench_isolation:Hold", '
                                                 f'isolation="{isolation}"}}'])
    return scenario.build(raw)


def _rate(isolation: str, duration: float) -> float:
    setup = _setup(isolation, duration)
    plant = runner.make_plant(setup, "mujoco")
    t0 = time.perf_counter()
    res = runner.run(setup, plant)
    wall = time.perf_counter() - t0
    assert res.status == "ok", res.message
    return res.steps / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    _rate("process", 0.01), _rate("none", 0.01)  # compile and import, off the clock
    rates = {"process": [], "none": []}
    for _ in range(args.rounds):
        for iso in rates:
            rates[iso].append(_rate(iso, args.duration))
    p, n = statistics.median(rates["process"]), statistics.median(rates["none"])
    steps = round(args.duration / 1e-3)
    out = {"steps_per_s_process": p, "steps_per_s_none": n, "ratio": p / n,
           "overhead_ms_per_run": (steps / p - steps / n) * 1e3, "rounds": args.rounds, "duration_s": args.duration}
    print(json.dumps(out, indent=2) if args.json else
          f"isolated {p:.0f} steps/s, in-process {n:.0f}: ratio {p / n:.3f}, {out['overhead_ms_per_run']:.1f} ms per run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
