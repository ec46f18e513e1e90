"""The sampled-data margin of every shipped scenario that runs the paper's law, beside sampling_estimate's guess.

    python docs/tools/sampling_margins.py --out runs/sampling            # run (or resume) every scenario
    python docs/tools/sampling_margins.py --out runs/sampling --table    # print docs/margins-results.md's table
    python docs/tools/sampling_margins.py --measured                     # the table of the rows kept in the docs

The rows the docs' table comes from are kept in docs/tools/sampling-margins.json (--json); a period
marked * was bracketed on a direction that is not monotone (a slower rate held past one that broke).

For each scenario a margins file is made in OUT (NAME.toml, kept beside its results): two
directions, the control rate from every physics step down to 1/(K dt) and an input delay from 0 to
D whole steps, for both of Theorem 1's checks, each run as ``mjtrack margins OUT/NAME.toml --out
OUT/NAME``. The table gives the largest control period and input delay that kept each check ("held":
no violation found, not a proof) and the pre-run estimate's suggested period
(``mjtrack.sim.sampling.sampling_estimate``, 0.5 / the linearised loop's fastest rate), with its error
as the ratio suggested / measured.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

MEASURED = ROOT / "docs" / "tools" / "sampling-margins.json"
#: The slowest control rate tried, in physics steps per control step; and the longest delay, in steps.
SLOWEST, LONGEST = 200, 100

FILE = """name = "{name}_sampling"
description = "The control period and the input delay that keep Theorem 1's checks on {name}"
scenario = "{path}"
seed = 40
timeout_s = 1800.0

[margins]
objective = ["theorem1.error_bound", "theorem1.decay"]

[margins.directions]
"controller.rate" = {{ from = {fast!r}, to = {slow!r} }}
"disturbance.input_delay" = {{ from = 0.0, to = {delay!r} }}
"""


def scenarios() -> list[Path]:
    return sorted(p for p in (ROOT / "scenarios").glob("*.toml") if 'type = "aguiar-hespanha"' in p.read_text())


def estimate(path: Path) -> dict | None:
    from mjtrack.sim import sampling
    from mjtrack.inputs import scenario

    return sampling.sampling_estimate(scenario.build(scenario.load(path)))


def write_file(path: Path, out: Path) -> Path:
    from mjtrack.inputs import scenario

    setup = scenario.build(scenario.load(path))
    dt = setup.timestep
    f = out / f"{path.stem}.toml"
    text = FILE.format(name=path.stem, path=path, fast=1.0 / (setup.control_every * dt),
                       slow=1.0 / (SLOWEST * dt), delay=round(LONGEST * dt, 12))
    if f.exists() and f.read_text() != text:  # never over a file this tool did not write as it is
        raise SystemExit(f"sampling_margins.py: {f} exists and is not this tool's margins file; choose another --out")
    f.write_text(text)
    return f


def rows(out: Path) -> list[dict]:
    got = []
    for path in scenarios():
        rec_path = out / path.stem / "margins.json"
        if not rec_path.is_file():
            continue
        rec = json.loads(rec_path.read_text())
        est = estimate(path)
        row = {"scenario": path.stem, "estimate_period_s": est["suggested_period_s"] if est else None}
        for d in rec["directions"]:
            key, obj = d["key"], d["objective"].replace("theorem1.", "")
            if key == "controller.rate":
                row[f"period_{obj}"] = None if d["held_up_to"] is None else 1.0 / d["held_up_to"]
                row[f"period_{obj}_broken"] = None if d["broken_at"] is None else 1.0 / d["broken_at"]
                row[f"period_{obj}_monotone"] = d["monotone"]
                row[f"period_{obj}_undecided"] = None if d["undecided_at"] is None else 1.0 / d["undecided_at"]
            else:
                row[f"delay_{obj}"] = d["held_up_to"]
                row[f"delay_{obj}_broken"] = d["broken_at"]
        got.append(row)
    return got


def ms(v) -> str:
    return "-" if v is None else f"{1000 * v:.4g}"


def table(got: list[dict]) -> str:
    lines = ["| scenario | period kept, bound / decay (ms) | first period broken, bound / decay (ms) | "
             "delay kept, bound / decay (ms) | estimate's period (ms) | estimate / kept (bound) |",
             "|---|---|---|---|---|---|"]
    for r in got:
        kept = r.get("period_error_bound")
        marks = {obj: "" if r.get(f"period_{obj}_monotone", True) else "*" for obj in ("error_bound", "decay")}
        # nothing broke up to the slowest rate tried: the margin is at least that, the ratio at most this
        open_ = {obj: "≥ " if r.get(f"period_{obj}") is not None and r.get(f"period_{obj}_broken") is None
                 and r.get(f"period_{obj}_undecided") is None else "" for obj in ("error_bound", "decay")}
        # where no run broke the check but runs stopped ending ok (diverged): the first such period
        first = {obj: ms(r.get(f"period_{obj}_broken")) if r.get(f"period_{obj}_broken") is not None else
                 (f"diverged {ms(r[f'period_{obj}_undecided'])}" if r.get(f"period_{obj}_undecided") is not None
                  else "-") for obj in ("error_bound", "decay")}
        ratio = ("-" if kept is None or r["estimate_period_s"] is None else
                 f"{'≤ ' if open_['error_bound'] else ''}{r['estimate_period_s'] / kept:.3g}")
        lines.append(f"| `{r['scenario']}` | {open_['error_bound']}{ms(kept)}{marks['error_bound']} / "
                     f"{open_['decay']}{ms(r.get('period_decay'))}{marks['decay']} | "
                     f"{first['error_bound']} / {first['decay']} | "
                     f"{ms(r.get('delay_error_bound'))} / {ms(r.get('delay_decay'))} | "
                     f"{ms(r['estimate_period_s'])} | {ratio} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/sampling")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--measured", action="store_true", help="print the table of docs/tools/sampling-margins.json")
    ap.add_argument("--json", default=None, help="write the rows here too")
    args = ap.parse_args(argv)
    if args.measured:
        print(table(json.loads(MEASURED.read_text())))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.table:
        from mjtrack.cli import main as mjtrack

        for path in scenarios():
            d = out / path.stem
            if (d / "margins.json").is_file():
                continue
            f = write_file(path, out)
            code = mjtrack(["margins", str(f), "--out", str(d), "--quiet", *(["--resume"] if d.exists() else [])])
            print(f"{path.stem}: exit {code}", flush=True)
    got = rows(out)
    if args.json:
        Path(args.json).write_text(json.dumps(got, indent=1) + "\n")
    print(table(got))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
