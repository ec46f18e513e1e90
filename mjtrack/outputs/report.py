"""report.html: one self-contained page for a run, campaign, comparison, falsification or margins directory.

The page is rendered by Jinja2 from ``templates/report.html.j2`` with the figures embedded as data URIs,
its style inline and no script, so it opens offline, from a mail attachment or a CI artifact, and makes no
network request. It reads only what the directory's JSON and tables say: every number it shows carries its
JSON key (``data-key``) and exact value (``data-value``), which the browser test compares with the file.
"""

from __future__ import annotations

import base64
import contextlib
import contextvars
import csv
import functools
import io
import json
import math
import os
import shlex
import sys
import urllib.parse
from pathlib import Path

from ..errors import ConfigError
from ..inputs import provenance
from ..inputs.scenario import get_path
from . import files, rundir
from ..control.protocol import printable

NAME = "report.html"
#: What writing the page puts in a directory (``write``: the page, through its temporary), for marks.
FILES = (NAME, f".{NAME}.tmp")
#: Each kind of output directory, by its mark, and the JSON record that describes it.
RECORDS = {"run": "summary.json", "campaign": "campaign.json", "comparison": "comparison.json",
           "falsify": "falsify.json", "margins": "margins.json"}
#: The page's sections, in the template's order; a kind fills those it has.
SECTIONS = ("message", "numbers", "theorem1", "checks", "requirements", "varied", "samples", "trials", "margins",
            "controllers", "reruns", "figures", "scenario_text")
#: Campaign samples shown with the command that replays each.
WORST = 5


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


class _Number:
    """A value shown rounded, carrying its JSON key and its exact value for a reader (and the test)."""

    def __init__(self, label: str, key: str, value, unit: str = ""):
        self.label, self.key, self.value, self.unit = label, key, value, unit

    @property
    def text(self) -> str:
        return _fmt(self.value) + (f" {self.unit}" if self.unit and self.value is not None else "")

    @property
    def exact(self) -> str:
        return json.dumps(self.value)


def _numbers(record: dict, spec, prefix: str = "") -> list[_Number]:
    """The values of ``record`` that ``spec`` names (label, dotted key, unit) and it has; each cell's key is
    ``prefix`` + key, its path from the top of the JSON file (``record`` may be a part of it)."""
    return [_Number(label, prefix + key, get_path(record, key), unit) for label, key, unit in spec
            if get_path(record, key) is not None or key in record]


#: The notes a page has printed, while ``render`` makes it: each once (ten samples that replay one edited
#: campaign.toml are one line, not ten).
_SAID: contextvars.ContextVar[set | None] = contextvars.ContextVar("mjtrack_report_said", default=None)


def _note(text: str) -> None:
    said = _SAID.get()
    if said is not None:
        if text in said:
            return
        said.add(text)
    print(f"mjtrack: report: {text}", file=sys.stderr)


def _read(directory: Path, rel: str) -> bytes | None:
    """``directory/rel`` through the one reader (``files.read_bytes``: no link followed, regular files only,
    never blocking); None if it is absent, and None with a one-line note if it is a link or not a regular
    file: the page shows the directory's own files, and leaves out one it cannot vouch for as a missing one."""
    try:
        files.check_sources(directory, [rel])
        return files.read_bytes(directory, rel)
    except ConfigError as exc:  # edited in a directory mjtrack marked: the page vouches only for mjtrack's files
        _note(f"left out {exc}")
        return None
    except FileNotFoundError:
        return None
    except ValueError as exc:
        _note(f"left out {Path(directory) / rel}: {exc}")
        return None


def _text(directory: Path, rel: str) -> str | None:
    raw = _read(directory, rel)
    return None if raw is None else raw.decode("utf-8")


def _href(*names: str) -> str | None:
    """A link to ``names`` (path components, from the directory's records) below the page, or None (no link)
    for one that is not a single name: each quoted whole, behind ``./``, so no name can make it a URL of
    another scheme (``javascript:``) or leave the directory. Every href the page has is made here."""
    if any(n in ("", ".", "..") or "/" in n for n in names):
        return None
    return "./" + "/".join(urllib.parse.quote(n, safe="") for n in names)


def _figures(directory: Path, names=None) -> list[dict]:
    if names is None:
        try:  # listed by descriptor: a symlinked figures/ is never listed through
            with files.directory(directory, ("figures",), follow=True) as fd:
                names = sorted(f"figures/{n}" for n in os.listdir(fd) if n.endswith(".png") and not n.startswith("."))
        except (OSError, files.UnsafeOutput):
            names = []
    out = []
    for name in names:
        data = _read(directory, name)
        if data is not None:
            out.append({"name": name, "uri": f"data:image/png;base64,{base64.b64encode(data).decode()}"})
    return out


#: ``provenance.now`` of each record's inputs, while ``render`` makes a page: read once a page, not once a command
#: (a campaign's worst samples all replay one campaign.toml, and hash the same files).
_NOW: contextvars.ContextVar[dict | None] = contextvars.ContextVar("mjtrack_report_now", default=None)


def _now(reads: dict) -> dict:
    memo = _NOW.get()
    key = tuple(sorted(reads))
    if memo is None:
        return provenance.now(reads)
    if key not in memo:
        memo[key] = provenance.now(reads)
    return memo[key]


def _reads(record: dict | None) -> dict | None:
    """What the runs of ``record`` read outside its directory (its provenance's ``inputs``); None if it
    does not say, or says it in another shape than mjtrack writes (or without the versions it always has)."""
    prov = record.get("provenance") if isinstance(record, dict) else None
    reads = prov.get("inputs") if isinstance(prov, dict) else None
    ok = isinstance(reads, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in reads.items())
    # every record mjtrack writes names the versions: one without them (``{}``) vouches for nothing
    return reads if ok and all(v in reads for v in provenance.VERSION_LABELS) else None


def _replay(verb: str, directory: Path, shown: Path, rel: str, out: Path, plant: str | None = None,
            *extra: str, reads: dict | None = None) -> str | None:
    """The one maker of the page's commands: ``mjtrack VERB SOURCE [EXTRA] [--plant PLANT] --out OUT``.

    Every argument is a fact of the directory's own records, never the command line as typed: both paths
    absolute (the page travels, and is read from another directory than the one mjtrack ran in), and the
    plant the record says its runs were made on (a run of the continuous-time plant, or a witness found
    there, is another trajectory on MuJoCo's).

    Parameters
    ----------
    verb : str
        ``run``, or ``campaign`` for a campaign's ``--sample``.
    directory, shown : Path
        The directory the page is made from, and the one its commands name (where a temporary is about to be
        published).
    rel : str
        The scenario (or campaign) file the command reads, inside the directory. One that is not as mjtrack
        wrote it (``files.check_sources``) gets no command, and a note on stderr.
    out : Path
        Where the replay writes.
    plant : str or None
        The record's ``plant``; None or ``mujoco`` (the command line's default) adds no ``--plant``.
    *extra : str
        Arguments after ``source`` (``--sample I``).
    reads : dict or None
        The record's ``inputs`` (``_reads``): every file outside the directory that the command reads
        (a vehicle's MJCF, a controller's modules, a campaign's scenario), mjtrack's sources and MuJoCo's
        and numpy's versions. Any of them changed since the run (``provenance.now``), or a record that
        does not name them, gets no command, and a note on stderr.

    Returns
    -------
    str or None
        The command, quoted for a POSIX shell; None for a file edited since mjtrack wrote it, or an input
        that is not as the run read it.
    """
    try:  # a command replays only what mjtrack wrote (pass 18: an edited witness kept its command, no note)
        files.check_sources(directory, [rel])
        files.read_bytes(directory, rel)  # and is there, as a regular file (pass 20: a link there kept its command)
    except ConfigError as exc:
        _note(f"left out the command that replays {exc}")
        return None
    except FileNotFoundError:
        _note(f"left out the command that replays {printable(str(directory / rel))}: it is gone")
        return None
    except ValueError as exc:
        _note(f"left out the command that replays {printable(str(directory / rel))}: {exc}")
        return None
    # ... and only from what the run read (pass 19: an edited scenario beside a campaign kept its command)
    stale = ["its record does not name the files a replay reads"] if reads is None else [
        f"{label} is not as the run read it" for label in provenance.changed(reads, _now(reads))]
    if stale:
        _note(f"left out the command that replays {printable(str(directory / rel))}: {stale[0]}"
              + (f" (and {len(stale) - 1} more)" if len(stale) > 1 else ""))
        return None
    plant_args = ("--plant", str(plant)) if plant not in (None, "mujoco") else ()
    return shlex.join(["mjtrack", verb, os.path.abspath(shown / rel), *map(str, extra), *plant_args,
                       "--out", os.path.abspath(out)])


def _theorem1(t1: dict | None) -> dict | None:
    if not t1:
        return None
    checks = []
    for name, label in (("error_bound", "error bound (9)"), ("decay", "decay (15)")):
        c = t1.get(name) or {}
        checks.append({"label": label, "holds": c.get("holds"),
                       "numbers": _numbers(t1, [("smallest margin", f"{name}.margin_min", ""),
                                                ("robustness", f"{name}.robustness", ""),
                                                ("first violation at", f"{name}.t_first_violation_s", "s")],
                                           "theorem1.")})
    return {"holds": t1.get("holds"), "vacuous": t1.get("vacuous"), "vacuous_reason": t1.get("vacuous_reason"),
            "checks": checks,
            "numbers": _numbers(t1, [("epsilon", "epsilon_m", "m"), ("lambda", "lambda_per_s", "/s"),
                                     ("certified", "certified", ""), ("bounded", "bounded", "")], "theorem1.")}


def _run(directory: Path, summary: dict, shown: Path) -> dict:
    numbers = _numbers(summary, [
        ("status", "status", ""), ("final error", "final_position_error_m", "m"),
        ("mean error, last 10 %", "mean_position_error_last_10pct_m", "m"),
        ("largest error", "max_position_error_m", "m"), ("steps", "steps", ""),
        ("simulated", "duration_s", "s"), ("wall time", "wall_time_s", "s"), ("max |u1|", "max_abs_u1", ""),
        ("max |u2|", "max_abs_u2", ""), ("smallest sigma(B)", "min_sigma_B", "")])
    return {"numbers": numbers, "message": summary.get("message"),
            "theorem1": [{"title": "Theorem 1", "t1": _theorem1(summary.get("theorem1"))}],
            "requirements": [{"name": k, "robustness": _Number(k, f"requirements.{k}", v)}
                             for k, v in (summary.get("requirements") or {}).items()],
            "scenario_text": _text(directory, "scenario.toml"),
            "reruns": [{"what": "this run", "command": _replay("run", directory, shown, "scenario.toml", Path(f"{shown}-rerun"),
                                                               summary.get("plant"), reads=_reads(summary))}],
            "figures": _figures(directory)}


def _float(x: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _checks(t1: dict) -> list[dict]:
    out = []
    for name, c in (t1.get("checks") or {}).items():
        out.append({"name": name, "numbers": _numbers(t1, [
            ("runs judged", f"checks.{name}.runs", ""), ("held", f"checks.{name}.held", ""),
            ("violated", f"checks.{name}.violated", ""), ("fraction held", f"checks.{name}.fraction_held", ""),
            ("violation probability, 95 % upper bound", f"checks.{name}.violation_upper_95", "")], "theorem1.")})
    return out


def _campaign(directory: Path, agg: dict, shown: Path) -> dict:
    from ..inputs.tomlfile import parse_toml

    raw = _read(directory, "campaign.toml")
    spec = {}
    if raw is not None:
        with contextlib.suppress(ConfigError):  # not a campaign's TOML: its text is still shown
            spec = parse_toml(raw, directory / "campaign.toml", "campaign")[0]
    varied = [{"key": k, "what": json.dumps(v)} for k, v in (spec.get("vary") or {}).items()]
    varied += [{"key": k, "what": f"grid {json.dumps(v)}"} for k, v in (spec.get("grid") or {}).items()]
    table = _read(directory, "runs.csv")  # read here, not by campaign.store: outputs import no campaign code
    rows = [] if table is None else list(csv.DictReader(io.StringIO(table.decode("utf-8"), newline="")))
    # The worst first: any run that did not finish "ok", then the largest final errors.
    worst = sorted(rows, key=lambda r: (r["status"] == "ok", -_float(r.get("final_position_error_m"))))[:WORST]
    t1 = agg.get("theorem1") or {}
    return {"numbers": _numbers(agg, [("samples", "samples", ""), ("completed", "completed", ""),
                                      *((f"status {k}", f"status_counts.{k}", "") for k in agg.get("status_counts", {})),
                                      ("final error, median", "final_position_error_m.median", "m"),
                                      ("final error, p95", "final_position_error_m.p95", "m"),
                                      ("final error, max", "final_position_error_m.max", "m"),
                                      ("runs of the law", "theorem1.runs_with_law", ""),
                                      ("judged", "theorem1.judged", ""), ("vacuous", "theorem1.vacuous", ""),
                                      ("uncertified", "theorem1.uncertified", ""),
                                      ("wall time", "wall_time_s", "s"), ("workers", "workers", "")]),
            "varied": varied, "checks": [{"title": "Theorem 1", "rows": _checks(t1)}] if t1.get("checks") else [],
            "scenario_text": None if raw is None else raw.decode("utf-8"),
            "samples": [{"sample": r["sample"], "status": r["status"],
                         "error": _fmt(_float(r.get("final_position_error_m"))),
                         # no --plant: a campaign's sample runs on the plant its file gives it (plant_for)
                         "command": _replay("campaign", directory, shown, "campaign.toml", Path(f"{shown}-sample{r['sample']}"),
                                            None, "--sample", r["sample"], reads=_reads(agg))} for r in worst],
            "figures": _figures(directory)}


def _nested_reads(directory: Path, name: str) -> dict | None:
    """A comparison's controller's run's ``inputs``, from its own summary.json (each run reads its own module)."""
    raw = _read(directory, f"{name}/summary.json")
    try:
        return None if raw is None else _reads(json.loads(raw))
    except ValueError:
        return None


def _comparison(directory: Path, record: dict, shown: Path) -> dict:
    keys = [("final error", "final_position_error_m", "m"), ("mean error, last 10 %", "mean_position_error_last_10pct_m",
                                                           "m"), ("max |u1|", "max_abs_u1", ""), ("max |u2|", "max_abs_u2", "")]
    controllers = []
    for name, m in (record.get("controllers") or {}).items():
        href = _href(name, NAME)
        controllers.append({"name": name, "status": m.get("status"),
                            "numbers": [_Number(label, f"controllers.{name}.{k}", m.get(k), unit) for label, k, unit in keys],
                            "report": href if href and (directory / name / NAME).is_file() else None})
    return {"controllers": controllers, "figures": _figures(directory, ["comparison.png"]),
            "reruns": [{"what": name, "command": _replay("run", directory, shown, f"{name}/scenario.toml", Path(f"{shown}-{name}"),
                                                         record.get("plant"), reads=_nested_reads(directory, name))}
                       for name in record.get("controllers", {})]}


def _falsify(directory: Path, record: dict, shown: Path) -> dict:
    trials = []
    for t in record.get("per_trial", []):
        w = t.get("witness")
        trials.append({"trial": t.get("trial"), "falsified": t.get("falsified"), "simulations": t.get("simulations"),
                       "robustness": _fmt(t.get("robustness_min")), "status": t.get("status"),
                       "command": _replay("run", directory, shown, w, Path(f"{shown}-trial{t.get('trial')}"),
                                          record.get("plant"), reads=_reads(record))
                       if w else None})
    return {"numbers": _numbers(record, [
        ("objective", "objective", ""), ("optimizer", "optimizer", ""), ("trials", "trials", ""),
        ("budget per trial", "budget", ""), ("falsified trials", "falsified_trials", ""),
        ("falsification rate", "falsification_rate", ""), ("simulations, mean", "simulations_mean", ""),
        ("simulations, median", "simulations_median", ""), ("smallest robustness", "robustness_min", ""),
        ("worst trial", "worst_trial", ""), ("worst rerun bit-identical", "worst_rerun.bit_identical", ""),
        ("simulated", "simulated", ""), ("wall time", "wall_time_s", "s")]),
        "trials": trials, "figures": _figures(directory),
        "scenario_text": _text(directory, "falsify.toml")}


def _margins(directory: Path, record: dict, shown: Path) -> dict:
    paths = []
    for kind in ("directions", "rays"):
        for k, e in enumerate(record.get(kind, [])):
            rerun = {}
            for what in ("witness", "held_scenario"):
                w = e.get(what)
                rerun[what] = _replay("run", directory, shown, w, Path(f"{shown}-{Path(w).stem}"),
                                        record.get("plant"), reads=_reads(record)) if w else None
            paths.append({"name": e.get("name"), "objective": e.get("objective"), "key": e.get("key", "ray"), "from": _fmt(e.get("from")),
                          "to": _fmt(e.get("to")),
                          "held": _Number("held up to", f"{kind}.{k}.held_up_to", e.get("held_up_to")),
                          "broken": _Number("broken at", f"{kind}.{k}.broken_at", e.get("broken_at")),
                          "monotone": e.get("monotone"), "simulations": e.get("simulations"), **rerun})
    return {"numbers": _numbers(record, [
        ("tolerance", "tolerance", ""), ("budget per level", "budget", ""),
        ("optimizer at each level", "optimizer", ""), ("plant", "plant", ""), ("simulated", "simulated", ""),
        ("wall time", "wall_time_s", "s")]),
        "margins": {"held_means": record.get("held_means"), "paths": paths}, "figures": _figures(directory),
        "scenario_text": _text(directory, "margins.toml")}


def _provenance(block: dict | None) -> list[tuple[str, str]]:
    if not block:
        return []
    git = block.get("git")
    rows = [("mjtrack", block.get("mjtrack")),
            ("git", None if git is None else f"{git.get('commit')}{' (dirty)' if git.get('dirty') else ''}"),
            ("python", block.get("python")),
            *((name, v) for name, v in (block.get("libraries") or {}).items()),
            ("platform", block.get("platform")), ("cpu", block.get("cpu")),
            ("command", shlex.join(block.get("command") or [])), ("started", block.get("started"))]
    rows += [(f"sha256 {Path(f).name}", h) for f, h in (block.get("input_files_sha256") or {}).items()]
    return [(k, _fmt(v)) for k, v in rows]


def kind_of(directory: Path) -> str:
    """The kind of output ``directory`` holds, by its mark; a one-line ConfigError otherwise."""
    kind = rundir.mark_kind(directory)
    if kind not in RECORDS:
        what = "no mjtrack mark" if kind is None else f"an mjtrack {kind} directory"
        raise ConfigError("dir", f"{directory} has {what}; a report is made for a run, campaign, comparison, "
                                 "falsify or margins directory")
    return kind


def render(directory: Path, kind: str | None = None, shown_as: Path | None = None) -> str:
    """The report page of ``directory`` as HTML text; its commands name the directory ``shown_as`` (where a
    temporary is about to be published; default ``directory``)."""
    kind = kind or kind_of(directory)
    path = directory / RECORDS[kind]
    files.check_sources(directory, [RECORDS[kind]])
    try:
        record = files.read_json(path)
    except (OSError, ValueError) as exc:
        raise ConfigError("dir", f"cannot read {path} ({exc.strerror if isinstance(exc, OSError) else exc})") from None
    said, now = _SAID.set(set()), _NOW.set({})
    try:
        return _render(directory, kind, path, record, shown_as)
    finally:
        _SAID.reset(said)
        _NOW.reset(now)


def _render(directory: Path, kind: str, path: Path, record, shown_as: Path | None) -> str:
    make = {"run": _run, "campaign": _campaign, "comparison": _comparison, "falsify": _falsify, "margins": _margins}
    # The directory's files are the user's to edit (and to rehash in the manifest): a field of another type than
    # mjtrack writes is a record this mjtrack did not write, said in one line, not a traceback from deep inside.
    try:
        body = dict.fromkeys(SECTIONS) | make[kind](directory, record, Path(shown_as or directory))
        name = record.get("scenario") if kind in ("run", "comparison") else record.get(
            {"campaign": "campaign", "falsify": "falsification", "margins": "margins"}[kind])
        return _template().render(kind=kind, name=name, record_name=RECORDS[kind], body=body,
                                  provenance=_provenance(record.get("provenance")), status=record.get("status"))
    except (TypeError, AttributeError, KeyError, IndexError, ValueError, RecursionError, UnicodeDecodeError) as exc:
        raise ConfigError("dir", f"{directory} holds what this mjtrack did not write ({path.name} or a file beside "
                                 f"it: {type(exc).__name__}: {printable(str(exc))[:200]})") from None


@functools.cache
def _template():
    """The page's template, loaded and compiled once per process (a campaign may write many pages)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("mjtrack.outputs", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template("report.html.j2")


def write(directory: Path, kind: str | None = None, shown_as: Path | None = None) -> Path:
    """Write ``directory/report.html`` (atomically: a reader never sees half a page) and return its path."""
    out = directory / NAME
    files.write(directory, NAME, render(directory, kind, shown_as))
    return out
