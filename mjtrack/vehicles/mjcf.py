"""An MJCF scene compiled once per process and copied for each use.

MuJoCo's compile of a scene is most of a scenario's build (30 ms of 37 for the hovercraft, whose
skybox and floor textures it generates), and a campaign builds a scenario for every sample: a
copy of the compiled model (``mj_copyModel``) takes 2 ms. Each use gets its own copy, because a
plant and a scenario's environment write into the model (the timestep, the integrator, the wind).

The cache is keyed on what MuJoCo reads: the bytes of the scene and of every file it includes
(MuJoCo resolves an include against the main file's directory), and the size and modification
time of every file an element of theirs names (a mesh, a texture, a height field, a skin, a
sub-model), at each directory MuJoCo might look in. An edit to any of them compiles again. A
source that cannot be read or parsed here leaves the scene uncached: MuJoCo compiles it, and
reports what is wrong, every time.
"""

from __future__ import annotations

import copy
import stat
import threading
import xml.etree.ElementTree as ET
from collections import OrderedDict
from pathlib import Path

import mujoco

from ..errors import ConfigError

#: Scenes kept per process (each a few MB with its generated textures).
KEPT = 8
#: An XML source larger than this is not read here: the scene is left to MuJoCo, uncached (MuJoCo
#: refuses a file over 2 GB with one line; reading it first would take seconds).
MAX_XML_BYTES = 64 << 20
#: Attributes that name a file MuJoCo reads (a texture's six cube faces included).
_FILE_ATTRIBUTES = ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback")
_DIR_ATTRIBUTES = ("meshdir", "texturedir", "assetdir")

_lock = threading.Lock()
_compiled: OrderedDict[Path, tuple[tuple, mujoco.MjModel]] = OrderedDict()


def _stat(path: Path) -> tuple:
    try:
        st = path.stat()
    except OSError:
        return (str(path), None)
    return (str(path), st.st_size, st.st_mtime_ns)


def sources(path: Path) -> tuple | None:
    """What compiling the scene ``path`` reads, as a comparable key; None if an XML source cannot be read or
    parsed, is over ``MAX_XML_BYTES``, or includes itself."""
    path = path.resolve()
    base = path.parent
    texts, named, dirs = [], set(), {""}
    todo, seen = [path], set()
    while todo:
        f = todo.pop()
        if f in seen:
            return None
        seen.add(f)
        try:
            if f.stat().st_size > MAX_XML_BYTES:
                return None
            data = f.read_bytes()
            root = ET.fromstring(data)
        except (OSError, ValueError, OverflowError, MemoryError, RecursionError, ET.ParseError):
            return None
        texts.append((str(f), data))
        for el in root.iter():
            if el.tag == "include" and "file" in el.attrib:
                todo.append(base / el.attrib["file"])
                continue
            if el.tag == "compiler":
                dirs.update(el.attrib[a] for a in _DIR_ATTRIBUTES if a in el.attrib)
            named.update(el.attrib[a] for a in _FILE_ATTRIBUTES if a in el.attrib)
    assets = sorted({_stat(base / d / name) for name in named for d in dirs})
    return tuple(texts), tuple(assets)


def mjcf_files(path: Path) -> list[Path]:
    """The MJCF ``path`` and every file it reads: its includes, recursively, and its assets.

    MuJoCo resolves an include against the top-level model's directory and an asset against
    ``meshdir``, ``texturedir`` or ``assetdir`` there; each candidate that exists is listed.

    Raises
    ------
    ConfigError
        Where one of them is not a regular file (checked before it is parsed here): MuJoCo's parser,
        in C, would block opening a FIFO past every signal, or read a device without end.
    """
    top = Path(path).resolve()
    base, dirs, out, named, todo = top.parent, [Path(".")], [], [], [top]
    while todo:
        p = todo.pop(0)
        if p in out:
            continue
        _regular(p)
        out.append(p)
        try:
            root = ET.parse(p).getroot()
        except (OSError, ET.ParseError):
            continue
        for el in root.iter():
            if el.tag == "include" and "file" in el.attrib:
                todo.append((base / el.attrib["file"]).resolve())
                continue
            if el.tag == "compiler":
                dirs += [Path(el.attrib[a]) for a in _DIR_ATTRIBUTES if a in el.attrib]
            named += [el.attrib[a] for a in _FILE_ATTRIBUTES if a in el.attrib]
    for c in ((base / d / name).resolve() for name in named for d in dirs):
        if c not in out and c.exists():
            _regular(c)
            out.append(c)
    return out


#: What a file that is not a regular one is, for the line that refuses it.
_KINDS = {stat.S_IFDIR: "a directory", stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}


def _regular(path: Path) -> None:
    """ConfigError naming ``path`` unless it is a regular file or missing (MuJoCo names a missing one)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return
    if not stat.S_ISREG(mode):
        raise ConfigError("vehicle", f"{path} is {_KINDS.get(stat.S_IFMT(mode), 'not a regular file')}: an MJCF and "
                                     "every file it includes or names must be regular files")


def compile_scene(path: Path) -> mujoco.MjModel:
    """The compiled MJCF at ``path``: a copy of this process's compile of the same sources, or a new compile.

    Raises
    ------
    ValueError
        MuJoCo's, when the scene does not compile (nothing is kept then).
    ConfigError
        Where a file the scene reads is not a regular file (``mjcf_files``).
    """
    mjcf_files(Path(path))  # each a regular file, before anything here or in MuJoCo opens one
    key = sources(Path(path))
    resolved = Path(path).resolve()
    with _lock:
        hit = _compiled.get(resolved)
        if key is not None and hit is not None and hit[0] == key:
            _compiled.move_to_end(resolved)
            return copy.copy(hit[1])
    model = mujoco.MjModel.from_xml_path(str(path))
    if key is not None:
        with _lock:
            _compiled[resolved] = (key, copy.copy(model))
            while len(_compiled) > KEPT:
                _compiled.popitem(last=False)
    return model


def forget() -> None:
    """Drop every kept scene (the next load of each compiles again)."""
    with _lock:
        _compiled.clear()
