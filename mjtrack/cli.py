"""mjtrack command line: run | compare | campaign | falsify | list | compile | report | plot | render | identify.

Exit codes:

- 0 success;
- 1 the run diverged, or its controller failed (status error); its outputs are still
  written; a campaign exits 0 whatever its samples' statuses, which are its results;
- 2 bad input (one-line message on stderr, nothing written, nothing simulated);
- 3 a finished run could not be put at ``--out`` (the target appeared meanwhile):
  the message names the directory that keeps its results; for a campaign, the Dask
  scheduler was lost mid-campaign (``--resume`` runs the rest);
- 128 + N on signal N (SIGINT 130, SIGTERM 143, SIGHUP 129), after removing
  every temporary.

Only the standard library is imported at module level: numpy, MuJoCo and the
rest load inside ``main`` once the signal handlers are in place, so an
interrupt during start-up is one quiet line too.
"""

from __future__ import annotations

from .support import _signals

_signals.startup()  # at once: an interrupt from here on is one quiet line (main restores the handlers)

import argparse  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from .inputs import provenance  # noqa: E402  (the standard library only, as here)
from .errors import ConfigError, MjtrackError  # noqa: E402
from .support.shipped import campaigns_dir, find, scenarios_dir  # noqa: E402
from .support.phases import Phases  # noqa: E402
from .support.text import shown  # noqa: E402

#: The running command's phases (``main`` starts them): the run's final line accounts for its wall time.
_PHASES = Phases()

EXIT_DIVERGED, EXIT_USAGE, EXIT_OUTPUT = 1, 2, 3




class _Version(argparse.Action):
    """``--version``, worked out only when asked for (it runs git)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from .inputs.provenance import version_line

        print(version_line())
        sys.stdout.flush()  # as main does: a reader that has gone is a BrokenPipeError there, not at exit
        parser.exit(0)


class _Parser(argparse.ArgumentParser):
    """argparse with the project's exit code and one-line errors."""

    def error(self, message):
        raise ConfigError("", f"{self.prog}: {message}")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mjtrack", description="Aguiar-Hespanha position tracking, checked against MuJoCo.")
    p.add_argument("--version", action=_Version, help="print mjtrack's version (and git commit, from a checkout)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="simulate a scenario and write summary.json, log.csv and figures/")
    r.add_argument("scenario", help="a scenario .toml file, or the name of a shipped one (see `mjtrack list`)")
    r.add_argument("--out", required=True, help="output directory (refused if it exists, unless --force)")
    r.add_argument("--plant", default="mujoco", choices=("mujoco", "ode", "continuous"),
                   help="mujoco (default), the paper's ODE with the input held over each step, or the paper's "
                        "ODE with the law inside an adaptive integrator (continuous time)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scenario value, parsed as TOML (repeatable)")
    r.add_argument("--force", action="store_true",
                   help="replace an existing output directory (or video) that an earlier mjtrack run wrote")
    r.add_argument("--strict", action="store_true",
                   help="refuse a control step too long for the closed loop's fastest rate (else a warning)")
    r.add_argument("--no-figures", action="store_true", help="skip drawing figures")
    r.add_argument("--no-report", action="store_true", help="skip writing report.html")
    _video_args(r, required=False)

    cp = sub.add_parser("compare", help="run one scenario under several controllers, side by side")
    cp.add_argument("scenario", help="a scenario .toml file, or the name of a shipped one")
    cp.add_argument("--controllers", required=True,
                    help="comma-separated: the scenario's own controller type and shipped baselines "
                         "(lookahead, geometric-se3, los-pid)")
    cp.add_argument("--out", required=True, help="output directory: a run directory per controller, "
                                                 "comparison.json, comparison.png")
    cp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                    help="override a scenario value for every controller, parsed as TOML (repeatable)")
    cp.add_argument("--plant", choices=("mujoco", "ode", "continuous"), default="mujoco",
                    help="the plant every controller runs on, as in `mjtrack run` (default mujoco)")
    cp.add_argument("--force", action="store_true", help="replace a comparison directory that mjtrack wrote")
    cp.add_argument("--no-figures", action="store_true", help="skip drawing figures")
    cp.add_argument("--quiet", action="store_true", help="no progress bar")
    cp.add_argument("--no-report", action="store_true", help="skip writing report.html (and each run's)")

    rd = sub.add_parser("render", help="render a video of a finished run from its logged states")
    rd.add_argument("dir", type=Path, help="a run directory that `mjtrack run` wrote")
    rd.add_argument("--force", action="store_true", help="replace a video that mjtrack wrote")
    _video_args(rd, required=True)

    c = sub.add_parser("campaign", help="run a validation campaign: many sampled runs, one results table")
    c.add_argument("file", help="a campaign .toml file, or the name of a shipped one (see `mjtrack list`)")
    c.add_argument("--out", required=True, help="output directory (a campaign directory; with --sample, a run "
                                                "directory)")
    _executor_args(c)
    c.add_argument("--resume", action="store_true", help="continue an interrupted campaign in --out: run only the "
                                                         "missing samples")
    c.add_argument("--keep-logs", action="store_true", help="also write every sample as a run directory, "
                                                            "DIR/runs/<i>/")
    c.add_argument("--force", action="store_true", help="replace a campaign directory an earlier mjtrack campaign wrote")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.add_argument("--no-report", action="store_true", help="skip writing report.html")
    c.add_argument("--samples", type=int, default=None, metavar="N",
                   help="replace the file's number of samples (the first N draws are the same)")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set a scenario value in every sample, over the file's [set] (repeatable); the campaign.toml "
                        "written beside the results records it")
    c.add_argument("--sample", type=int, default=None, metavar="I",
                   help="replay sample I as an ordinary run into --out (its summary equals the sample's row)")

    fz = sub.add_parser("falsify", help="search for the run that violates a requirement (or Theorem 1): trials of an "
                                        "optimizer over a campaign's [vary] box")
    _search_args(fz, "falsify", "a falsification", "falsify.json",
                 "simulations per trial (recorded in the search's identity)")
    fz.add_argument("--optimizer", default=None, help="replace the file's optimizer: one of "
                                                      "cmaes, cmaes-nominal, bipop, probe-cmaes, sobol-cmaes, tpe, random")
    fz.add_argument("--trials", type=int, default=None, metavar="N", help="replace [falsify]'s number of trials")

    mg = sub.add_parser("margins", help="how far each direction (model error, control rate, delay, current...) can "
                                        "go before a requirement or Theorem 1 fails: brackets, witnesses, a region")
    _search_args(mg, "margins", "a margins search", "margins.json", "runs of the worst-case search at each level")

    sub.add_parser("list", help="list the shipped scenarios, campaigns, falsifications and margins searches")

    co = sub.add_parser("compile", help="fill numba's cache with every shipped vehicle's law and loops, in parallel, "
                                        "so that no later run waits for the compiler")
    co.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                    help="scenario files or shipped names to compile for (default: one shipped scenario of each "
                         "vehicle and controller)")
    co.add_argument("--jobs", type=int, default=None, help="processes at once (default: the cores available)")
    co.add_argument("--quiet", action="store_true", help="only the last line")

    rp = sub.add_parser("report", help="write DIR/report.html: one self-contained page of a run, campaign, "
                                       "comparison or falsification")
    rp.add_argument("dir", type=Path, help="an output directory that mjtrack wrote")

    pl = sub.add_parser("plot", help="redraw the figures of a finished run from its log")
    pl.add_argument("dir", type=Path, help="a run or campaign directory that mjtrack wrote")

    idf = sub.add_parser("identify", help="fit the diagonal hydrodynamic model to MuJoCo towing runs")
    idf.add_argument("vehicle", help="a vehicle in a fluid (auv) or a path to its MJCF")
    idf.add_argument("--out", required=True, help="output directory (refused if it exists, unless --force)")
    idf.add_argument("--force", action="store_true", help="replace an output directory an earlier identify wrote")
    return p


def _executor_args(p) -> None:
    """Where a campaign's (or a falsification's) runs go: local processes or a Dask cluster."""
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: the cores "
                                                             "available to this process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on a Dask distributed cluster at this scheduler address instead of local processes")


def _search_args(p, table: str, what: str, record: str, budget: str) -> None:
    """The options a search (``falsify``, ``margins``) shares: its file, its directory, its executors, its budget."""
    p.add_argument("file", help=f"{what} .toml file (a campaign file with a [{table}] table), or the name of a "
                                "shipped one")
    p.add_argument("--out", required=True, help=f"output directory: evaluations.csv, {record}, witnesses/, figures/")
    _executor_args(p)
    p.add_argument("--resume", action="store_true", help=f"continue {what} interrupted in --out")
    p.add_argument("--force", action="store_true", help=f"replace a directory an earlier mjtrack {table} wrote")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true", help="skip writing report.html")
    p.add_argument("--budget", type=int, default=None, metavar="N", help=f"replace [{table}]'s budget: {budget}")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set a scenario value in every simulation, over the file's [set] (repeatable)")


def _video_args(p, required: bool) -> None:
    p.add_argument("--video", required=required, type=Path, metavar="FILE.mp4|FILE.gif",
                   help="render the run to an MP4 (H.264) or GIF")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of the clip (default 30)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels (default 640x480)")
    p.add_argument("--camera", default="track", help="a camera of the scene: track (follows the vehicle; the default) or overview")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed-up: 10 turns 400 s into a 40 s clip (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _video_settings(args):
    """The video options that need no scenario (format, size, fps, speed): checked before the law compiles."""
    if args.video is None:
        return None
    with _signals.deferred():  # an import cut short by a signal can surface as anything
        from .outputs.video import VideoOptions

    return VideoOptions.from_args(args.video, args.fps, args.size, args.camera, args.speed)


def _video_options(args, setup, inside: Path | None = None):
    """Video options checked in full before anything is simulated or written."""
    if args.video is None:
        return None
    with _signals.deferred():  # an import cut short by a signal can surface as anything
        from .outputs import rundir
        from .outputs.video import check_camera, require_gl

    opts = _video_settings(args)
    opts.check_length(setup.duration, setup.timestep)
    rundir.check_file_target("--video", opts.path, args.force, inside=inside)
    check_camera(setup.vehicle.mjmodel, opts.camera)
    require_gl()  # before simulating, so a missing GL stack costs nothing and writes nothing
    return opts


class _Progress:
    """A tqdm bar on stderr, only on a terminal and only once a task runs for a couple of seconds."""

    def __init__(self, total, desc, quiet, unit=None):
        self.bar = None
        if not quiet and sys.stderr.isatty():
            with _signals.deferred():
                from tqdm import tqdm

            self.bar = tqdm(total=total, desc=shown(desc), unit=unit or ("frame" if desc == "render" else "step"),
                            file=getattr(sys.stderr, "raw", sys.stderr), delay=2.0, dynamic_ncols=True, leave=False)

    def to(self, done, total=None):
        if self.bar is not None:
            self.bar.update(done - self.bar.n)

    def step(self, n=1):
        if self.bar is not None:
            self.bar.update(n)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _render(setup, frames, opts, quiet, force) -> None:
    with _signals.deferred():
        from .outputs.video import reference_curve, write_video

    bar = _Progress(len(frames), "render", quiet)
    try:
        write_video(setup.vehicle.mjmodel, frames, setup.vehicle.model.dim, opts, setup.name,
                    reference_curve(setup), progress=bar.step, force=force)
    finally:
        bar.close()


def _check_sampling(setup, strict: bool) -> dict | None:
    """Warn (or, with --strict, refuse) when the sampled loop's one-step map predicts that the run diverges."""
    with _signals.deferred():
        from .sim.sampling import sampling_estimate
        from .verdict.analysis import weights_hint

    est = sampling_estimate(setup)
    if est is not None and est["unavailable"]:  # not known to be too long: a warning, even with --strict
        print(f"mjtrack: warning: no sampling estimate: {est['unavailable']}", file=sys.stderr)
        return est
    if est is None or not est["diverges"]:
        return est
    one = est["one_step"]
    seen = (f"the loop itself, run from the start at this period, diverged by t = {one['diverged_s']:.3g} s"
            if one["diverged_s"] is not None else
            f"the hold adds a mode growing at {est['excess_rate_per_s']:.3g} /s (> {est['excess_limit']:g}) over the "
            f"loop closed at every step, spectral radius {est['spectral_radius']:.4g} a period")
    fix = (f"a control period of {est['suggested_period_s']:.3g} s or less would do (set controller.rate)"
           if est["suggested_period_s"] is not None else
           "even one physics step is too long a period: shorten physics.timestep")
    msg = (f"the sampled loop's one-step map at a control period of {one['control_period_s']:.3g} s predicts that "
           f"the run diverges ({seen}, linearised at t = {', '.join(f'{t:.3g}' for t in one['at_s'])} s); {fix}")
    hint = weights_hint(setup, est)
    if hint is not None:
        est["weights_hint"] = hint
        msg += (f"; or the V3 weights: at the paper's b = c = 1 they make this loop stiff (paper-notes N11), and "
                f"controller.phi_weight = {hint['phi_weight']:.4g}, controller.z2_weight = {hint['z2_weight']:.4g} "
                f"would bring the rate to {hint['fastest_rate_per_s']:.3g} /s (rate x period "
                f"{hint['rate_times_period']:.3g})")
    if strict:
        raise ConfigError("physics.timestep", msg)
    print(f"mjtrack: warning: {msg}", file=sys.stderr)
    return est


def cmd_run(args) -> int:
    with _signals.deferred():
        from .inputs import scenario as scenario_mod

    return _run(scenario_mod.load(find(args.scenario), args.overrides), args)


def _run(raw: dict, args) -> int:
    """Simulate a loaded scenario and publish its run directory at ``args.out`` (``mjtrack run``)."""
    with _signals.deferred():
        from .inputs import scenario as scenario_mod
        from .support._jit import cache_is_cold
        from .outputs import rundir
        from .api import simulate
        from .outputs.save import save_run
        from .sim.runner import make_plant

    out = rundir.check_dir_target("--out", args.out, args.force)
    _video_settings(args)  # a bad --size costs nothing: on a cold cache the build below compiles for a minute
    if cache_is_cold() and not args.quiet and sys.stderr.isatty():  # a note for people; scripts get one line
        print("mjtrack: compiling the control law and the loop with numba (the first run only, about a minute; "
              "numba caches them)...", file=sys.stderr)
    with _signals.before_writing(), _PHASES.phase("building", compiles="the law"):
        setup = scenario_mod.build(raw)  # nothing is written until the run directory's temporary
        video = _video_options(args, setup, inside=out)
    # A continuous-time plant holds nothing, so the control period cannot be too long there. The estimate
    # runs the compiled loop ahead (mjtrack.sim.onestep): a cold cache compiles the loop here.
    with _signals.before_writing(), _PHASES.phase("estimating the control period", compiles="the loop"):
        sampling = None if args.plant == "continuous" else _check_sampling(setup, args.strict)
    with _signals.before_writing(), _PHASES.phase("building", compiles="the law"):
        plant = make_plant(setup, args.plant)  # the AUV's completion loads its compiled callback here
    rundir.clean_stale(out)
    if video is not None:
        rundir.clean_stale(video.path)
    bar = _Progress(setup.n_steps, "simulate", args.quiet)
    try:
        with _PHASES.phase("simulating", compiles="the loop"):
            result, summary = simulate(setup, args.plant, progress=bar.to, sampling=sampling, engine=plant,
                                       frame_every=video.frame_every(setup.timestep) if video else None)
    finally:
        bar.close()

    with _PHASES.phase("writing the results"):
        save_run(out, result, summary, scenario_mod.dumps(raw), setup.name, args.force,
                 figures=not args.no_figures, report=not getattr(args, "no_report", False))
    if video is not None and len(result.log):
        with _PHASES.phase("rendering"):
            _render(setup, result.frames, video, args.quiet, args.force)
    if summary["final"] is None:
        final = "no state logged (the run ended before its first row)"
    else:
        final = (f"error {summary['final_position_error_m']:.4g} m at the last valid step (t = "
                 f"{summary['final']['time']:.4g} s; the state after it was reset or not finite)"
                 if summary["final_is_last_valid_step"] else f"final error {summary['final_position_error_m']:.4g} m")
        final += f", mean over last 10% {summary['mean_position_error_last_10pct_m']:.4g} m"
    print(f"{setup.name}: {summary['status']} - {final}, "
          f"{summary['steps']} steps; {_PHASES.sentence()} -> {out}")
    if summary["theorem1"] is not None:
        from .verdict.theorem1 import describe

        print(f"  {describe(summary['theorem1'])}")
    if summary["requirements"]:
        print("  requirements: " + ", ".join(
            f"{k} undecided ({summary.get('requirements_undecided', {}).get(k, 'no robustness')})" if v is None
            else f"{k} {'satisfied' if v >= 0 else 'violated'} (robustness {_g(v)})"
            for k, v in summary["requirements"].items()))
    if summary["status"] != "ok":
        print(f"mjtrack: {summary['message']}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_list(args) -> int:
    """Names and descriptions only: nothing is built and nothing numerical imported (a cold list costs
    Python's start-up and the TOML)."""
    from .inputs.tomlfile import description

    d = scenarios_dir()
    if not d.is_dir():
        raise ConfigError("MJTRACK_SCENARIOS", f"{d} is not a directory of scenario files")
    groups = [(d, "scenario", "")]
    if campaigns_dir().is_dir():
        groups.append((campaigns_dir(), "campaign", "[campaign] "))
    paths = [p for g, _, _ in groups for p in g.glob("*.toml")]
    width = max((len(p.stem) for p in paths), default=0) + 2
    bad = total = 0
    for folder, key, tag in groups:
        for path in sorted(folder.glob("*.toml")):
            total += 1
            try:
                desc = description(path, key)
            except MjtrackError as exc:
                bad += 1
                desc = f"(invalid: {exc})"
            print(f"{path.stem:<{width}}{'' if desc.startswith(('[falsify]', '[margins]')) else tag}{desc}")
    if bad:
        print(f"mjtrack: {bad} of {total} files listed are invalid (marked above)", file=sys.stderr)
    return EXIT_USAGE if bad else 0


def cmd_campaign(args) -> int:
    with _signals.deferred():
        from .studies import campaign

    camp = campaign.load(find(args.file, campaigns_dir(), "campaign"), overrides=args.overrides, samples=args.samples)
    if args.sample is not None:
        from .studies.campaign.sample import scenario_for

        if not 0 <= args.sample < camp.total:
            raise ConfigError("--sample", f"expected a sample in 0..{camp.total - 1}, got {args.sample}")
        for opt in ("workers", "scheduler", "resume", "keep_logs"):
            if getattr(args, opt) not in (None, False):
                raise ConfigError(f"--{opt.replace('_', '-')}", "does not apply to --sample, which replays one run "
                                                                 "here into a new --out")
        from .studies.campaign.sample import plant_for

        raw, values, _ = scenario_for(camp, args.sample)
        args.plant, args.strict, args.no_figures, args.video = plant_for(camp, values), False, False, None
        return _run(raw, args)
    try:
        agg = campaign.run(camp, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                           keep_logs=args.keep_logs, force=args.force, quiet=args.quiet,
                           write_report=not args.no_report)
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and Path(args.out, "runs.csv").is_file():
            print(f"mjtrack: the finished samples are in {Path(args.out, 'runs.csv')}; add --resume to run the rest",
                  file=sys.stderr)
        raise
    from .verdict.theorem1 import describe_campaign

    counts = ", ".join(f"{k} {v}" for k, v in agg["status_counts"].items() if v)
    fe = agg["final_position_error_m"]
    print(f"{camp.name}: {agg['completed']} of {agg['samples']} runs ({counts}); final error median "
          f"{_g(fe['median'])} m, max {_g(fe['max'])} m; {agg['wall_time_s']:.1f} s on {agg['workers']} "
          f"{agg['backend']} workers -> {args.out}")
    if agg["theorem1"]["runs_with_law"]:
        print(f"  {describe_campaign(agg['theorem1'])}")
    for name, part in agg.get("by_plant", {}).items():
        print(f"  {name}: {describe_campaign(part['theorem1'])}")
    for name, part in agg.get("by_controller", {}).items():
        counts = ", ".join(f"{k} {v}" for k, v in part["status_counts"].items() if v)
        fe, u1 = part["final_position_error_m"], part["max_abs_u1"]
        print(f"  {name}: {part['completed']} runs ({counts}); final error median {_g(fe['median'])} m, p95 "
              f"{_g(fe['p95'])} m, max {_g(fe['max'])} m; max |u1| median {_g(u1['median'])}")
    return 0


def _g(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def cmd_plot(args) -> int:
    from .outputs import files, rundir
    from .outputs.report import NAME as REPORT

    if rundir.is_run_dir(args.dir, "campaign"):
        from .studies.campaign import report

        # every file it rewrites, checked before the first: an edited one is the user's, and stops it unwritten
        files.check_replaceable(args.dir, ["campaign.json", *(f"figures/{n}" for n in report.FIGURES), REPORT])
        for path in [*report.replot(args.dir), *_refresh_report(args.dir, "campaign")]:
            print(path)
        return 0
    with _signals.deferred():
        from .outputs.figures import write_figures
        from .outputs.summary import read_run

    run_dir = read_run(args.dir)
    from .outputs.figures import FIGURES, THEOREM1, malformed

    dim = 3 if "z" in run_dir.columns else 2
    record = run_dir.summary.get("theorem1")
    wrong = malformed(record) if isinstance(record, dict) and record.get("V3_0") is not None else None
    if wrong:
        raise ConfigError(f"{args.dir / 'summary.json'}: theorem1.{wrong}",
                          "must be as mjtrack wrote it (a finite number, a string, true, false or null)")
    names = [name for name, _ in FIGURES[dim]] + [THEOREM1]
    existing = [args.dir / "figures" / name for name in names if (args.dir / "figures" / name).exists()]
    if existing and not rundir.is_run_dir(args.dir):
        raise ConfigError("dir", f"refusing to overwrite {existing[0]}: {args.dir} is not a run directory mjtrack "
                                 f"marked ({rundir.RUN_MARK})")
    files.check_replaceable(args.dir, [*(f"figures/{n}" for n in names), REPORT])
    try:
        paths = write_figures(args.dir, run_dir.columns, run_dir.data, run_dir.name, record)  # in its manifest
    except OSError as exc:
        raise ConfigError("dir", f"cannot write figures into {args.dir}: {exc.strerror or exc}") from None
    for path in [*paths, *(_refresh_report(args.dir, "run") if rundir.is_run_dir(args.dir) else [])]:
        print(path)
    return 0


def _refresh_report(directory: Path, kind: str) -> list[Path]:
    """Rewrite ``directory``'s report.html, if it has one, so that its embedded figures are the new ones."""
    from .outputs import report

    return [_write_report(directory, kind)] if (directory / report.NAME).is_file() else []


def _write_report(directory: Path, kind: str) -> Path:
    """Write ``directory``'s report.html, listed in the manifest (mjtrack's own, for a later --force); a
    report.html the manifest does not list with its present hash is someone else's, and is never replaced."""
    from .outputs import files, report

    page = directory / report.NAME
    if (page.exists() or page.is_symlink()) and not files.owned(directory, report.NAME):
        raise ConfigError("dir", f"refusing to replace {page}: mjtrack did not write it (its manifest does not "
                                 "list it with this content)")
    try:
        path = report.write(directory, kind)
    except OSError as exc:
        raise ConfigError("dir", f"cannot write {directory / report.NAME}: {exc.strerror or exc}") from None
    return path


def cmd_compare(args) -> int:
    with _signals.deferred():
        from .inputs import scenario as scenario_mod
        from .studies.compare import compare
        from .outputs import rundir

    raw = scenario_mod.load(find(args.scenario), args.overrides)
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    out = rundir.check_dir_target("--out", args.out, args.force, kind="comparison")
    record = compare(raw, names, out, plant=args.plant, force=args.force, figures=not args.no_figures,
                     progress=lambda name, total: _Progress(total, name, args.quiet), report=not args.no_report)
    for name, m in record["controllers"].items():
        print(f"{name}: {m['status']} - final error {m['final_position_error_m']:.4g} m, max |u1| "
              f"{m['max_abs_u1']:.3g}, max |u2| {m['max_abs_u2']:.3g}")
    print(f"-> {out}")
    return 0 if all(m["status"] == "ok" for m in record["controllers"].values()) else EXIT_DIVERGED


def cmd_render(args) -> int:
    with _signals.deferred():
        from .inputs import scenario as scenario_mod
        from .outputs.summary import read_run
        from .outputs.video import frame_rows, frame_times

    run_dir = read_run(args.dir, need_scenario=True)
    # the directory may be anyone's: its scenario's controller is never imported, only its vehicle and timing read
    setup = scenario_mod.build(scenario_mod.load(args.dir / "scenario.toml"), with_controller=False)
    opts = _video_options(args, setup)
    rows = run_dir.frames if run_dir.frames is not None else frame_rows(run_dir.columns, run_dir.data,
                                                                         setup.vehicle.model.dim)
    # Each frame shows the logged state nearest its time: exact when the grids agree.
    import numpy as np

    want = frame_times(rows[-1, 0], opts, setup.timestep)
    idx = np.clip(np.searchsorted(rows[:, 0], want - 0.5 * setup.timestep), 0, len(rows) - 1)
    from .outputs import rundir

    rundir.clean_stale(opts.path)
    _render(setup, rows[idx], opts, args.quiet, args.force)
    print(opts.path)
    return 0


def cmd_identify(args) -> int:
    with _signals.deferred():
        import numpy as np

        from . import vehicles
        from .outputs.figures import identified_fit
        from .vehicles.identify import AXES, fit_diagonal, towing_runs
        from .outputs import files, rundir

    veh = vehicles.load(args.vehicle)
    if not (veh.mjmodel.geom_fluid[:, 0] > 0).any():
        raise ConfigError("vehicle", f"{veh.name} has no fluid ellipsoid to identify")
    out = rundir.check_dir_target("--out", args.out, args.force)
    data = towing_runs(veh.mjmodel)
    coef = fit_diagonal(data)
    rundir.clean_stale(out)
    tmp = rundir.make_temp(out)
    try:
        lines = [f"# Diagonal hydrodynamics of {veh.path.name}, fitted to MuJoCo towing runs:",
                 "# F_i = -(lin + quad |x_i|) x_i on each body axis (N, N m; x in m/s or rad/s)."]
        lines += [f"{k} = {v!r}" for k, v in coef.items()]
        files.write(tmp, "coefficients.toml", "\n".join(lines) + "\n")
        cols = [f"{a}" for a in AXES] + [f"F_{a}" for a in AXES]
        table = np.column_stack([data.speeds[a] for a in AXES] + [data.forces[a] for a in AXES])
        with files.opened(tmp, "towing.csv") as f:
            np.savetxt(f, table, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
        identified_fit(data, coef, tmp, "fit.png")
        rundir.mark_run(tmp, command="identify")
        rundir.publish(tmp, out, args.force)
    except BaseException:
        rundir.discard(tmp)
        raise
    for k, v in coef.items():
        print(f"{k:8s} {v:.6g}")
    return 0


def _searching(run, out: str):
    """``run()``, saying on an interrupt where the finished simulations are and how to go on."""
    try:
        return run()
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and Path(out, "evaluations.csv").is_file():
            print(f"mjtrack: the finished simulations are in {Path(out, 'evaluations.csv')}; add --resume to go on",
                  file=sys.stderr)
        raise


def cmd_falsify(args) -> int:
    with _signals.deferred():
        from .studies import falsify

    f = falsify.load(find(args.file, campaigns_dir(), "falsify"), optimizer=args.optimizer, overrides=args.overrides,
                     budget=args.budget, trials=args.trials)
    result = _searching(lambda: falsify.run(f, args.out, workers=args.workers, scheduler=args.scheduler,
                                            resume=args.resume, force=args.force, quiet=args.quiet,
                                            report=not args.no_report), args.out)
    print(f"{falsify.describe(result)}; {result['wall_time_s']:.1f} s -> {args.out}")
    return 0


def cmd_margins(args) -> int:
    with _signals.deferred():
        from .studies import margins

    m = margins.load(find(args.file, campaigns_dir(), "margins"), overrides=args.overrides, budget=args.budget)
    result = _searching(lambda: margins.run(m, args.out, workers=args.workers, scheduler=args.scheduler,
                                            resume=args.resume, force=args.force, quiet=args.quiet,
                                            report=not args.no_report), args.out)
    print(f"{margins.describe(result)}; {result['wall_time_s']:.1f} s -> {args.out}")
    return 0


def cmd_report(args) -> int:
    with _signals.deferred():
        from .outputs import report

    print(_write_report(args.dir, report.kind_of(args.dir)))
    return 0


def cmd_compile(args) -> int:
    """Every shipped (vehicle, controller) pair's compiled code into numba's cache (``mjtrack.sim.precompile``)."""
    import time

    from .sim import precompile
    from .inputs import scenario as scenario_mod
    from .support._jit import CACHE_DIR, JIT
    from .studies.campaign.execute import available_cores

    if not JIT:
        print("mjtrack compile: MJTRACK_NO_JIT=1 is set, so nothing is compiled")
        return 0
    jobs = available_cores() if args.jobs is None else args.jobs
    if jobs < 1:
        raise ConfigError("--jobs", f"expected a positive number of processes, got {jobs}")
    paths = [find(a) for a in args.scenarios] or precompile.targets()
    for path in paths:  # every bad name or file is one line here, before any process starts
        scenario_mod.load(path, [precompile.DURATION])
    if not args.quiet:
        print(f"compiling for {len(paths)} scenarios ({', '.join(p.stem for p in paths)}), {jobs} at a time: a "
              "minute or two each on a cold cache, a second or two once cached", flush=True)
    t0 = time.perf_counter()
    precompile.compile_all(jobs, paths,
                           None if args.quiet else (lambda name, s: print(f"  {name}: {s:.1f} s", flush=True)))
    print(f"compiled for {len(paths)} scenarios in {time.perf_counter() - t0:.0f} s into {CACHE_DIR}")
    return 0


def _utf8_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every argument's text as UTF-8 can encode it, else the one-line error naming its option: a path whose
    bytes are not UTF-8 would be written into scenario.toml and report.html after the run (``utf8``)."""
    from .support.text import utf8

    actions = list(parser._actions)
    for action in parser._actions:  # the command's own options, from its subparser
        if isinstance(action, argparse._SubParsersAction) and getattr(args, "command", None) in action.choices:
            actions += action.choices[args.command]._actions
    names = {a.dest: (max(a.option_strings, key=len) if a.option_strings else a.dest) for a in actions}
    for dest, value in vars(args).items():
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(v, (str, Path)):
                utf8(names.get(dest, dest), str(v))
    try:  # a relative path is made absolute against it, and written so into report.html's replays (pass 15)
        here = os.getcwd()
    except OSError:
        return
    utf8("the working directory", here)


COMMANDS = {"compile": cmd_compile, "falsify": cmd_falsify, "margins": cmd_margins, "run": cmd_run, "compare": cmd_compare, "campaign": cmd_campaign, "list": cmd_list,
            "plot": cmd_plot, "render": cmd_render, "identify": cmd_identify, "report": cmd_report}


class _Guarded:
    """A stream that no one can read (a closed descriptor, `>&-`; a full disk, `> /dev/full`): what mjtrack
    would print there is dropped, and never changes its exit code. A reader that has gone (EPIPE) still
    raises: ``main`` ends as SIGPIPE would."""

    def __init__(self, stream, escape: bool = True):
        self._stream, self._escape = stream, escape

    @property
    def raw(self) -> "_Guarded":
        """The same stream, its text not escaped: for the progress bar, whose carriage returns are its own."""
        return _Guarded(self._stream, escape=False)

    def write(self, text):
        try:
            if self._stream is None:
                return len(text)
            # every line mjtrack prints passes here, a scenario's name and a controller's text included
            return self._stream.write(shown(text) if self._escape else text)
        except BrokenPipeError:
            raise
        except (OSError, ValueError):
            return len(text)

    def flush(self):
        try:
            if self._stream is not None:
                self._stream.flush()
        except BrokenPipeError:
            raise
        except (OSError, ValueError):
            pass

    def isatty(self):
        try:
            return self._stream is not None and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit code (see the module docstring)."""
    saved = _signals.SAVED or {s: signal.getsignal(s) for s in _signals.SIGNALS}
    _signals.startup()
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Guarded(sys.stdout), _Guarded(sys.stderr)
    global _PHASES
    _PHASES = Phases()
    try:
        from .outputs.rundir import OutputError

        provenance.begin(["mjtrack", *(sys.argv[1:] if argv is None else argv)])
        parser = _parser()
        args = parser.parse_args(argv)
        _utf8_arguments(parser, args)
        if args.command != "list":  # which reads names and descriptions only (a cold list: an import's time)
            with _PHASES.phase("importing"):
                from .support import _gl  # noqa: F401  (before MuJoCo loads: it picks the GL backend)
                # The heavy imports (numpy, scipy, MuJoCo, numba), while a signal still ends the process at
                # once: an exception raised in the middle of an import can surface as anything.
                from .inputs import scenario  # noqa: F401
                from .sim import runner  # noqa: F401
                from .outputs import rundir, summary  # noqa: F401
        _signals.running()
        # What mjtrack has to say it says in its own lines. A library's warning is not the user's to read: numpy's
        # overflow in a check whose value is refused on the next line (pass 16: a quaternion of 1e308 gave three
        # lines, not one), matplotlib's log axis for a campaign whose errors are all 0.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code = COMMANDS[args.command](args)
        sys.stdout.flush()  # here, not at exit: a reader that has gone is then a BrokenPipeError below
        return code
    except BrokenPipeError:  # `mjtrack list | head`: the reader has gone, so there is no one to tell
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's own flush at exit fails too
        return _signals.exit_code(signal.SIGPIPE)
    except OutputError as exc:
        print(f"mjtrack: error: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except MjtrackError as exc:
        print(f"mjtrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BaseException as exc:
        sig = _signals.interrupting(exc)
        if sig is None:
            raise
        if isinstance(sig, KeyboardInterrupt):
            print("mjtrack: interrupted; temporaries removed, nothing half-written left", file=sys.stderr)
            return _signals.exit_code(signal.SIGINT)
        print(f"mjtrack: terminated by {signal.Signals(sig.signum).name}; temporaries removed, nothing "
              "half-written left", file=sys.stderr)
        return _signals.exit_code(sig.signum)
    finally:
        sys.stdout, sys.stderr = streams
        provenance.begin(None)  # a caller in Python goes on with its own command line
        if argv is None:  # the command line: the process ends next
            _signals.closing()
        else:  # a caller in Python keeps its own handlers
            for s, h in saved.items():
                if h is not None:
                    signal.signal(s, h)


if __name__ == "__main__":
    sys.exit(main())
