"""Start-up time of ``mjtrack run``: the first run on a machine (cold) and every later one (warm).

    python benchmarks/bench_startup.py --json

cold_s:  wall time of ``mjtrack run SCENARIO --set duration=1.0`` with an empty cache
         (XDG_CACHE_HOME pointed at a fresh directory: numba compiles the vehicle's law and loop)
warm_s:  the same command again, the median of ``--rounds`` runs, with that cache filled
warm_no_figures_s: the same with ``--no-figures`` (matplotlib is then never imported), for scale
import_s: ``python -c "import mjtrack.cli"`` alone, for scale (median)

Each is a fresh process, as a user's command is; the scenario's own run time is part of
both (1 s of simulated time, about 0.02 s of wall time).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--scenario", default="scenarios/hovercraft_unicycle.toml")
    p.add_argument("--rounds", type=int, default=5, help="warm runs (the median is reported)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="mjtrack-startup-") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env["XDG_CACHE_HOME"] = str(Path(tmp) / "cache")
        run = [sys.executable, "-m", "mjtrack", "run", args.scenario, "--set", "duration=1.0", "--out",
               str(Path(tmp) / "run"), "--force", "--quiet"]
        cold = _timed(run, env)
        warm, bare = [], []
        for _ in range(args.rounds):  # alternated, so machine noise hits both alike
            warm.append(_timed(run, env))
            bare.append(_timed([*run, "--no-figures"], env))
        imports = [_timed([sys.executable, "-c", "import mjtrack.cli"], env) for _ in range(args.rounds)]
    out = {"scenario": args.scenario, "cold_s": cold, "warm_s": statistics.median(warm), "warm_min_s": min(warm),
           "warm_max_s": max(warm), "warm_no_figures_s": statistics.median(bare),
           "import_s": statistics.median(imports), "rounds": args.rounds}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"cold {cold:.1f} s, warm {out['warm_s']:.2f} s (min {min(warm):.2f}, max {max(warm):.2f}), "
              f"import {out['import_s']:.2f} s")


if __name__ == "__main__":
    main()
