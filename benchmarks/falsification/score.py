"""Score every optimizer on the falsification suite, as ARCH-COMP's falsification track does.

    python benchmarks/falsification/score.py                         # every problem, every optimizer
    python benchmarks/falsification/score.py --problems corner,slab --optimizers random,bipop
    python benchmarks/falsification/score.py --table                 # print the table of results.json
    python benchmarks/falsification/score.py --set heldout --optimizers random,sobol-cmaes   # the held-out problems

Each (problem, optimizer) is ``mjtrack falsify`` itself (``mjtrack.studies.falsify.search.run``) on the
problem file with ``--optimizer``: its trials, budget and seeds are the file's, so every optimizer
sees the same trials. The record of each goes into ``results.json`` beside this file (merged with
what is there): the falsification rate over the trials, the mean and median simulations of the
successful trials, the budget, the smallest robustness and the wall time. ``--table`` prints the
docs' table from it, with each problem's failing share from ``truth/NAME.json``, and the goal:
the default falsifies at least 8 of 10 trials wherever random falsifies at most 4 of 10.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The problem sets: the suite the default is chosen on, and problems built apart from that choice, by
#: someone who did not know it, to measure it on cases it was not tuned on. Each: its folder of files,
#: its truth/ folder and its results file.
SETS = {"suite": (HERE / "problems", HERE / "truth", HERE / "results.json"),
        "heldout": (HERE / "heldout", HERE / "heldout" / "truth", HERE / "heldout" / "results.json")}
SET = "suite"


def problems() -> list[str]:
    return sorted(p.stem for p in SETS[SET][0].glob("*.toml"))


def score(problem: str, optimizer: str, workers: int | None) -> dict:
    from mjtrack.studies.falsify import search
    from mjtrack.studies.falsify.spec import load

    f = load(SETS[SET][0] / f"{problem}.toml", optimizer=optimizer)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = search.run(f, str(Path(tmp) / "fz"), workers=workers, quiet=True, figures=False, report=False)
        wall = time.perf_counter() - t0
    return {"problem": problem, "optimizer": optimizer, "budget": res["budget"], "trials": res["trials"],
            "population": res["population"], "dimension": res["search_dimension"],
            "falsified_trials": res["falsified_trials"], "simulations_mean": res["simulations_mean"],
            "simulations_median": res["simulations_median"], "robustness_min": res["robustness_min"],
            "simulated": res["simulated"], "status_counts": res["status_counts"], "wall_time_s": round(wall, 1),
            "per_trial_simulations": [t["simulations"] if t["falsified"] else None for t in res["per_trial"]]}


def load_results() -> dict:
    path = SETS[SET][2]
    return json.loads(path.read_text()) if path.exists() else {"scores": {}}


def truth(problem: str) -> dict | None:
    p = SETS[SET][1] / f"{problem}.json"
    return json.loads(p.read_text()) if p.exists() else None


def table(results: dict, optimizers: list[str], default: str) -> str:
    """The docs' table: a row per problem, a column per optimizer ("falsified / mean / median sims")."""
    head = "| problem | d | failing share (truth) | budget | " + " | ".join(
        f"**{o}**" if o == default else o for o in optimizers) + " |"
    lines = [head, "|" + "---|" * (4 + len(optimizers))]
    for p in problems():
        t = truth(p)
        share = "-" if t is None else (f"{t['failing_share']:.2%} ({t['cover']})" if t["violations"] else
                                       f"none found ({t['cover']})")
        cells, dim, budget = [], "?", "?"
        for o in optimizers:
            s = results["scores"].get(f"{p}/{o}")
            if s is None:
                cells.append("-")
                continue
            dim, budget = s["dimension"], s["budget"]
            sims = ("" if s["simulations_mean"] is None else
                    f" / {s['simulations_mean']:.1f} / {s['simulations_median']:g}")
            cells.append(f"{s['falsified_trials']}/{s['trials']}{sims}")
        lines.append(f"| `{p}` | {dim} | {share} | {budget} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def goal(results: dict, default: str) -> list[str]:
    """The problems where random falsifies at most 4 of 10 and ``default`` fewer than 8 of 10."""
    misses = []
    for p in problems():
        r, d = results["scores"].get(f"{p}/random"), results["scores"].get(f"{p}/{default}")
        if r is None or d is None:
            continue
        if r["falsified_trials"] <= 0.4 * r["trials"] and d["falsified_trials"] < 0.8 * d["trials"]:
            t = truth(p)
            if t is None or t["violations"]:  # a problem with no violation has nothing to find
                misses.append(p)
    return misses


def main(argv: list[str] | None = None) -> int:
    from mjtrack.studies.falsify.optimizers import DEFAULT, OPTIMIZERS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="suite", choices=list(SETS), dest="which",
                    help="the problem set: the suite (problems/) or the held-out problems (heldout/)")
    ap.add_argument("--problems", default=None, help="comma-separated names (default: every problem of the set)")
    ap.add_argument("--optimizers", default=",".join(OPTIMIZERS))
    ap.add_argument("--workers", type=int)
    ap.add_argument("--table", action="store_true", help="print the table of results.json and stop")
    ap.add_argument("--default", default=DEFAULT, help="the optimizer the goal is checked for")
    args = ap.parse_args(argv)
    global SET
    SET = args.which
    opts = args.optimizers.split(",")
    results = load_results()
    if not args.table:
        for p in (args.problems.split(",") if args.problems else problems()):
            for o in opts:
                s = score(p, o, args.workers)
                s["command"] = f"python benchmarks/falsification/score.py --set {SET} --problems {p} --optimizers {o}"
                results = load_results()  # another scorer may have added rows meanwhile
                results["scores"][f"{p}/{o}"] = s
                SETS[SET][2].write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
                print(f"{p:12s} {o:14s} {s['falsified_trials']}/{s['trials']} "
                      f"mean {s['simulations_mean']} median {s['simulations_median']} "
                      f"rmin {s['robustness_min']} {s['wall_time_s']} s", flush=True)
    print(table(results, [o for o in OPTIMIZERS if any(k.endswith(f"/{o}") for k in results["scores"])], args.default))
    misses = goal(results, args.default)
    print(f"goal ({args.default} >= 8/10 wherever random <= 4/10): "
          + ("met" if not misses else f"missed on {', '.join(misses)}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
