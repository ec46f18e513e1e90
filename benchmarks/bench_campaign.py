"""Campaign throughput on one worker and on every core, measured side by side in one process.

    python benchmarks/bench_campaign.py --json [--runs N] [--duration S]

runs:                    samples in each campaign (the hovercraft paper case from random starts)
runs_per_s_1_worker:     samples per second of the sampling loop with one local worker
runs_per_s_all_workers:  the same with ``workers`` local workers (the cores available)
scaling:                 their ratio; the goal is at least 0.9 x workers
overhead_fraction:       one worker: the loop's wall time beyond the sum of the samples' own wall
                         times (dispatch, pipes, the fsynced table), as a fraction of that sum; goal <= 5 %
overhead_fraction_all_workers: the same with every worker (wall x workers against the sum)
fixed_cost_s:            per campaign, outside the loop: checking the file, loading the compiled law,
                         making the directory, the figures (paid once, whatever the sample count)
engine_steps_per_s:      bare mj_step on the same model from compiled code (bench_closed_loop.engine_rate),
                         timed just before and just after each campaign (the median of those)
per_worker_ratio:        simulated steps per second per worker, with every worker, against the mean of
                         the bare mj_step timed just before and after that campaign; the median over the
                         rounds. 1.0 would mean a campaign costs only its physics; the goal is 0.7
per_worker_ratio_1_worker: the same with one worker

The two campaigns alternate over ``--rounds`` rounds and the medians are reported.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_closed_loop import engine_rate  # noqa: E402
from mjtrack.studies import campaign
from mjtrack.inputs import scenario  # noqa: E402
from mjtrack.studies.campaign.execute import available_cores  # noqa: E402

FILE = """
name = "bench"
scenario = "hovercraft_unicycle"
samples = {runs}
seed = 1
[set]
duration = {duration}
[vary]
"initial.position" = {{ uniform = [[-5.0, -5.0], [5.0, 5.0]] }}
"initial.yaw" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}
"""


def one(path: Path, workers: int, out: Path) -> dict:
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        agg = campaign.run(campaign.load(path), str(out), workers=workers, quiet=True, force=True)
    total = time.perf_counter() - t0
    meta = json.loads((out / campaign.META).read_text())
    with open(out / "runs.csv", newline="") as f:
        walls = [float(r["wall_time_s"]) for r in csv.DictReader(f)]
    assert agg["status_counts"]["ok"] == len(walls), agg["status_counts"]
    loop = meta["loop_wall_time_s"]
    return {"rate": len(walls) / loop, "overhead": loop * workers / sum(walls) - 1.0,
            "fixed": total - loop}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--runs", type=int, default=48)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per sample (1 ms steps)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    workers = available_cores()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(FILE.format(runs=args.runs, duration=args.duration))
        one(path, 1, Path(tmp) / "warm")  # numba cache, page cache
        setup = scenario.build(scenario.load(ROOT / "scenarios" / "hovercraft_unicycle.toml",
                                             [f"duration={args.duration}"]))
        steps = int(round(args.duration / setup.timestep))
        res, engine = {1: [], workers: []}, []
        ratio = {1: [], workers: []}
        for _ in range(args.rounds):
            for w in res:
                before = engine_rate(setup, steps)
                res[w].append(one(path, w, Path(tmp) / f"w{w}"))
                after = engine_rate(setup, steps)
                engine += [before, after]
                # the campaign against the bare step timed just before and just after it: the machine's
                # speed drifts within minutes, so each campaign is set beside its own engine
                ratio[w].append(res[w][-1]["rate"] * steps / w / (0.5 * (before + after)))
    med = {w: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for w, rs in res.items()}
    e = statistics.median(engine)
    out = {
        "runs": args.runs,
        "duration_s": args.duration,
        "workers": workers,
        "runs_per_s_1_worker": med[1]["rate"],
        "runs_per_s_all_workers": med[workers]["rate"],
        "scaling": med[workers]["rate"] / med[1]["rate"],
        "overhead_fraction": med[1]["overhead"],
        "overhead_fraction_all_workers": med[workers]["overhead"],
        "fixed_cost_s": med[1]["fixed"],
        "engine_steps_per_s": e,
        "per_worker_ratio": statistics.median(ratio[workers]),
        "per_worker_ratio_1_worker": statistics.median(ratio[1]),
    }
    print(json.dumps(out, indent=2) if args.json else "\n".join(f"{k:32s} {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
