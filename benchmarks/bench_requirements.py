"""What judging an STL requirement costs, against the run it judges, side by side in one process.

    python benchmarks/bench_requirements.py --json

A 150 s ``hovercraft_unicycle`` run (its log at the default 50 Hz: 7,502 rows) is simulated once;
then each formula below is judged on that log by ``mjtrack.verdict.requirements.evaluate`` (rtamt's
dense-time monitor, as mjtrack uses it) and by rtamt's discrete-time monitor on the same samples,
several rounds, medians reported. What to compare is the ratio to the run's own wall time.

run_s:                      the simulation, ``runner.run`` end to end (the law compiled already)
<name>.dense_s, .discrete_s: one evaluation of the formula on the log
<name>.dense_over_run:       dense_s / run_s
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

from mjtrack.verdict import requirements
from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402

FORMULAS = {"settles": "eventually[0:60] always[0:40] (err <= 0.5)",
            "effort": "always (abs(u2[0]) <= 20000)",
            "envelope": "always (err <= envelope)"}


def _discrete(req, t, data, dt):
    rtamt = requirements._rtamt()
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for s in req.signals:
        spec.declare_var(requirements._rtamt_name(s), "float")
    spec.set_sampling_period(dt, "s", 0.1)
    spec.spec = req.text
    spec.parse()
    return spec.evaluate({"time": list(t), **{requirements._rtamt_name(s): list(x) for s, x in data.items()}})[0][1]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true")
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    raw = scenario.load(ROOT / "scenarios" / "hovercraft_unicycle.toml", ["duration=150"])
    setup = scenario.build(raw)
    runner.run(setup, runner.make_plant(setup, "mujoco"))  # compile and warm
    t0 = time.perf_counter()
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
    run_s = time.perf_counter() - t0
    reqs = requirements.parse_table(FORMULAS, setup.signals)
    t = result.column("t")
    dt = setup.log_every * setup.timestep
    on_grid = np.abs(t / dt - np.round(t / dt)) < 1e-9  # the discrete monitor needs a uniform grid
    out = {"run_s": run_s, "log_rows": int(len(t))}
    for name, req in reqs.items():
        dense, discrete = [], []
        data = {s: requirements._series(result, result.theorem1, setup.signals[s])[on_grid] for s in req.signals}
        for _ in range(args.rounds):
            a = time.perf_counter()
            requirements.evaluate({name: req}, result, result.theorem1, setup.signals)
            b = time.perf_counter()
            _discrete(req, t[on_grid], data, dt)
            dense.append(b - a)
            discrete.append(time.perf_counter() - b)
        out[name] = {"dense_s": statistics.median(dense), "discrete_s": statistics.median(discrete),
                     "dense_over_run": statistics.median(dense) / run_s}
    print(json.dumps(out, indent=2) if args.json else out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
