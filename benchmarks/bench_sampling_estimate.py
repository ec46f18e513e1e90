"""The pre-run sampling estimate's cost against the run it advises, side by side in one process.

    python benchmarks/bench_sampling_estimate.py --json

For each scenario (a shipped one per vehicle, and issue 42's REMUS-sized AUV of tests/data/onestep/), after
one warm-up of each (numba's compile and caches out of the way), ``--rounds`` rounds alternate:

run_s:        ``mjtrack.sim.runner.run`` of the scenario as shipped (its duration), on MuJoCo
estimate_s:   ``mjtrack.sim.sampling.sampling_estimate`` (the one-step map, with the continuous
              estimate it keeps beside it), what ``mjtrack run`` computes before every run
continuous_s: ``continuous_estimate`` alone (the heuristic it replaced), for scale
short_s:      ``mjtrack.run`` of the scenario cut to ``--short`` seconds (10 by default): a short run as the
              API makes it, building, estimating and simulating (the CLI adds Python's start, its imports and
              the results' writing, about 2 s more)

and the medians are reported with ``estimate_over_run``, ``estimate_over_short`` (issue 42: under 0.10 of
a short run) and ``continuous_over_run``. Ratios, not seconds, are the result: the machines drift twofold.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENARIOS = ("scenarios/hovercraft_unicycle.toml", "scenarios/quadrotor_helix.toml", "scenarios/ship_circle.toml",
             "scenarios/auv_helix.toml", "tests/data/onestep/remus_helix.toml")


def main() -> None:
    from mjtrack.inputs import scenario
    from mjtrack.sim.runner import make_plant, run
    from mjtrack.sim.sampling import sampling_estimate
    from mjtrack.verdict.analysis import continuous_estimate
    from mjtrack import run as api_run

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--short", type=float, default=10.0, help="the short run's duration (s)")
    args = p.parse_args()
    out = {}
    for name in SCENARIOS:
        setup = scenario.build(scenario.load(ROOT / name))
        jobs = {"run_s": lambda: run(setup, make_plant(setup, "mujoco")), "estimate_s": lambda: sampling_estimate(setup),
                "continuous_s": lambda: continuous_estimate(setup),
                "short_s": lambda: api_run(str(ROOT / name), set={"duration": min(args.short, setup.duration)})}
        times = {k: [] for k in jobs}
        for r in range(args.rounds + 1):
            for k, job in jobs.items():
                t0 = time.perf_counter()
                job()
                if r:  # round 0 is the warm-up
                    times[k].append(time.perf_counter() - t0)
        med = {k: statistics.median(v) for k, v in times.items()}
        med["estimate_over_run"] = med["estimate_s"] / med["run_s"]
        med["continuous_over_run"] = med["continuous_s"] / med["run_s"]
        med["estimate_over_short"] = med["estimate_s"] / med["short_s"]
        out[Path(name).stem] = med
        if not args.json:
            print(Path(name).stem, {k: round(v, 4) for k, v in med.items()}, flush=True)
    if args.json:
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
