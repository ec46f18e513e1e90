"""The one-step map's predicted largest control period against the measured one (docs/sampling.md's table).

    python docs/tools/onestep_margins.py                 # measure (or resume) every case into docs/tools/onestep-margins.json
    python docs/tools/onestep_margins.py --table         # print docs/sampling.md's table from that file

Cases: every shipped scenario that runs the paper's law on MuJoCo, and the user-like vehicles of
tests/data/onestep/ (REMUS-sized AUV, 250 kg AUV, F450 quadrotor, a ship 3x CyberShip II), the REMUS case
also at a 0.1 ms physics step. For each, over control periods of whole physics steps (the scenario's
start and duration as shipped):

- measured: real runs (``mjtrack.sim.runner.run``), doubling from the scenario's period up to
  ``SLOWEST`` steps (or halving down to one), then bisection, on whether the run ends "ok";
- predicted: ``mjtrack.sim.onestep.largest_period`` on the same lattice, each period's map evaluated
  with its reference always computed, so that the rows show every period's excess growth rate.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

OUT = ROOT / "docs" / "tools" / "onestep-margins.json"
SLOWEST = 200  # physics steps per control step, the longest period tried (as sampling_margins.py)
USER = ROOT / "tests" / "data" / "onestep"


def cases() -> list[tuple[str, Path, list[str]]]:
    got = [(p.stem, p, []) for p in sorted((ROOT / "scenarios").glob("*.toml"))
           if 'type = "aguiar-hespanha"' in p.read_text()]
    got += [(p.stem, p, []) for p in sorted(USER.glob("*.toml"))]
    got.append(("remus_helix@0.1ms", USER / "remus_helix.toml", ["physics.timestep=0.0001"]))
    return got


def _setup(path, sets, T=None):
    from mjtrack.inputs import scenario

    setup = scenario.build(scenario.load(path, sets))
    if T is None:
        return setup
    return scenario.build(scenario.load(path, [*sets, f"controller.rate={1.0 / (T * setup.timestep)!r}"]))


def bracket(ok, T0: int, cap: int) -> tuple[int, int | None, dict]:
    """(largest T that held, first that did not or None, {T: held}): ``onestep.bracket``, each T once."""
    from mjtrack.sim import onestep

    seen = {}

    def held(T):
        if T not in seen:
            seen[T] = ok(T)
        return seen[T]

    good, bad = onestep.bracket(held, T0, cap)
    return good, bad, seen


def measure(name, path, sets) -> dict:
    from mjtrack.sim import onestep
    from mjtrack.sim.runner import make_plant, run

    base = _setup(path, sets)
    dt, T0 = base.timestep, base.control_every
    cap = max(SLOWEST, T0)
    runs = {}

    def run_ok(T):
        s = _setup(path, sets, T)
        t = time.perf_counter()
        r = run(s, make_plant(s, "mujoco"))
        runs[T] = {"status": r.status, "wall_s": time.perf_counter() - t, "message": r.message[:160]}
        print(f"  {name} run T={T}: {r.status}", flush=True)
        return r.status == "ok"

    mg, mb, _ = bracket(run_ok, T0, cap)
    return {"case": name, "timestep_s": dt, "own_steps": T0, "duration_s": base.duration,
            "measured_steps": mg, "measured_broken_steps": mb, "runs": {str(k): v for k, v in sorted(runs.items())},
            **predict(name, path, sets)}


def predict(name, path, sets) -> dict:
    from mjtrack.sim import onestep

    base = _setup(path, sets)
    T0 = base.control_every
    cap = max(SLOWEST, T0)
    maps = {}

    def map_ok(T):
        s = _setup(path, sets, T)
        t = time.perf_counter()
        o = onestep.evaluated(s, T, always_reference=True)
        maps[T] = {"rho": o.spectral_radius, "reference": o.reference_radius, "excess_per_s": o.excess_rate_per_s,
                   "diverged_s": o.diverged_s, "at_s": o.at_s, "skipped_s": o.skipped_s,
                   "unavailable": o.unavailable, "wall_s": time.perf_counter() - t}
        return not o.diverges

    pg, pb, _ = bracket(map_ok, T0, cap)
    return {"predicted_steps": pg, "predicted_broken_steps": pb, "maps": {str(k): v for k, v in sorted(maps.items())}}


def ms(steps, dt):
    return "-" if not steps else f"{1000 * steps * dt:.4g}"


def table(rows) -> str:
    lines = ["| case | physics step (ms) | own period (ms) | measured largest (ms) | first diverged (ms) | "
             "predicted largest (ms) | predicted / measured |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        dt = r["timestep_s"]
        m, p = r["measured_steps"], r["predicted_steps"]
        capped = r["measured_broken_steps"] is None
        ratio = "-" if not m or not p else f"{'≤ ' if capped and r['predicted_broken_steps'] is not None else ''}{p / m:.3g}"
        if not m and not p:
            ratio = "both none"
        lines.append(f"| `{r['case']}` | {1000 * dt:g} | {ms(r['own_steps'], dt)} | {'≥ ' if capped else ''}{ms(m, dt)} | "
                     f"{ms(r['measured_broken_steps'], dt)} | {'≥ ' if r['predicted_broken_steps'] is None else ''}{ms(p, dt)} | {ratio} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--maps", action="store_true", help="redo the predictions only, keeping the measured runs")
    args = ap.parse_args(argv)
    rows = json.loads(OUT.read_text()) if OUT.is_file() else []
    if args.maps:
        for r in rows:
            name, path, sets = next(c for c in cases() if c[0] == r["case"])
            print(name, flush=True)
            r.update(predict(name, path, sets))
            OUT.write_text(json.dumps(rows, indent=1) + "\n")
    elif not args.table:
        have = {r["case"] for r in rows}
        for name, path, sets in cases():
            if name in have or (args.only and name not in args.only):
                continue
            print(name, flush=True)
            rows.append(measure(name, path, sets))
            OUT.write_text(json.dumps(rows, indent=1) + "\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
