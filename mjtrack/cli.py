"""mjtrack command line: run | list | plot | render | identify.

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

import numpy as np

from . import scenario as scenario_mod
from ._jit import cache_is_cold
from .errors import ConfigError, MjtrackError
from .outputs.figures import write_figures
from .outputs.summary import read_log, summarize, write_log, write_summary
from .outputs.video import VideoOptions, check_camera, frame_times, require_gl, write_video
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
    _video_args(r, required=False)

    rd = sub.add_parser("render", help="render a video of a finished run from its logged states")
    rd.add_argument("dir", type=Path)
    _video_args(rd, required=True)

    sub.add_parser("list", help="list the shipped scenarios")

    pl = sub.add_parser("plot", help="redraw the figures of a finished run from its log")
    pl.add_argument("dir", type=Path)

    idf = sub.add_parser("identify", help="fit the diagonal hydrodynamic model to MuJoCo towing runs")
    idf.add_argument("vehicle", help="a vehicle in a fluid (auv) or a path to its MJCF")
    idf.add_argument("--out", required=True, type=Path, help="output directory (refused if it exists, unless --force)")
    idf.add_argument("--force", action="store_true")
    return p


def _video_args(p, required: bool) -> None:
    p.add_argument("--video", required=required, type=Path, metavar="FILE.mp4|FILE.gif",
                   help="render the run to an MP4 (H.264) or GIF")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of the clip (default 30)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels (default 640x480)")
    p.add_argument("--camera", default="track", help="a camera of the scene: track (follows the vehicle) or overview")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed-up: 10 turns 400 s into a 40 s clip")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _video_options(args, model):
    if args.video is None:
        return None
    opts = VideoOptions.from_args(args.video, args.fps, args.size, args.camera, args.speed)
    check_camera(model, opts.camera)
    require_gl()  # before simulating, so a missing GL stack costs nothing and writes nothing
    return opts


class _Progress:
    """A tqdm bar on stderr, only on a terminal and only once a task runs for a couple of seconds."""

    def __init__(self, total, desc, quiet):
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step" if desc == "simulate" else "frame",
                            file=sys.stderr, delay=2.0, dynamic_ncols=True, leave=False)

    def to(self, done, total=None):
        if self.bar is not None:
            self.bar.update(done - self.bar.n)

    def step(self, n=1):
        if self.bar is not None:
            self.bar.update(n)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _reference_curve(setup, samples: int = 800) -> np.ndarray:
    return np.array([setup.reference.position(t) for t in np.linspace(0.0, setup.duration, samples)])


def _render(setup, frames, opts, quiet) -> None:
    bar = _Progress(len(frames), "render", quiet)
    try:
        write_video(setup.vehicle.mjmodel, frames, setup.vehicle.model.dim, opts, setup.name,
                    _reference_curve(setup), progress=bar.step)
    finally:
        bar.close()


def _scenario_path(arg: str) -> Path:
    p = Path(arg)
    if p.suffix != ".toml" and not p.exists():
        shipped = SCENARIOS_DIR / f"{arg}.toml"
        if shipped.is_file():
            return shipped
    return p


def cmd_run(args) -> int:
    raw = scenario_mod.load(_scenario_path(args.scenario), args.overrides)
    if cache_is_cold() and not args.quiet:
        print("mjtrack: compiling the control law with numba (first run only, about a minute)...", file=sys.stderr)
    setup = scenario_mod.build(raw)
    out: Path = args.out
    if out.exists() and not args.force:
        raise ConfigError("--out", f"{out} already exists (pass --force to replace it)")
    video = _video_options(args, setup.vehicle.mjmodel)
    plant = make_plant(setup, args.plant)
    bar = _Progress(int(round(setup.duration / setup.timestep)), "simulate", args.quiet)
    try:
        result = run(setup, plant, progress=bar.to,
                     frame_every=video.frame_every(setup.timestep) if video else None)
    finally:
        bar.close()
    summary = summarize(result, setup.name, setup.vehicle.name, args.plant, setup.duration)

    # Write beside the target, then swap in, so no half-written directory is ever left.
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it 0700; the final directory should look like any other
    try:
        write_log(tmp / "log.csv", result)
        write_summary(tmp / "summary.json", summary)
        (tmp / "scenario.toml").write_text(Path(raw["_path"]).read_text())
        if args.overrides:
            (tmp / "overrides.txt").write_text("\n".join(args.overrides) + "\n")
        if result.frames is not None:
            np.save(tmp / "frames.npy", result.frames)
        if not args.no_figures:
            cols, data = result.columns, result.log
            write_figures(tmp / "figures", cols, data, setup.name)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if video is not None:
        _render(setup, result.frames, video, args.quiet)
    print(f"{setup.name}: {summary['status']} - final error {summary['final_position_error_m']:.4g} m, "
          f"mean over last 10% {summary['mean_position_error_last_10pct_m']:.4g} m, "
          f"{summary['steps']} steps in {summary['wall_time_s']:.1f} s -> {out}")
    if summary["status"] != "ok":
        print(f"mjtrack: {summary['message']}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_list(args) -> int:
    paths = sorted(SCENARIOS_DIR.glob("*.toml"))
    width = max((len(p.stem) for p in paths), default=0) + 2
    for path in paths:
        raw = scenario_mod.load(path)
        print(f"{path.stem:<{width}}{raw.get('description', '')}")
    return 0


def cmd_plot(args) -> int:
    log, summ = _run_dir(args.dir)
    columns, data = read_log(log)
    name = json.loads(summ.read_text()).get("scenario", args.dir.name)
    for path in write_figures(args.dir / "figures", columns, data, name):
        print(path)
    return 0


def _run_dir(d: Path) -> tuple[Path, Path]:
    log, summ = d / "log.csv", d / "summary.json"
    for f in (log, summ):
        if not f.is_file():
            raise ConfigError("dir", f"{d} is not a run directory (no {f.name})")
    return log, summ


def cmd_render(args) -> int:
    log, _ = _run_dir(args.dir)
    overrides_file = args.dir / "overrides.txt"
    overrides = overrides_file.read_text().splitlines() if overrides_file.is_file() else []
    setup = scenario_mod.build(scenario_mod.load(args.dir / "scenario.toml", overrides))
    opts = _video_options(args, setup.vehicle.mjmodel)
    dim = setup.vehicle.model.dim
    saved = args.dir / "frames.npy"
    if saved.is_file():
        rows = np.load(saved)
    else:
        columns, data = read_log(log)
        axes = "xyz"[:dim]
        qcols = [c for c in columns if c.startswith("qpos_")]
        err = np.linalg.norm(data[:, [columns.index(f"e_{a}") for a in axes]], axis=1)
        rows = np.column_stack((data[:, 0], data[:, [columns.index(f"{a}_d") for a in axes]], err,
                                data[:, [columns.index(c) for c in qcols]]))
    # Each frame shows the logged state nearest its time: exact when the grids agree.
    want = frame_times(rows[-1, 0], opts, setup.timestep)
    idx = np.clip(np.searchsorted(rows[:, 0], want - 0.5 * setup.timestep), 0, len(rows) - 1)
    _render(setup, rows[idx], opts, args.quiet)
    print(opts.path)
    return 0


def cmd_identify(args) -> int:
    from . import vehicles
    from .identify import AXES, fit_diagonal, plot_fit, towing_runs

    veh = vehicles.load(args.vehicle)
    if not (veh.mjmodel.geom_fluid[:, 0] > 0).any():
        raise ConfigError("vehicle", f"{veh.name} has no fluid ellipsoid to identify")
    if args.out.exists() and not args.force:
        raise ConfigError("--out", f"{args.out} already exists (pass --force to replace it)")
    data = towing_runs(veh.mjmodel)
    coef = fit_diagonal(data)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{args.out.name}.", dir=args.out.parent))
    try:
        lines = [f"# Diagonal hydrodynamics of {veh.path.name}, fitted to MuJoCo towing runs:",
                 "# F_i = -(lin + quad |x_i|) x_i on each body axis (N, N m; x in m/s or rad/s)."]
        lines += [f"{k} = {v!r}" for k, v in coef.items()]
        (tmp / "coefficients.toml").write_text("\n".join(lines) + "\n")
        cols = [f"{a}" for a in AXES] + [f"F_{a}" for a in AXES]
        table = np.column_stack([data.speeds[a] for a in AXES] + [data.forces[a] for a in AXES])
        np.savetxt(tmp / "towing.csv", table, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
        plot_fit(data, coef, tmp / "fit.png")
        if args.out.exists():
            shutil.rmtree(args.out)
        tmp.rename(args.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for k, v in coef.items():
        print(f"{k:8s} {v:.6g}")
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        return {"run": cmd_run, "list": cmd_list, "plot": cmd_plot, "render": cmd_render,
                "identify": cmd_identify}[args.command](args)
    except MjtrackError as exc:
        print(f"mjtrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("mjtrack: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
