"""The readings table of docs/paper-notes.md A7: Example 2 under each reading of its printed gains.

Rows: k_e = 0.1 or 0.1 m; c = 1 or m. Columns: the continuous-time closed loop (--plant continuous)
and MuJoCo at 5, 1 and 0.2 ms. Each cell is one run of scenarios/auv_helix_paper.toml with overrides,
the same as

    mjtrack run scenarios/auv_helix_paper.toml --out DIR --set controller.ke=KE \\
        --set controller.z2_weight=C --set physics.timestep=DT [--plant continuous]

Usage: python docs/tools/readings.py [--cells KE,C,PLANT,DT ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402
from mjtrack.outputs.summary import summarize  # noqa: E402

M = 6600.863156310585
ROWS = [("0.1", 0.1, "1", 1.0), ("0.1", 0.1, "m", M), ("0.1 m", 0.1 * M, "1", 1.0), ("0.1 m", 0.1 * M, "m", M)]
COLS = [("continuous", 0.005), ("mujoco", 0.005), ("mujoco", 0.001), ("mujoco", 0.0002)]


def cell(ke: float, c: float, plant: str, dt: float, duration: float = 400.0) -> dict:
    overrides = [f"controller.ke={ke!r}", f"controller.z2_weight={c!r}", f"physics.timestep={dt!r}",
                 f"duration={duration!r}"]
    setup = scenario.build(scenario.load(ROOT / "scenarios" / "auv_helix_paper.toml", overrides))
    t0 = time.perf_counter()
    result = runner.run(setup, runner.make_plant(setup, plant))
    s = summarize(result, setup.name, setup.vehicle.name, plant, setup.duration)
    return {"ke": ke, "c": c, "plant": plant, "dt": dt, "status": s["status"], "message": s["message"],
            "final_error_m": s["final_position_error_m"], "t_end": s["final"]["time"],
            "max_abs_u2": s["max_abs_u2"], "max_abs_roll_deg": s["max_abs_roll_deg"],
            "wall_s": time.perf_counter() - t0}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--json", type=Path)
    p.add_argument("--only", help="run the cells whose 'row:col' index matches, e.g. 2:0")
    args = p.parse_args()
    out = []
    for i, (ke_name, ke, c_name, c) in enumerate(ROWS):
        for j, (plant, dt) in enumerate(COLS):
            if args.only and args.only != f"{i}:{j}":
                continue
            r = cell(ke, c, plant, dt)
            r.update(row=f"k_e = {ke_name}, c = {c_name}", col=f"{plant} {dt * 1e3:g} ms")
            out.append(r)
            print(json.dumps(r), flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
