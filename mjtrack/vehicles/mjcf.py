"""An MJCF scene compiled once per process and copied for each use.

MuJoCo's compile of a scene is most of a scenario's build (30 ms of 37 for the hovercraft, whose
skybox and floor textures it generates), and a campaign builds a scenario for every sample: a
copy of the compiled model (``mj_copyModel``) takes 2 ms. Each use gets its own copy, because a
plant and a scenario's environment write into the model (the timestep, the integrator, the wind).

The cache is keyed on what MuJoCo reads: the bytes of the scene and of every file it includes
and of every sub-model, each the candidate MuJoCo opens (``mjcf_files``'s list), and the size and
modification time of every file an element of theirs names (a mesh, a texture, a height field, a
skin). An edit to any of them compiles again. A source that cannot be read or parsed here leaves
the scene uncached: MuJoCo compiles it, and reports what is wrong, every time.
"""

from __future__ import annotations

import copy
import os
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
    try:
        xmls, assets = _walk(Path(path).absolute(), check=False)
    except _Uncached:
        return None
    texts = []
    for f in xmls:  # the same files, in the same order, as mjcf_files lists: the key hashes what MuJoCo read
        try:
            texts.append((str(f), f.read_bytes()))
        except OSError:
            return None
    return tuple(texts), tuple(sorted({_stat(a) for a in assets}))


class _Uncached(Exception):
    """An XML source the key cannot stand for (unreadable, unparsable, over the cap, or included twice)."""


#: The compiler directory each element's file is looked up under (MuJoCo's xml_native_reader.cc: OneMesh
#: reads MeshDir(), a texture TextureDir(), a skin and a height field AssetDir(), a flexcomp the model's own
#: directory); meshdir and texturedir fall back to assetdir.
_ASSET_DIR = {"mesh": "meshdir", "texture": "texturedir", "skin": "assetdir", "hfield": "assetdir"}


def _first(candidates: list[Path]) -> Path:
    """The candidate MuJoCo opens: the first that exists (ResolveFilePath in xml_util.cc, IncludeXML in
    xml.cc); the first of all when none does, for MuJoCo to name as missing."""
    return next((c for c in candidates if os.access(c, os.R_OK)), candidates[0])


def _walk(top: Path, check: bool) -> tuple[list[Path], list[Path]]:
    """The XML files (``top``, its includes and sub-models, recursively, in MuJoCo's order) and the asset files
    compiling ``top`` reads. With ``check``, each is checked a regular file before it is parsed here, and an
    unreadable source is skipped (MuJoCo names it); without, it raises _Uncached."""
    xmls: list[Path] = []
    assets: list[Path] = []

    def parse(f: Path):
        if check:
            _regular(f)
        try:
            if f.stat().st_size > MAX_XML_BYTES:
                raise _Uncached  # MuJoCo refuses it; reading it first would take seconds
            return ET.fromstring(f.read_bytes())
        except (OSError, ValueError, OverflowError, MemoryError, RecursionError, ET.ParseError, _Uncached):
            if check:
                return None
            raise _Uncached from None

    def model(base: Path, active: tuple[Path, ...]) -> None:
        # One model compiled on its own: the top-level scene or a <model file=> sub-model, each resolving its
        # files against its own directory ``base.parent`` and refusing a file it includes twice.
        if base.resolve() in active:  # a sub-model that is one of the models containing it
            if check:
                return
            raise _Uncached
        dirs: dict[str, str] = {}
        seen: set[Path] = set()
        named: list[tuple[str, str, Path]] = []
        subs: list[Path] = []

        def expand(f: Path) -> None:
            if f.resolve() in seen:  # the same file by any spelling (a link, a "..")
                if check:
                    return  # MuJoCo refuses the repeated include itself, by name
                raise _Uncached
            seen.add(f.resolve())
            if f.resolve() not in {x.resolve() for x in xmls}:
                xmls.append(f)
            root = parse(f)
            if root is None:
                return
            # An element's fallback directory is that of the file it is written in (the nearest enclosing
            # include's "dir" in ResolveFilePath); in the model's own file that is the model's directory.
            here = f.parent
            for el in root.iter():
                name = el.attrib.get("file")
                if el.tag == "include" and name is not None:
                    # MuJoCo inlines an include where it stands, top directory first, then the including file's
                    expand(_first([base.parent / name, here / name]))
                    continue
                if el.tag == "compiler":  # the last one in document order wins (IncludeXML's first pass)
                    dirs.update((a, el.attrib[a]) for a in _DIR_ATTRIBUTES if a in el.attrib)
                if el.tag == "model" and name is not None:
                    subs.append(_first([base.parent / name, here / name]))
                    continue
                named.extend((el.tag, el.attrib[a], here) for a in _FILE_ATTRIBUTES if a in el.attrib)

        expand(base)
        for tag, name, here in named:
            key = _ASSET_DIR.get(tag)
            sub = dirs.get(key) or dirs.get("assetdir", "") if key else ""
            assets.append(_first([base.parent / sub / name, here / name]))
        for s in subs:  # parsed by MuJoCo as a model of its own, with its own includes, directories and assets
            model(s, active + (base.resolve(),))

    model(top, ())
    return xmls, [a for a in dict.fromkeys(assets) if a not in xmls]


def mjcf_files(path: Path) -> list[Path]:
    """The MJCF ``path`` and every file MuJoCo reads compiling it: its includes and ``<model file=>``
    sub-models, recursively, then their assets (those that exist).

    Each is the path MuJoCo opens, absolute but not resolved: through a link, the link's directory is where
    its includes are looked for, as in MuJoCo (pass 21: the target's were hashed, and an edit of the include
    MuJoCo read went unseen). Each is the candidate MuJoCo opens (``_first``): an include or sub-model at the top-level model's
    directory, else at the including file's own; an asset under ``meshdir``, ``texturedir`` or ``assetdir``
    there, else at the including file's directory. A sub-model resolves its own files against its directory.

    Raises
    ------
    ConfigError
        Where one of them is not a regular file (checked before it is parsed here): MuJoCo's parser,
        in C, would block opening a FIFO past every signal, or read a device without end.
    """
    xmls, assets = _walk(Path(path).absolute(), check=True)
    for a in assets:
        _regular(a)
    return xmls + [a for a in assets if a.exists()]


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
    resolved = Path(path).absolute()  # as MuJoCo opens it: through a link, its includes are the link's directory's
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
