"""A margins search's throughput against a campaign's on the same runs, side by side in one process.

    python benchmarks/bench_margins.py --json [--rounds N] [--duration S] [--file NAME]

The margins search (default: the shipped hover_margins_model, its runs shortened to --duration)
runs in stages, every open level of every direction in one round; the campaign runs the very same
points (the search's evaluations.csv, each row's values and sample number) in one batch, through
the campaign's own session, executor and table. Both use every core.

runs:                    simulations of the search (and so of the campaign)
margins_runs_per_s:      the search's simulations over its loop's wall time (the stages, rounds and brackets)
campaign_runs_per_s:     the same runs over the campaign loop's wall time
ratio:                   margins / campaign, the median over the rounds; the goal is at least 0.9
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

from mjtrack.studies import margins  # noqa: E402
from mjtrack.studies.campaign import open_session  # noqa: E402
from mjtrack.studies.campaign.execute import available_cores  # noqa: E402
from mjtrack.studies.falsify.search import row_values  # noqa: E402
from mjtrack.support.shipped import campaigns_dir, find  # noqa: E402


def search(name: str, duration: float, out: Path) -> tuple[float, list[tuple[int, dict]]]:
    """The margins search's loop rate, and its runs as (sample, values)."""
    m = margins.load(find(name, campaigns_dir()), overrides=[f"duration={duration}"])
    with contextlib.redirect_stdout(io.StringIO()):
        rec = margins.run(m, str(out), quiet=True, force=True, figures=False, report=False)
    loop = json.loads((out / "campaign-meta.json").read_text())["loop_wall_time_s"]
    with open(out / "evaluations.csv", newline="") as f:
        tasks = [(int(r["sample"]), row_values(m.camp, r)) for r in csv.DictReader(f)]
    assert len(tasks) == rec["simulated"]
    return len(tasks) / loop, tasks, m


def campaign(m, tasks: list, out: Path) -> float:
    """The same runs as one campaign batch: open_session, the executor, the table, as ``campaign.run``."""
    ses = open_session(m.camp, str(out), workers=None, scheduler=None, resume=False, keep_logs=False, force=True)
    try:
        t0 = time.perf_counter()
        ses.executor.run(list(tasks), ses.store.append)
        loop = time.perf_counter() - t0
    finally:
        ses.close()
    return len(tasks) / loop


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--file", default="hover_margins_model")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    res = {"margins": [], "campaign": []}
    with tempfile.TemporaryDirectory() as tmp:
        search(args.file, args.duration, Path(tmp) / "warm")  # numba's cache, the page cache
        for k in range(args.rounds):  # alternated: these machines drift by 2x within minutes
            rate, tasks, m = search(args.file, args.duration, Path(tmp) / f"m{k}")
            res["margins"].append(rate)
            res["campaign"].append(campaign(m, tasks, Path(tmp) / f"c{k}"))
    ratios = [a / b for a, b in zip(res["margins"], res["campaign"])]
    out = {"file": args.file, "duration_s": args.duration, "workers": available_cores(), "runs": len(tasks),
           "margins_runs_per_s": statistics.median(res["margins"]),
           "campaign_runs_per_s": statistics.median(res["campaign"]),
           "ratio": statistics.median(ratios), "ratios": ratios}
    print(json.dumps(out, indent=2) if args.json else "\n".join(f"{k:24s} {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
