"""Output directories and files that mjtrack owns: marked, checked before a run, published atomically.

mjtrack deletes or replaces only what it wrote itself, and recognises that by a manifest, never by
the shape of a path or by text inside a file (``mjtrack.outputs.files`` writes every file, through
the directory's descriptor, and keeps the manifest):

- a finished run directory holds ``.mjtrack-run``, a JSON record whose ``files`` lists each file
  mjtrack wrote there with its sha256, each directory it made, and each nested run directory (which
  answers for itself with its own record);
- a temporary directory, where a run's results are written before they are published, holds
  ``.mjtrack-partial`` with the writer's host and process id;
- a video (any loose file mjtrack writes outside a run directory) is listed, with its sha256, in
  ``.mjtrack-files`` beside it, or in the run directory's record if it is written into one.

``check_dir_target`` and ``check_file_target`` run before any simulation, so a bad ``--out`` or
``--video`` costs nothing. ``publish`` renames a finished temporary directory onto its target with
the kernel's no-replace rename, so of two runs racing for one target exactly one wins; the loser's
results stay in a kept directory that its error names. ``--force`` replaces a run directory only
if everything in it is listed with a matching hash (anything else, a marked run moved in by hand
included, is refused before anything runs): it moves the old run aside, checks it again, and
deletes only the listed files and the directories mjtrack made (``files.remove_owned``). It
replaces an existing ``--video`` file only if a manifest beside it lists it with its present hash.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import secrets
import shutil
import socket
import stat
import sys
import tempfile
from pathlib import Path

from ..errors import ConfigError, MjtrackError
from ..support.paths import path_stat
from . import files
from .files import FILES_MARK, PARTIAL_MARK, RUN_MARK

#: Text embedded in every video mjtrack writes (MP4 comment, GIF comment extension): a note for people,
#: never what mjtrack recognises its files by (``files``' manifest does that).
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
    try:  # os.access says yes to root everywhere, /proc and /sys included: make (and remove) a directory there
        os.rmdir(tempfile.mkdtemp(dir=anc, prefix=".mjtrack-probe-"))
    except OSError as exc:
        raise ConfigError(key, f"cannot create {path}: {anc} takes no new directory ({exc.strerror or exc})") from None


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


def mark_kind(path: Path, key: str = "dir") -> str | None:
    """The kind of output (``run``, ``campaign``, ``comparison``, ...) whose mark ``path`` holds, or None.

    None for a symlink, a non-directory, or a directory without a readable mark; a ConfigError naming ``key``
    for a path the filesystem cannot look up (``validate.path_stat``).
    """
    st = path_stat(key, path, follow=False)
    if st is None or not stat.S_ISDIR(st.st_mode):  # a link (even to a directory) is no output directory
        return None
    try:
        kind = files.read_json(path / RUN_MARK).get("mjtrack")
    except (OSError, ValueError):  # a FIFO is never opened to block, a deep nesting is no mark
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
    path_stat(key, path, follow=False)  # a NUL byte, a loop of links above it: one line, before resolve() raises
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
    path_stat(key, path, follow=False)
    if path.is_symlink():
        raise ConfigError(key, f"refusing {path}: it is a symlink; name a regular file")
    if path.is_dir():
        raise ConfigError(key, f"refusing {path}: it is a directory; name a file")
    if path.exists():
        if not force:
            raise ConfigError(key, f"{path} already exists (pass --force to replace a video mjtrack wrote)")
        if not owned_file(path):
            raise ConfigError(key, f"refusing to replace {path}: mjtrack did not write it (no {FILES_MARK} or "
                                   f"{RUN_MARK} beside it lists it with this content); --force replaces only that")
    if inside is not None and inside.resolve() in path.resolve().parents:
        return path
    _check_parent(key, path)
    _check_loose_mark(key, path.parent if str(path.parent) else Path("."))
    return path


def _check_loose_mark(key: str, parent: Path) -> None:
    """The list a loose file (a video outside a run directory) will be named in, checked before the run
    (``files.loose_mark_refusal``). A parent that is not there yet holds no list, but ``v/new/..`` will be ``v``
    once ``new`` is made: each is checked as written and as it resolves (pass 18)."""
    for where in dict.fromkeys([parent, Path(os.path.normpath(parent))]):
        try:
            with files.directory(where, follow=True) as fd:
                why = files.loose_mark_refusal(fd)
        except (OSError, files.UnsafeOutput):
            continue  # not there yet (then it holds no list), or not a directory: _check_parent says why
        if why:
            raise ConfigError(key, f"refusing to list a video in {where}: {why}")


def owned_file(path: Path) -> bool:
    """True iff ``path`` is a regular file that a manifest beside it lists with its present sha256."""
    return files.owned(path.parent if str(path.parent) else Path("."), path.name)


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
    try:
        with files.directory(tmp.parent if str(tmp.parent) else Path(".")) as fd:
            return _stale_at(fd, tmp.name)
    except (OSError, files.UnsafeOutput):
        return False


def _stale_at(fd: int, name: str) -> bool:
    """``_stale`` for the entry ``name`` of the directory ``fd`` (never followed, if a link)."""
    if _TMP_INFIX not in name:
        return False
    try:
        sub = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=fd)
    except OSError:
        return False
    try:
        rec = files.read_mark(sub, PARTIAL_MARK) or {}
        return rec.get("mjtrack") == "partial" and rec.get("host") == socket.gethostname() \
            and not _pid_alive(int(rec["pid"]))
    except (KeyError, TypeError, ValueError):
        return False
    finally:
        os.close(sub)


def clean_stale(target: Path) -> list[Path]:
    """Remove the temporaries that earlier, killed runs left beside ``target``: only marked ones, and of
    each only what its manifest lists with a matching hash (``files.remove_owned``), never whole by its
    mark's text; one holding anything else stays, with that. Returns those removed whole."""
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        return []
    removed = []
    for cand in parent.glob(f".{target.name}{_TMP_INFIX}*"):
        try:
            if _stale(cand) and files.remove_owned(cand, _stale_at, temporary=True):
                removed.append(cand)
        except (OSError, files.UnsafeOutput):  # swapped for a link or gone meanwhile: left alone
            pass
    return removed


def make_temp(target: Path) -> Path:
    """A marked temporary directory beside ``target`` (same filesystem, so the final rename is atomic)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}{_TMP_INFIX}", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it 0700; the final directory should look like any other
    files.write(tmp, PARTIAL_MARK, json.dumps({"mjtrack": "partial", "host": socket.gethostname(),
                                               "pid": os.getpid(), "files": {}}) + "\n")  # record() fills it
    return tmp


def discard(tmp: Path) -> None:
    """Remove a temporary this process made (it carries our mark). ``shutil.rmtree`` refuses a symlink
    at the top and walks by descriptors below it (``rmtree.avoids_symlink_attacks`` on Linux)."""
    if not tmp.is_symlink() and (tmp / PARTIAL_MARK).is_file():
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


def rename_noreplace(src: Path, dst: Path, src_dir_fd: int | None = None, dst_dir_fd: int | None = None) -> None:
    """Rename ``src`` to ``dst`` (each relative to its directory descriptor, if given), failing with
    FileExistsError if ``dst`` exists, atomically.

    Linux's renameat2(RENAME_NOREPLACE) does it in one call. Elsewhere, mkdir claims
    the name (it fails if the name exists) and rename(2) then replaces only that empty
    directory; a file put into it meanwhile makes the rename fail, never vanish.
    """
    sfd = _AT_FDCWD if src_dir_fd is None else src_dir_fd
    dfd = _AT_FDCWD if dst_dir_fd is None else dst_dir_fd
    if _renameat2 is not None:
        if _renameat2(sfd, os.fsencode(src), dfd, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
            return
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            raise FileExistsError(err, os.strerror(err), str(dst))
        if err not in (errno.EINVAL, errno.ENOSYS):  # EINVAL/ENOSYS: the filesystem lacks the flag
            raise OSError(err, os.strerror(err), str(dst))
    fds = dict(src_dir_fd=src_dir_fd, dst_dir_fd=dst_dir_fd)
    if stat.S_ISDIR(os.stat(src, dir_fd=src_dir_fd, follow_symlinks=False).st_mode):
        os.mkdir(dst, dir_fd=dst_dir_fd)  # FileExistsError if it is there
        try:
            os.rename(src, dst, **fds)
        except OSError:
            os.rmdir(dst, dir_fd=dst_dir_fd)
            raise FileExistsError(errno.EEXIST, "appeared while writing", str(dst)) from None
    else:
        os.link(src, dst, **fds, follow_symlinks=False)  # FileExistsError if it is there
        os.unlink(src, dir_fd=src_dir_fd)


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
    if old is not None and not files.remove_owned(old, _stale_at):  # a file added since the check: it stays
        print(f"mjtrack: kept {old}: it holds what mjtrack did not write (the rest of the earlier {target} is "
              "deleted)", file=sys.stderr)
    files.unlink(target, PARTIAL_MARK)


def _foreign_why(path: Path, bad: Path) -> str:
    if bad.name == RUN_MARK:
        return (f"its mark {bad} lists none of the files mjtrack wrote (written by hand, or by an older "
                "mjtrack); --force replaces only a directory whose mark vouches for everything in it")
    return (f"{bad} is not something mjtrack wrote there (its manifest {RUN_MARK} does not list it with this "
            "content); move it out first (--force deletes only the files the manifest lists)")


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
    files.unlink(kept, PARTIAL_MARK)
    exc = OutputError(f"{why}; this run's results are in {kept}")
    exc.kept, exc.why = kept, why
    raise exc


def mark_run(directory: Path, kind: str = "run", **extra) -> None:
    """Write the manifest that says mjtrack wrote ``directory`` (a temporary, before it is published).

    It lists every file in it with its sha256, every directory, and every nested run directory
    (``files.listing``); what mjtrack writes there later, ``files`` adds as it writes.
    """
    from .. import __version__

    files.write(directory, RUN_MARK, json.dumps({"mjtrack": kind, "version": __version__, **extra,
                                                 "id": secrets.token_hex(16),  # what a parent's entry names
                                                 "files": files.listing(directory)}) + "\n")


def foreign(directory: Path) -> Path | None:
    """The first thing inside a marked ``directory`` that mjtrack did not write there, or None.

    What mjtrack wrote is what the manifest lists: a file with the sha256 it has now, a directory it
    made, a nested run directory whose own manifest covers its contents (a campaign's ``runs/<i>/``),
    and a temporary a killed writer left. A manifest without such a list (written by hand, or
    by an older mjtrack, whose list had no hashes) vouches for nothing: the manifest itself is returned. Nothing is followed.
    """
    try:
        with files.directory(directory) as fd:
            listed = files.entries(files.read_mark(fd))
            if listed is None:
                return directory / RUN_MARK
            for here, dirs, names, dfd in os.fwalk(".", dir_fd=fd):
                rel = Path(here)
                for d in sorted(dirs):
                    key = (rel / d).as_posix()
                    if _stale_at(dfd, d):
                        dirs.remove(d)  # a temporary of ours, left by a killed writer
                    elif files.is_run(listed.get(key)) and files._is_dir(dfd, d):
                        with files.directory(directory / key) as nfd:
                            if not files.same_run(listed[key], nfd):  # a run moved in at a run's name
                                return directory / key
                        bad = foreign(directory / key)
                        if bad is not None:
                            return bad
                        dirs.remove(d)
                    elif listed.get(key) != files.DIR or not files._is_dir(dfd, d):  # a symlink, or not ours
                        return directory / key
                for n in sorted(names):
                    key = (rel / n).as_posix()
                    if key == RUN_MARK:  # the manifest itself; a file at another mark's name is no list of a run's
                        continue         # (pass 21: --force deleted a user's .mjtrack-files in a run directory)
                    if not files.is_file_entry(listed.get(key)) or files.sha256_at(dfd, n) != listed[key]:
                        return directory / key
    except (OSError, files.UnsafeOutput):
        return directory
    return None
