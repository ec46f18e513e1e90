"""What a result was computed from: every file and version that decides a run's numbers, hashed.

``--resume`` compares these with the ones a campaign began with, so that rows computed from two
different models (an MJCF edited between the runs, say) are never mixed in one table. ``record``
is the ``provenance`` block of every summary.json, campaign.json, comparison.json and falsify.json:
which mjtrack (and commit), which libraries, which machine, which command, and each input file's
SHA-256, so that a result can be traced and a changed input noticed.
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import importlib.metadata
import platform
import sys
from pathlib import Path

from ..support.digest import git, sha

#: The command line and the start time of this process's command (``begin``; the CLI calls it).
_COMMAND: list[str] | None = None
_STARTED: str | None = None
#: Libraries whose versions decide the numbers (numba's compiled code, scipy's integrators).
LIBRARIES = ("mujoco", "numpy", "scipy", "numba")

def _module_file(target: str) -> Path | None:
    from ..control.closure import locate  # find_spec would import a dotted target's packages: the user's code

    f = locate(target.partition(":")[0])
    return Path(f) if f else None


def inputs(setup, vehicles=(), targets=()) -> dict[str, str]:
    """label -> hash of everything outside the scenario's text that decides its rows: mjtrack's sources,
    MuJoCo's and numpy's versions, every file the vehicle's MJCF reads, and a user controller's module
    closure; and for a campaign, the same of each of ``vehicles`` and ``targets`` (the MJCF paths and the
    ``controller.target`` values its [vary] or [grid] can give).

    Each file is hashed, and so is where each was found (``vehicle includes``, ``controller closure``):
    a file put where MuJoCo or the import system looks first (an include beside the top model, a
    package that shadows a helper module) changes what a run reads without changing any file it read.
    """
    from ..control.closure import static_closure
    from ..vehicles.mjcf import mjcf_files  # here: the vehicles import numpy and MuJoCo, the CLI's list does not

    out = _versions()
    for path in (setup.vehicle.path, *vehicles):
        found = mjcf_files(path)
        out[f"vehicle includes {Path(path).absolute()}"] = _listing(found)
        for f in found:
            out[f"vehicle file {f}"] = sha(f)
    user = _controller_files(setup)
    listed = []
    for t in targets:  # found as the parent finds them, without running them: a row's child imports each
        try:
            listed.append((t, [Path(f) for f in static_closure(t)]))
        except (OSError, ValueError, SyntaxError, RecursionError):
            listed.append((t, []))
    for target, files in ([user] if user is not None else []) + listed:
        out[f"controller closure {target}"] = _found_now("controller closure", target)
        for f in files:
            out[f"controller module {f}"] = _module_value(Path(f))
        if not files:
            out[f"controller module {target}"] = "not found"
    return out


def _module_value(f: Path) -> str:
    """A controller module's hash, and whether it is still the file its module name finds on ``sys.path``:
    ``sha(f)``, or "shadowed by OTHER" where a package or module now found first for that name is another
    (pass 21: a helper imported by a computed name, which no static closure sees, was shadowed by a package).
    A file under no ``sys.path`` entry (a controller that put its own directory there) is its hash alone."""
    from ..control.closure import locate

    import os

    real = os.path.realpath(f)
    names = []
    for entry in dict.fromkeys(os.path.realpath(e) for e in sys.path if isinstance(e, str)):
        rel = os.path.relpath(real, entry) if real.startswith(entry.rstrip(os.sep) + os.sep) else None
        if rel is None or not rel.endswith(".py"):
            continue
        dotted = rel[:-3].split(os.sep)
        dotted = dotted[:-1] if dotted[-1] == "__init__" else dotted
        if dotted and all(d.isidentifier() for d in dotted):
            names.append(".".join(dotted))
    found = [locate(n) for n in names]
    if names and not any(g is not None and os.path.realpath(g) == real for g in found):
        return f"shadowed by {next((g for g in found if g), 'nothing')}"
    return sha(f)


def _listing(paths) -> str:
    """A hash of where a run's files were found, in the order found: which files, not what they hold."""
    return hashlib.sha256("\n".join(map(str, paths)).encode()).hexdigest()[:16]


def _found_now(kind: str, what: str) -> str:
    """``_listing`` of a vehicle's MJCF files or a controller target's closure, found again now (never
    importing the user's code: ``static_closure`` reads its text); "unreadable" where the search fails."""
    from ..control.closure import static_closure
    from ..errors import ConfigError
    from ..vehicles.mjcf import mjcf_files

    try:
        return _listing(mjcf_files(Path(what)) if kind == "vehicle includes" else static_closure(what))
    except (ConfigError, OSError, ValueError, SyntaxError, RecursionError):
        return "unreadable"


def _controller_files(setup) -> tuple[str, list[Path]] | None:
    """(target, the files of its closure) for a user's ``controller.type = "python"``; None otherwise.

    The closure is every module its import brought in from outside the standard library, site-packages
    and mjtrack (``mjtrack.control.closure.closure``, reported by the child that built it): a helper
    module the controller imports decides its numbers as much as the target's own file does.
    """
    ctl = setup.raw.get("controller", {})
    if not (ctl.get("type") == "python" and isinstance(ctl.get("target"), str)):
        return None
    files = setup.controller_files
    if not files and setup.controller is None:  # a setup built without its controller (a campaign's base)
        f = _module_file(ctl["target"])
        files = [] if f is None else [str(f)]
    return ctl["target"], [Path(f) for f in files]


def changed(before: dict[str, str], now: dict[str, str]) -> list[str]:
    """The labels whose hash differs between two ``inputs`` records (added and removed ones too)."""
    return [k for k in {**before, **now} if before.get(k) != now.get(k)]


#: The labels of ``inputs`` that name a file (``FILE_LABELS``, then a space and its path), and of the ones
#: that name a version: what ``now`` can read again without the setup that made them.
FILE_LABELS = ("vehicle file", "controller module", "scenario file")
VERSION_LABELS = ("mjtrack sources", "mujoco", "numpy")
#: The labels that hash where a run's files were found (``_listing``), each then a space and its root.
LISTING_LABELS = ("vehicle includes", "controller closure")


def _versions() -> dict[str, str]:
    """The ``VERSION_LABELS``' values in this process: what ``inputs`` records and ``now`` reads again."""
    import mujoco
    import numpy

    from ..support import _jit

    return dict(zip(VERSION_LABELS, (_jit.SOURCE_HASH, mujoco.__version__, numpy.__version__)))


def _file_kind(label: str) -> str | None:
    return next((k for k in (*FILE_LABELS, *LISTING_LABELS) if label.startswith(k + " ")), None)


def replayed(inputs: dict[str, str]) -> dict[str, str]:
    """The part of an ``inputs`` record that a replay reads: its files and versions, not a search's own
    settings (``falsify.optimizer``), which the directory's copy of its file holds."""
    return {k: v for k, v in inputs.items() if k in VERSION_LABELS or _file_kind(k) is not None}


def now(recorded: dict) -> dict[str, str]:
    """The value each label of an ``inputs`` record has now, read again from the label alone: a file's
    hash (``sha``: "not found" for one that is gone, never blocking), mjtrack's sources, MuJoCo's and
    numpy's versions; a label of no known kind is "unknown", so it never compares equal to a hash.

    A record's ``inputs`` name everything outside a directory's own copy (its scenario.toml, its
    campaign.toml) that a replay of that copy reads, so ``changed(recorded, now(recorded))`` is empty
    exactly when a replay reads what the run read (``mjtrack.outputs.report`` gives a command only then).
    """
    versions = _versions()
    out = {}
    for label in recorded:
        kind = _file_kind(label)
        if kind in LISTING_LABELS:
            out[label] = _found_now(kind, label[len(kind) + 1:])
        elif kind == "controller module":
            out[label] = _module_value(Path(label[len(kind) + 1:]))
        elif kind is not None:
            out[label] = sha(Path(label[len(kind) + 1:]))
        else:
            out[label] = versions.get(label, "unknown")
    return out


def begin(command: list[str] | None) -> None:
    """Note the command line and its start time for the records written until the next ``begin``;
    ``None`` forgets them (records then give ``sys.argv`` and their own time)."""
    global _COMMAND, _STARTED
    _COMMAND, _STARTED = (None, None) if command is None else (list(command), _now())


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def version_line() -> str:
    """``mjtrack --version``: mjtrack's version, and its commit when run from a checkout."""
    from .. import __version__

    g = git()
    where = "" if g is None else f" (git {g['commit'][:12]}{', dirty' if g['dirty'] else ''})"
    return f"mjtrack {__version__}{where}"


@functools.cache
def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def input_files(setup) -> list[Path]:
    """The files a scenario's run reads: the scenario file, the vehicle's MJCF with everything it
    includes, and a user controller's module."""
    from ..vehicles.mjcf import mjcf_files  # here: the vehicles import numpy and MuJoCo, the CLI's list does not

    files = [Path(setup.raw["_path"]).resolve()] if setup.raw.get("_path") else []
    files += mjcf_files(setup.vehicle.path)
    user = _controller_files(setup)
    if user is not None:
        files += [f.resolve() for f in user[1] if f.resolve() not in files]
    return files


def input_files_of(raw: dict) -> list[Path]:
    """The scenario file of a raw scenario and its vehicle's MJCF files (``input_files`` without a controller)."""
    from ..vehicles.mjcf import mjcf_files  # here: the vehicles import numpy and MuJoCo, the CLI's list does not

    from .. import vehicles
    from ..errors import ConfigError

    files = [Path(raw["_path"]).resolve()] if raw.get("_path") else []
    try:
        return files + mjcf_files(vehicles.resolve(str(raw.get("vehicle", ""))))
    except (ConfigError, OSError):
        return files




def record(files=(), known: dict[str, str] | None = None, reads: dict[str, str] | None = None) -> dict:
    """The ``provenance`` block: versions, commit, machine, command, start time, and SHA-256 of ``files``,
    taken from ``known`` (a build's ``Setup.input_sha256``) where it has them; and ``reads`` (an ``inputs``
    record, as its ``inputs``): what a replay of the directory's own copy reads, and must find unchanged."""
    from .. import __version__

    known = known or {}
    hashes = {str(f): known.get(str(f)) or sha(Path(f), 64) for f in files}
    return {**({} if reads is None else {"inputs": dict(reads)}),
        "mjtrack": __version__,
        "git": git(),
        "python": platform.python_version(),
        "libraries": {name: _version(name) for name in LIBRARIES},
        "platform": platform.platform(),
        "cpu": _cpu(),
        "command": _COMMAND if _COMMAND is not None else list(sys.argv),
        "started": _STARTED or _now(),
        "input_files_sha256": hashes,
    }

