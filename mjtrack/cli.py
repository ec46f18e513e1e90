"""mjtrack command line: run | list | plot.

Exit codes: 0 success, 1 the run diverged (its outputs are still written),
2 bad input (one-line message on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from . import scenario as scenario_mod
from .errors import ConfigError, MjtrackError
from .outputs.figures import write_figures
from .outputs.summary import read_log, summarize, write_log, write_summary
from .runner import PLANTS, make_plant, run

#: Shipped scenario files; override with MJTRACK_SCENARIOS.
SCENARIOS_DIR = Path(os.environ.get("MJTRACK_SCENARIOS", Path(__file__).resolve().parents[1] / "scenarios"))

EXIT_DIVERGED, EXIT_USAGE = 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse with the project's exit code and one-line errors."""

    def error(self, message):
        raise ConfigError("", f"{self.prog}: {message}")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mjtrack", description="Aguiar-Hespanha position tracking, checked against MuJoCo.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="simulate a scenario and write summary.json, log.csv and figures/")
    r.add_argument("scenario", help="a scenario .toml file, or the name of a shipped one (see `mjtrack list`)")
    r.add_argument("--out", required=True, type=Path, help="output directory (refused if it exists, unless --force)")
    r.add_argument("--plant", default="mujoco", choices=PLANTS, help="mujoco (default) or the paper's ODE")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scenario value, parsed as TOML (repeatable)")
    r.add_argument("--force", action="store_true", help="replace an existing output directory")
    r.add_argument("--no-figures", action="store_true", help="skip drawing figures")

    sub.add_parser("list", help="list the shipped scenarios")

    pl = sub.add_parser("plot", help="redraw the figures of a finished run from its log")
    pl.add_argument("dir", type=Path)
    return p


def _scenario_path(arg: str) -> Path:
    p = Path(arg)
    if p.suffix != ".toml" and not p.exists():
        shipped = SCENARIOS_DIR / f"{arg}.toml"
        if shipped.is_file():
            return shipped
    return p


def cmd_run(args) -> int:
    raw = scenario_mod.load(_scenario_path(args.scenario), args.overrides)
    setup = scenario_mod.build(raw)
    out: Path = args.out
    if out.exists() and not args.force:
        raise ConfigError("--out", f"{out} already exists (pass --force to replace it)")
    plant = make_plant(setup, args.plant)
    result = run(setup, plant)
    summary = summarize(result, setup.name, setup.vehicle.name, args.plant, setup.duration)

    # Write beside the target, then swap in, so no half-written directory is ever left.
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_log(tmp / "log.csv", result)
        write_summary(tmp / "summary.json", summary)
        (tmp / "scenario.toml").write_text(Path(raw["_path"]).read_text())
        if args.overrides:
            (tmp / "overrides.txt").write_text("\n".join(args.overrides) + "\n")
        if not args.no_figures:
            cols, data = result.columns, result.log
            write_figures(tmp / "figures", cols, data, setup.name)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"{setup.name}: {summary['status']} - final error {summary['final_position_error_m']:.4g} m, "
          f"mean over last 10% {summary['mean_position_error_last_10pct_m']:.4g} m, "
          f"{summary['steps']} steps in {summary['wall_time_s']:.1f} s -> {out}")
    if summary["status"] != "ok":
        print(f"mjtrack: {summary['message']}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_list(args) -> int:
    for path in sorted(SCENARIOS_DIR.glob("*.toml")):
        raw = scenario_mod.load(path)
        print(f"{path.stem:<28} {raw.get('description', '')}")
    return 0


def cmd_plot(args) -> int:
    log, summ = args.dir / "log.csv", args.dir / "summary.json"
    for f in (log, summ):
        if not f.is_file():
            raise ConfigError("dir", f"{args.dir} is not a run directory (no {f.name})")
    columns, data = read_log(log)
    name = json.loads(summ.read_text()).get("scenario", args.dir.name)
    for path in write_figures(args.dir / "figures", columns, data, name):
        print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        return {"run": cmd_run, "list": cmd_list, "plot": cmd_plot}[args.command](args)
    except MjtrackError as exc:
        print(f"mjtrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("mjtrack: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
