"""The tables of docs/margins-results.md: every shipped margins file, run as a user runs it.

    python docs/tools/margins_table.py --out runs/margins            # run each (or --resume what is there)
    python docs/tools/margins_table.py --out runs/margins --table    # print the tables of what is there
    python docs/tools/margins_table.py --measured                    # the tables of docs/tools/margins-measured/

Each margins.json the docs' tables come from is kept in docs/tools/margins-measured/ (copied from OUT
once measured), and tests/test_docs.py holds docs/margins-results.md to the tables of those files.

Each file runs as ``mjtrack margins NAME --out OUT/NAME``; the table gives, for each direction and
objective, held up to (no violation found at this budget, not a proof), broken at, monotone and
the simulations, straight from margins.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def shipped() -> list[str]:
    return sorted(p.stem for p in (ROOT / "campaigns").glob("*.toml") if "[margins]" in p.read_text())


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{k.split('.')[-1]} {fmt(x)}" for k, x in v.items())
    return str(v)


def table(rec: dict) -> str:
    lines = ["| direction | objective | from | to | held up to | broken at | monotone | simulations |",
             "|---|---|---|---|---|---|---|---|"]
    for d in [*rec["directions"], *rec["rays"]]:
        name = d["name"].split("--")[0]
        lines.append(f"| {name} | {d['objective'].replace('theorem1.', '')} | {fmt(d['from'])} | {fmt(d['to'])} | "
                     f"{fmt(d['held_up_to'])} | {fmt(d['broken_at'])} | {'yes' if d['monotone'] else '**no**'} | "
                     f"{d['simulations']} |")
    return "\n".join(lines)


MEASURED = ROOT / "docs" / "tools" / "margins-measured"


def section(name: str, rec: dict) -> str:
    return f"## `{name}` ({rec['simulated']} simulations, {rec['wall_time_s']:.0f} s)\n\n" + table(rec)


def tables(folder: Path) -> str:
    """Every measured file's section, in name order: what docs/margins-results.md holds."""
    return "\n\n".join(section(p.stem, json.loads(p.read_text())) for p in sorted(folder.glob("*.json")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None)
    ap.add_argument("--measured", action="store_true", help="print the tables of docs/tools/margins-measured/")
    ap.add_argument("--only", default=None, help="comma-separated names")
    ap.add_argument("--table", action="store_true")
    args = ap.parse_args(argv)
    from mjtrack.cli import main as mjtrack

    names = args.only.split(",") if args.only else shipped()
    if args.measured:
        print(tables(MEASURED))
        return 0
    if args.out is None:
        ap.error("--out is required (or --measured)")
    for name in names:
        out = Path(args.out) / name
        if not args.table and not (out / "margins.json").is_file():
            resume = ["--resume"] if out.exists() else []
            code = mjtrack(["margins", name, "--out", str(out), "--quiet", *resume])
            if code:
                return code
        if (out / "margins.json").is_file():
            print("\n" + section(name, json.loads((out / "margins.json").read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
