"""Output directories and files that mjtrack owns: marked, checked before a run, published atomically.

mjtrack deletes or replaces only what it wrote itself, and recognises that by
a mark, never by the shape of a path:

- a finished run directory holds ``.mjtrack-run`` (a small JSON record);
- a temporary directory, where a run's results are written before they are
  published, holds ``.mjtrack-partial`` with the writer's host and process id;
- a video carries the text ``MARK`` in its container metadata.

``check_dir_target`` and ``check_file_target`` run before any simulation, so a
bad ``--out`` or ``--video`` costs nothing. ``publish`` renames a finished
temporary directory onto its target with the kernel's no-replace rename, so
of two runs racing for one target exactly one wins; the loser's results stay
in a kept directory that its error names. ``--force`` moves a marked old run
aside, checks the mark again on what it moved, and only then deletes it.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import socket
import tempfile
from pathlib import Path

from ..errors import ConfigError, MjtrackError

RUN_MARK = ".mjtrack-run"
PARTIAL_MARK = ".mjtrack-partial"
#: Text embedded in every video mjtrack writes (MP4 comment, GIF comment extension).
MARK = "written-by-mjtrack"
_TMP_INFIX = ".mjtrack-tmp."
_OLD_INFIX = ".mjtrack-old."


class OutputError(MjtrackError):
    """A run finished but its results could not be put where asked; the message says where they are."""


def _refused_dirs() -> list[Path]:
    cwd = Path.cwd().resolve()
    return [Path("/"), Path.home().resolve(), cwd, *cwd.parents]


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p):
        p = p.parent
    return p


def _check_parent(key: str, path: Path) -> None:
    """The parent of ``path`` exists as a writable directory, or can be made as one."""
    anc = _nearest_existing(path.parent)
    if not anc.is_dir():
        raise ConfigError(key, f"cannot create {path}: {anc} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ConfigError(key, f"cannot create {path}: {anc} is not writable")


#: Bytes the temporaries' names add to a target's (``.<name>.mjtrack-tmp.XXXXXXXX``, and ``-old.``).
_NAME_OVERHEAD = 1 + len(_TMP_INFIX) + 8


def _check_length(key: str, path: Path) -> None:
    """Every component of ``path`` fits the filesystem's name limit, the last one with room for the
    temporary beside it, and the whole path fits PATH_MAX: else the run would simulate and then fail
    to write (or crash on the first stat)."""
    anc = _nearest_existing(Path(os.path.abspath(path)).parent)
    try:
        name_max = os.pathconf(anc, "PC_NAME_MAX")
        path_max = os.pathconf(anc, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    parts = path.parts
    for j, part in enumerate(parts):
        room = name_max - (_NAME_OVERHEAD if j == len(parts) - 1 else 0)
        if len(os.fsencode(part)) > room:
            raise ConfigError(key, f"refusing {part[:40]}...: a name of {len(os.fsencode(part))} bytes; at most "
                                   f"{room} fit here (the filesystem allows {name_max}, and mjtrack's temporary "
                                   f"beside it adds {_NAME_OVERHEAD})")
    total = len(os.fsencode(os.path.abspath(path))) + _NAME_OVERHEAD
    if total >= path_max:
        raise ConfigError(key, f"refusing a path of {total - _NAME_OVERHEAD} bytes: with mjtrack's temporary it "
                               f"would pass this filesystem's limit of {path_max}")


def mark_kind(path: Path) -> str | None:
    """The kind of output (``run``, ``campaign``, ``comparison``, ...) whose mark ``path`` holds, or None.

    None for a symlink, a non-directory, or a directory without a readable mark.
    """
    if path.is_symlink() or not path.is_dir():
        return None
    try:
        kind = json.loads((path / RUN_MARK).read_text()).get("mjtrack")
    except (OSError, ValueError, AttributeError):
        return None
    return kind if isinstance(kind, str) else None


def is_run_dir(path: Path, kind: str = "run") -> bool:
    """True iff ``path`` is a real directory (not a symlink) that an mjtrack ``kind`` wrote."""
    return mark_kind(path) == kind


def check_dir_target(key: str, arg: str, force: bool, kind: str = "run") -> Path:
    """Validate an output directory before anything is simulated.

    Parameters
    ----------
    key : str
        The option's name for messages (``--out``).
    arg : str
        The path as the user typed it; an empty string is refused.
    force : bool
        Whether an existing mjtrack run directory may be replaced.

    Returns
    -------
    Path
        The target.

    Raises
    ------
    ConfigError
        For ``''``, ``.``, ``/``, the home directory, the current directory or an
        ancestor, a symlink, a file, a directory mjtrack did not write, an existing
        target without ``force``, or a parent that is a file or not writable.
    """
    if not str(arg).strip():
        raise ConfigError(key, "expected a directory path, got an empty string")
    path = Path(arg)
    if path.name in ("", ".", ".."):
        raise ConfigError(key, f"refusing {arg!r}: name a new directory, not . or .. or /")
    _check_length(key, path)
    if path.is_symlink():
        what = "a dangling symlink" if not path.exists() else "a symlink"
        raise ConfigError(key, f"refusing {path}: it is {what}; name a real directory")
    resolved = path.resolve()
    if resolved in _refused_dirs():
        raise ConfigError(key, f"refusing {path}: it is /, the home directory, or the current directory or one "
                               "of its ancestors")
    if path.exists():
        if not path.is_dir():
            raise ConfigError(key, f"refusing {path}: it is a file, not a {kind} directory")
        found = mark_kind(path)
        if found is not None and found != kind:  # --force would be refused below: say what it is instead
            raise ConfigError(key, f"refusing {path}: it is an mjtrack {found} directory, not a {kind} one; "
                                   f"name a new directory (--force replaces only an earlier mjtrack {kind})")
        if not force:
            raise ConfigError(key, f"{path} already exists (pass --force to replace an earlier mjtrack {kind})")
        if found != kind:
            raise ConfigError(key, f"refusing to replace {path}: it is not an mjtrack {kind} directory (no "
                                   f"{RUN_MARK}); --force replaces only what mjtrack wrote")
        bad = foreign(path)
        if bad is not None:
            raise ConfigError(key, f"refusing to replace {path}: {_foreign_why(path, bad)}")
        if not os.access(path.parent, os.W_OK | os.X_OK):
            raise ConfigError(key, f"cannot replace {path}: {path.parent} is not writable")
    _check_parent(key, path)
    return path


def check_file_target(key: str, path: Path, force: bool, inside: Path | None = None) -> Path:
    """Validate an output file (a video) before anything is simulated.

    ``inside`` is a directory the same command is about to create: a file there
    needs no existing parent.
    """
    _check_length(key, path)
    if path.is_symlink():
        raise ConfigError(key, f"refusing {path}: it is a symlink; name a regular file")
    if path.is_dir():
        raise ConfigError(key, f"refusing {path}: it is a directory; name a file")
    if path.exists():
        if not force:
            raise ConfigError(key, f"{path} already exists (pass --force to replace a video mjtrack wrote)")
        if not is_marked_file(path):
            raise ConfigError(key, f"refusing to replace {path}: mjtrack did not write it (no {MARK!r} in its "
                                   "metadata)")
    if inside is not None and inside.resolve() in path.resolve().parents:
        return path
    _check_parent(key, path)
    return path


def is_marked_file(path: Path, window: int = 1 << 20) -> bool:
    """True iff a regular file carries ``MARK`` in its first or last ``window`` bytes.

    MP4 metadata sits in the trailing moov atom and a GIF's comment near its header.
    """
    if path.is_symlink() or not path.is_file():
        return False
    needle = MARK.encode()
    with open(path, "rb") as f:
        head = f.read(window)
        if needle in head:
            return True
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - window))
        return needle in f.read()


# --- temporaries ------------------------------------------------------------------------------


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stale(tmp: Path) -> bool:
    """A temporary mjtrack made on this host whose writer is gone (killed, say)."""
    if tmp.is_symlink() or not tmp.is_dir():
        return False
    try:
        rec = json.loads((tmp / PARTIAL_MARK).read_text())
        return rec.get("mjtrack") == "partial" and rec.get("host") == socket.gethostname() \
            and not _pid_alive(int(rec["pid"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def clean_stale(target: Path) -> list[Path]:
    """Remove the temporaries that earlier, killed runs left beside ``target``; only marked ones."""
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        return []
    removed = []
    for cand in parent.glob(f".{target.name}{_TMP_INFIX}*"):
        if _stale(cand):
            shutil.rmtree(cand, ignore_errors=True)
            removed.append(cand)
    return removed


def make_temp(target: Path) -> Path:
    """A marked temporary directory beside ``target`` (same filesystem, so the final rename is atomic)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}{_TMP_INFIX}", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it 0700; the final directory should look like any other
    (tmp / PARTIAL_MARK).write_text(json.dumps({"mjtrack": "partial", "host": socket.gethostname(),
                                                "pid": os.getpid()}) + "\n")
    return tmp


def discard(tmp: Path) -> None:
    """Remove a temporary this process made (it carries our mark)."""
    if (tmp / PARTIAL_MARK).is_file():
        shutil.rmtree(tmp, ignore_errors=True)


# --- the final rename --------------------------------------------------------------------------

_RENAME_NOREPLACE = 1
_AT_FDCWD = -100


def _libc():
    try:
        lib = ctypes.CDLL(None, use_errno=True)
        fn = lib.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_renameat2 = _libc()


def rename_noreplace(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst``, failing with FileExistsError if ``dst`` exists, atomically.

    Linux's renameat2(RENAME_NOREPLACE) does it in one call. Elsewhere, mkdir claims
    the name (it fails if the name exists) and rename(2) then replaces only that empty
    directory; a file put into it meanwhile makes the rename fail, never vanish.
    """
    if _renameat2 is not None:
        if _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
            return
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            raise FileExistsError(err, os.strerror(err), str(dst))
        if err not in (errno.EINVAL, errno.ENOSYS):  # EINVAL/ENOSYS: the filesystem lacks the flag
            raise OSError(err, os.strerror(err), str(dst))
    if src.is_dir():
        os.mkdir(dst)  # FileExistsError if it is there
        try:
            os.rename(src, dst)
        except OSError:
            os.rmdir(dst)
            raise FileExistsError(errno.EEXIST, "appeared while writing", str(dst)) from None
    else:
        os.link(src, dst)  # FileExistsError if it is there
        os.unlink(src)


def publish(tmp: Path, target: Path, force: bool, kind: str = "run", keep_loser: bool = True) -> None:
    """Move a finished temporary directory onto ``target``.

    Without ``force`` an existing target is never touched. With ``force`` only a
    marked mjtrack directory is replaced: it is first moved aside, its mark checked
    again on what was moved, then removed.

    Raises
    ------
    OutputError
        If the target appeared meanwhile, or is no longer replaceable; ``tmp`` is kept
        (unmarked as partial, so no later run cleans it) and the message names it.
    ConfigError
        Instead, with ``keep_loser=False`` (a campaign's empty start, which holds no results):
        ``tmp`` is removed.
    """
    if not keep_loser:
        try:
            return publish(tmp, target, force, kind)
        except OutputError as exc:
            shutil.rmtree(exc.kept, ignore_errors=True)  # ours: it was our temporary a moment ago
            raise ConfigError("--out", f"{exc.why}; nothing was run") from None
    old = None
    if force and os.path.lexists(target):
        if not is_run_dir(target, kind):
            _keep(tmp, target, f"{target} is not an mjtrack {kind} directory any more")
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}{_OLD_INFIX}", dir=target.parent))
        os.rmdir(old)
        try:
            rename_noreplace(target, old)
        except OSError as exc:
            _keep(tmp, target, f"could not move the earlier {target} aside ({exc.strerror})")
        if not is_run_dir(old, kind) or foreign(old) is not None:  # swapped or added to since the check
            _restore(old, target)
            _keep(tmp, target, f"{target} changed while this run wrote; it is left as it was")
    try:
        rename_noreplace(tmp, target)
    except FileExistsError:
        if old is not None:
            _restore(old, target)
        _keep(tmp, target, f"{target} appeared while this run was writing (another run, or a user); it was not "
                           "replaced")
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    (target / PARTIAL_MARK).unlink(missing_ok=True)


def _foreign_why(path: Path, bad: Path) -> str:
    if bad.name == RUN_MARK:
        return (f"its mark {bad} lists none of the files mjtrack wrote (written by hand, or by an older "
                "mjtrack); --force replaces only a directory whose mark vouches for everything in it")
    return f"{bad} is not something mjtrack wrote there; move it out first (--force deletes only mjtrack's files)"


def _restore(old: Path, target: Path) -> None:
    """Put a directory that was moved aside back, unless its name was taken meanwhile (then it stays)."""
    try:
        rename_noreplace(old, target)
    except OSError:
        pass


def keep(src: Path, target: Path) -> Path:
    """Move ``src`` to a free name ``<target>.kept-<pid>[-n]<suffix>`` beside ``target``; returns it."""
    stem, suffix = (target.name, "") if src.is_dir() else (target.stem, target.suffix)
    n = 0
    while True:
        kept = target.with_name(f"{stem}.kept-{os.getpid()}{f'-{n}' if n else ''}{suffix}")
        try:
            rename_noreplace(src, kept)
            return kept
        except FileExistsError:
            n += 1


def _keep(tmp: Path, target: Path, why: str):
    kept = keep(tmp, target)
    (kept / PARTIAL_MARK).unlink(missing_ok=True)
    exc = OutputError(f"{why}; this run's results are in {kept}")
    exc.kept, exc.why = kept, why
    raise exc


def _listing(directory: Path) -> list[str]:
    return sorted(p.relative_to(directory).as_posix() for p in directory.rglob("*")
                  if p.name not in (RUN_MARK, PARTIAL_MARK))


def mark_run(directory: Path, kind: str = "run", will_write: tuple[str, ...] = (), **extra) -> None:
    """Write the mark that says mjtrack wrote ``directory`` (before it is published).

    The mark lists every file and directory in it (``files``), and those it ``will_write`` later (a
    campaign's table and figures): ``--force`` replaces the directory only if nothing else is there.
    """
    from .. import __version__

    files = sorted(set(_listing(directory)) | set(will_write))
    (directory / RUN_MARK).write_text(json.dumps({"mjtrack": kind, "version": __version__, **extra,
                                                  "files": files}) + "\n")


def replace_file(path: Path, data: bytes) -> None:
    """Write ``path`` anew, atomically: through ``.<name>.tmp`` beside it, synced, then renamed over it, so
    a crash leaves the old file or the new one, never half of either."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def listed(directory: Path, path: Path) -> bool:
    """True iff ``directory``'s mark lists ``path`` (inside it) among what mjtrack wrote there."""
    try:
        files = json.loads((directory / RUN_MARK).read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return False
    return isinstance(files, list) and Path(path).relative_to(directory).as_posix() in files


def declare(directory: Path, paths) -> None:
    """Add ``paths`` (inside ``directory``) to its mark's list of what mjtrack wrote there."""
    mark = directory / RUN_MARK
    rec = json.loads(mark.read_text())
    rec["files"] = sorted(set(rec.get("files", [])) | {Path(p).relative_to(directory).as_posix() for p in paths})
    replace_file(mark, (json.dumps(rec) + "\n").encode())


def foreign(directory: Path) -> Path | None:
    """The first thing inside a marked ``directory`` that mjtrack did not write there, or None.

    What mjtrack wrote is what the mark lists, a nested marked directory whose own mark covers its
    contents (a campaign's ``runs/<i>/``), or a video carrying ``MARK``. A mark without a list (written
    by hand, or by mjtrack before 0.2) vouches for nothing: the mark itself is returned.
    """
    try:
        files = json.loads((directory / RUN_MARK).read_text())["files"]
        if not isinstance(files, list):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        return directory / RUN_MARK
    listed = set(files) | {RUN_MARK, PARTIAL_MARK, "."}  # ".": a run directory at the top (a comparison's)
    for root, dirs, names in os.walk(directory):
        here = Path(root)
        for d in sorted(dirs):
            p = here / d
            if p.is_symlink():
                return p
            if (p / PARTIAL_MARK).is_file() and _TMP_INFIX in d:
                dirs.remove(d)  # a temporary of ours, left by a killed writer
            elif (p / RUN_MARK).is_file() and p.relative_to(directory).parent.as_posix() in listed:
                bad = foreign(p)  # a nested run directory answers for its own contents
                if bad is not None:
                    return bad
                dirs.remove(d)
            elif p.relative_to(directory).as_posix() not in listed:
                return p
        for n in sorted(names):
            p = here / n
            if p.relative_to(directory).as_posix() not in listed and not is_marked_file(p):
                return p
    return None
