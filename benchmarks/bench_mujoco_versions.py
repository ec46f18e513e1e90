"""Two MuJoCo versions side by side: bare mj_step and the closed loop of the four vehicles, alternated.

    python benchmarks/bench_mujoco_versions.py --python-a /path/to/venv-a/bin/python \
        --python-b /path/to/venv-b/bin/python --rounds 4 --json

Each interpreter runs ``bench_closed_loop.py --json`` on this checkout, one after the other, for
``--rounds`` rounds (a, b, a, b, ...), so that the machine's drift hits both alike; the first round of each
only fills numba's cache and is dropped. Reported per case, for each version: the medians of
``engine_steps_per_s`` and ``closed_loop_steps_per_s`` over the kept rounds, and the ratios b / a of both
(above 1: version b is faster). Each interpreter must see this checkout's mjtrack (PYTHONPATH is set to
it) and its own mujoco; the versions are read from each.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench_closed_loop.py"
CASES = ("hovercraft_unicycle", "auv_helix", "quadrotor_helix", "ship_circle")


def _version(python: str) -> str:
    return subprocess.run([python, "-c", "import mujoco; print(mujoco.__version__)"], capture_output=True,
                          text=True, check=True).stdout.strip()


def _once(python: str, seconds: float) -> dict:
    """One round of bench_closed_loop.py under ``python``: case -> its row."""
    argv = [python, str(BENCH), "--json", "--rounds", "1", "--seconds", str(seconds)]
    for case in CASES:
        argv += ["--case", case]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(argv, capture_output=True, text=True, env=env, check=True).stdout
    return {r["scenario"]: r for r in json.loads(out)["cases"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python-a", required=True, help="the interpreter of version a (the pinned one)")
    ap.add_argument("--python-b", required=True, help="the interpreter of version b (the candidate)")
    ap.add_argument("--rounds", type=int, default=4, help="rounds per version, the first dropped (default 4)")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per case per round")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.rounds < 2:
        ap.error("--rounds must be at least 2: the first round of each version only compiles")
    pythons = {"a": args.python_a, "b": args.python_b}
    versions = {k: _version(p) for k, p in pythons.items()}
    runs: dict[str, list[dict]] = {"a": [], "b": []}
    for r in range(args.rounds):
        for k in ("a", "b"):
            got = _once(pythons[k], args.seconds)
            if r:  # round 0 compiles
                runs[k].append(got)
            print(f"round {r} {k} (mujoco {versions[k]}) done", file=sys.stderr, flush=True)
    table = {}
    for case in CASES:
        row = {}
        for k in ("a", "b"):
            for field in ("engine_steps_per_s", "closed_loop_steps_per_s"):
                row[f"{field}_{k}"] = statistics.median(run[case][field] for run in runs[k])
        for field in ("engine_steps_per_s", "closed_loop_steps_per_s"):
            row[f"{field}_b_over_a"] = row[f"{field}_b"] / row[f"{field}_a"]
        table[case] = row
    record = {"mujoco_a": versions["a"], "mujoco_b": versions["b"], "rounds_kept": args.rounds - 1,
              "seconds": args.seconds, "cases": table}
    if args.json:
        print(json.dumps(record, indent=1))
    else:
        print(f"mujoco b = {versions['b']} over a = {versions['a']} ({args.rounds - 1} rounds kept each)")
        for case, row in table.items():
            print(f"{case:22s} engine {row['engine_steps_per_s_b_over_a']:.3f}  closed loop "
                  f"{row['closed_loop_steps_per_s_b_over_a']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
