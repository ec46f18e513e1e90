"""What a result was computed from: every file and version that decides a run's numbers, hashed.

``--resume`` compares these with the ones a campaign began with, so that rows computed from two
different models (an MJCF edited between the runs, say) are never mixed in one table.
"""

from __future__ import annotations

import hashlib
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

#: MJCF compiler attributes under which asset files are looked up, beside the model's own directory.
_ASSET_DIRS = ("meshdir", "texturedir", "assetdir")


def _sha(path: Path) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    return h.hexdigest()[:16]


def mjcf_files(path: Path) -> list[Path]:
    """The MJCF ``path`` and every file it reads: its includes, recursively, and its assets.

    MuJoCo resolves an include against the top-level model's directory and an asset against
    ``meshdir``, ``texturedir`` or ``assetdir`` there; each candidate that exists is listed.
    """
    top = Path(path).resolve()
    base, dirs, out, todo = top.parent, [Path(".")], [], [top]
    while todo:
        p = todo.pop(0)
        if p in out:
            continue
        out.append(p)
        try:
            root = ET.parse(p).getroot()
        except (OSError, ET.ParseError):
            continue
        for comp in root.iter("compiler"):
            dirs += [Path(comp.get(a)) for a in _ASSET_DIRS if comp.get(a)]
        for el in root.iter():
            name = el.get("file")
            if name is None:
                continue
            if el.tag == "include":
                todo.append((base / name).resolve())
            else:
                out += [c for c in ((base / d / name).resolve() for d in dirs) if c.is_file() and c not in out]
    return out


def _module_file(target: str) -> Path | None:
    try:
        spec = importlib.util.find_spec(target.partition(":")[0])
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec is not None and spec.origin not in (None, "built-in", "frozen") else None


def inputs(setup) -> dict[str, str]:
    """label -> hash of everything outside the scenario's text that decides its rows: mjtrack's sources,
    MuJoCo's and numpy's versions, every file the vehicle's MJCF reads, and a user controller's module."""
    import mujoco
    import numpy

    from . import _jit

    out = {"mjtrack sources": _jit.SOURCE_HASH, "mujoco": mujoco.__version__, "numpy": numpy.__version__}
    for f in mjcf_files(setup.vehicle.path):
        out[f"vehicle file {f}"] = _sha(f)
    ctl = setup.raw.get("controller", {})
    if ctl.get("type") == "python" and isinstance(ctl.get("target"), str):
        f = _module_file(ctl["target"])
        out[f"controller module {f or ctl['target']}"] = _sha(f) if f is not None else "not found"
    return out


def changed(before: dict[str, str], now: dict[str, str]) -> list[str]:
    """The labels whose hash differs between two ``inputs`` records (added and removed ones too)."""
    return [k for k in {**before, **now} if before.get(k) != now.get(k)]
