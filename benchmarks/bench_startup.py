"""Start-up time of ``mjtrack run``: the first run on a machine (cold) and every later one (warm).

    python benchmarks/bench_startup.py --json

cold_s:  wall time of ``mjtrack run SCENARIO --set duration=1.0`` with an empty cache
         (XDG_CACHE_HOME pointed at a fresh directory: numba compiles the vehicle's law and loop)
warm_s:  the same command again, the median of ``--rounds`` runs, with that cache filled
warm_no_figures_s: the same with ``--no-figures`` (matplotlib is then never imported), for scale
import_s: ``python -c "import mjtrack.cli"`` alone, for scale (median)
floor_s: ``python -c "import numpy, mujoco"`` (median), what no mjtrack command can beat
numba_floor_s: the same, then numba imported and one trivial function loaded from numba's on-disk
         cache and called (median): what no command that runs compiled code can beat (numba's
         start-up, its registries' import of scipy.linalg among it)
list_cold_s: ``mjtrack list`` with an empty cache, a newcomer's first command after the install
first_cold_s, first_warm_s: the README's first command (``mjtrack run scenarios/hovercraft_unicycle.toml
         --out DIR``, 150 s of simulated time and the figures) on an empty cache, then again
first_compile_s: the compile time that cold run reported (summary.json's ``compile_time_s``)
*_over_*: the ratios issue 22 sets goals on (warm_s / floor_s <= 2.5, first_cold_s / first_warm_s <= 2,
         list_cold_s / floor_s <= 2), each from numbers measured in this one run; and
         numba_floor_over_floor, the part of warm_s / floor_s that numba alone takes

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
        list_cold = _timed([sys.executable, "-m", "mjtrack", "list"], env)
        run = [sys.executable, "-m", "mjtrack", "run", args.scenario, "--set", "duration=1.0", "--out",
               str(Path(tmp) / "run"), "--force", "--quiet"]
        cold = _timed(run, env)
        trivial = Path(tmp) / "numba_floor.py"
        trivial.write_text("import numba\n\n\n@numba.njit(cache=True)\ndef one(x):\n    return x + 1.0\n")
        numba_run = [sys.executable, "-c", f"import sys; sys.path.insert(0, {tmp!r}); import numpy, mujoco; "
                     "import numba_floor; numba_floor.one(1.0)"]
        _timed(numba_run, env)  # compiles it into its cache
        warm, bare, floor, numba_floor = [], [], [], []
        for _ in range(args.rounds):  # alternated, so machine noise hits all alike
            warm.append(_timed(run, env))
            bare.append(_timed([*run, "--no-figures"], env))
            floor.append(_timed([sys.executable, "-c", "import numpy, mujoco"], env))
            numba_floor.append(_timed(numba_run, env))
        imports = [_timed([sys.executable, "-c", "import mjtrack.cli"], env) for _ in range(args.rounds)]
        first_env = {**env, "XDG_CACHE_HOME": str(Path(tmp) / "cache-first")}
        first = [sys.executable, "-m", "mjtrack", "run", "scenarios/hovercraft_unicycle.toml", "--out",
                 str(Path(tmp) / "h1"), "--force", "--quiet"]
        first_cold = _timed(first, first_env)
        first_compile = json.loads((Path(tmp) / "h1" / "summary.json").read_text())["compile_time_s"]
        first_warm = _timed(first, first_env)
    floor_s = statistics.median(floor)
    out = {"scenario": args.scenario, "cold_s": cold, "warm_s": statistics.median(warm), "warm_min_s": min(warm),
           "warm_max_s": max(warm), "warm_no_figures_s": statistics.median(bare),
           "import_s": statistics.median(imports), "floor_s": floor_s,
           "numba_floor_s": statistics.median(numba_floor), "list_cold_s": list_cold,
           "first_cold_s": first_cold, "first_warm_s": first_warm, "first_compile_s": first_compile,
           "rounds": args.rounds}
    out.update(warm_over_floor=out["warm_s"] / floor_s, first_cold_over_first_warm=first_cold / first_warm,
               list_cold_over_floor=list_cold / floor_s, numba_floor_over_floor=out["numba_floor_s"] / floor_s)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"cold {cold:.1f} s, warm {out['warm_s']:.2f} s (min {min(warm):.2f}, max {max(warm):.2f}), "
              f"import {out['import_s']:.2f} s, floor {floor_s:.2f} s (with numba {out['numba_floor_s']:.2f} s), "
              f"cold list {list_cold:.2f} s, "
              f"first command {first_cold:.1f} s cold ({first_compile:.1f} s compiling), {first_warm:.1f} s warm")


if __name__ == "__main__":
    main()
