"""Ground truth of a falsification problem: its objective's robustness over a dense cover of its box.

    python benchmarks/falsification/truth.py corner --grid 41          # every cell centre of a 41^d grid
    python benchmarks/falsification/truth.py many_keys --sobol 4096    # scrambled Sobol points (d > 3)
    python benchmarks/falsification/truth.py lattice --lattice         # every combination of choice keys

Each point of the unit cube is mapped by the falsification's own ``Space`` and run by the
campaign's own executor on the problem's plant, exactly as a trial would run it. The record
(``truth/NAME.json``) gives the failing set's share of the box (the fraction of points whose
robustness is < 0: the midpoint rule on a grid, a quasi-Monte Carlo estimate on Sobol points, with
a Clopper-Pearson 95 % interval either way), the smallest robustness and where, the status counts,
and the command that made it. Every point is kept, so a figure or a second look needs no rerun.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROBLEMS = HERE / "problems"


def problem_path(name: str) -> Path:
    path = Path(name)
    return path if path.suffix == ".toml" else PROBLEMS / f"{name}.toml"


def cover(f, grid: int | None, sobol: int | None, lattice: bool, seed: int = 0) -> tuple[np.ndarray, str]:
    """The cube's points to evaluate, and how they were chosen."""
    d = f.space.dim
    if lattice:  # choice keys on their own values (cell centres), any other coordinate at grid cell centres
        axes = []
        for key, dist, sl in zip(f.space.keys, f.space.dists, f.space.slices):
            if dist.kind != "choice":
                raise SystemExit(f"truth.py: --lattice covers choice keys only; {key} is {dist.kind}")
            axes.append((np.arange(len(dist.params)) + 0.5) / len(dist.params))
        return np.array(list(itertools.product(*axes))), f"lattice ({' x '.join(str(len(a)) for a in axes)})"
    if grid is not None:
        axis = (np.arange(grid) + 0.5) / grid
        return np.array(list(itertools.product(*[axis] * d))), f"grid {grid}^{d} (cell centres)"
    from scipy.stats import qmc

    return qmc.Sobol(d, scramble=True, seed=seed).random(sobol), f"scrambled Sobol, {sobol} points (seed {seed})"


def evaluate(f, points: np.ndarray, workers: int | None = None) -> list[dict]:
    """Each point's robustness and status, run as a trial would run it (sample k seeds its sensor noise)."""
    from mjtrack.studies.campaign.execute import LocalExecutor, available_cores, warm_up
    from mjtrack.studies.falsify.search import robustness

    warm_up(f.camp)
    ex = LocalExecutor(f.camp, workers or available_cores(), None)
    tasks = [(k, f.space.values(x)) for k, x in enumerate(points)]
    rows: dict[int, dict] = {}

    def on_done(out):
        rows[out.sample] = {"robustness": robustness(f.objective, out.row), "status": out.row["status"]}

    try:
        ex.run(tasks, on_done)
    finally:
        ex.close()
    return [rows[k] for k in range(len(points))]


def summarize(f, points: np.ndarray, rows: list[dict], how: str, command: str, wall: float) -> dict:
    from scipy.stats import binomtest

    r = np.array([row["robustness"] for row in rows], dtype=float)
    judged = np.isfinite(r)
    bad = int(np.sum(r[judged] < 0))
    n = int(judged.sum())
    ci = binomtest(bad, n).proportion_ci(method="exact") if n else None
    k = int(np.nanargmin(r)) if judged.any() else None
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    return {"problem": f.camp.name, "objective": f.objective, "plant": f.camp.plant, "cover": how,
            "points": len(points), "judged": n, "violations": bad,
            "failing_share": bad / n if n else None,
            "failing_share_ci95": None if ci is None else [ci.low, ci.high],
            "robustness_min": None if k is None else float(r[k]),
            "argmin": None if k is None else {"cube": [float(v) for v in points[k]],
                                               "values": f.space.values(points[k])},
            "status_counts": statuses, "command": command, "wall_time_s": round(wall, 1),
            "cube": [[float(v) for v in x] for x in points],
            "robustness": [None if not math.isfinite(v) else float(v) for v in r]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("problem", help="a name in problems/ or a falsification file")
    how = ap.add_mutually_exclusive_group(required=True)
    how.add_argument("--grid", type=int, help="points per coordinate (cell centres)")
    how.add_argument("--sobol", type=int, help="scrambled Sobol points")
    how.add_argument("--lattice", action="store_true", help="choice keys on their own values (every key a choice)")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    ap.add_argument("--out", help="default: truth/NAME.json beside this file")
    args = ap.parse_args(argv)

    from mjtrack.studies.falsify.spec import load

    path = problem_path(args.problem)
    f = load(path, overrides=args.overrides)
    points, how_ = cover(f, args.grid, args.sobol, args.lattice)
    t0 = time.perf_counter()
    rows = evaluate(f, points, args.workers)
    wall = time.perf_counter() - t0
    command = "python benchmarks/falsification/truth.py " + " ".join(argv if argv is not None else sys.argv[1:])
    rec = summarize(f, points, rows, how_, command, wall)
    out = Path(args.out) if args.out else HERE / "truth" / f"{f.camp.name}.json"
    out.write_text(json.dumps(rec) + "\n")
    share = rec["failing_share"]
    print(f"{f.camp.name}: {rec['violations']} of {rec['judged']} points violate {f.objective} "
          f"(share {share:.4f}, 95 % CI {rec['failing_share_ci95'][0]:.4f}-{rec['failing_share_ci95'][1]:.4f}); "
          f"smallest robustness {rec['robustness_min']:.4g} at {rec['argmin']['values']}; {rec['status_counts']}; "
          f"{wall:.0f} s -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
