"""The one writer of mjtrack's output files, and the manifest by which mjtrack knows them again.

Every file mjtrack writes into an output directory (a run's, a campaign's, a video's parent) goes
through ``opened`` (``append`` for the rows a campaign adds as samples finish). It works relative
to the directory's descriptor, so nothing planted in the directory can redirect it:

- each subdirectory is opened with ``O_DIRECTORY | O_NOFOLLOW`` (and made, if missing, with
  ``mkdir(dir_fd=)``): a symlinked ``figures/`` is refused, never written through;
- the new content goes to a temporary of a fresh random name, created with ``O_CREAT | O_EXCL |
  O_NOFOLLOW``, synced, then renamed over the name with ``os.replace(src_dir_fd=, dst_dir_fd=)``: a
  symlink planted at a temporary's name makes the create fail, and a reader never sees half a file;
- an existing entry at the name that is not a regular file (a symlink, dangling or not, a directory)
  is refused, never replaced.

The manifest is the directory's mark, ``.mjtrack-run`` (``rundir.mark_run``): its ``files`` maps
each path mjtrack wrote there to the sha256 of what it wrote, ``"dir"`` for a directory it made and
``"run"`` for a nested mjtrack directory that answers for itself with its own manifest (a campaign's
``runs/<i>/``). ``opened`` and ``append`` update it as they write. A loose file outside any run
directory (``--video clip.mp4``) is listed in ``.mjtrack-files`` beside it, the same record for a
plain directory. mjtrack recognises a file as its own only by such a listing with a matching hash,
never by text inside the file; ``remove_owned`` deletes only those files (and the directories it
made, once empty), and ``--force`` first refuses a directory holding anything else.

What mjtrack reads back from such a directory, which may be one someone handed over, it reads through
``read_bytes`` (``read_json`` for a JSON record): no link followed at any component, a regular file only,
opened without blocking, up to a size limit.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import secrets
import stat
from pathlib import Path, PurePosixPath

from ..errors import MjtrackError

RUN_MARK = ".mjtrack-run"
PARTIAL_MARK = ".mjtrack-partial"
#: The manifest of loose files mjtrack wrote into a directory that is not a run directory (videos).
FILES_MARK = ".mjtrack-files"
MARKS = (RUN_MARK, PARTIAL_MARK, FILES_MARK)
DIR, RUN = "dir", "run"
#: A nested run's entry: ``run:`` and the ``id`` its own manifest was written with (``rundir.mark_run``). The
#: entry vouches for that run alone: a marked run moved in at its name has another id (pass 20: ``--force``
#: deleted a user's run put at a campaign's ``runs/0``); a bare ``"run"`` (an older mjtrack's) for none.
_RUN_ID = re.compile("run:[0-9a-f]{32}")


def run_entry(root: Path) -> str:
    """The manifest entry of the marked run directory ``root``: ``run:<its id>``, or ``RUN`` if it has none."""
    with directory(root) as fd:
        rid = (read_mark(fd) or {}).get("id")
    return f"run:{rid}" if isinstance(rid, str) and _RUN_ID.fullmatch(f"run:{rid}") else RUN


def is_run(value) -> bool:
    """Whether a manifest entry is a nested run's (a file's is its sha256, a directory's ``DIR``)."""
    return value == RUN or (isinstance(value, str) and _RUN_ID.fullmatch(value) is not None)


def is_file_entry(value) -> bool:
    return value is not None and value != DIR and not is_run(value)


def listed_run(root: Path, rel: str) -> bool:
    """Whether ``root/rel`` is the nested run ``root``'s manifest lists there (``run:<id>`` and that id):
    what a campaign's worker may replace at ``runs/<i>`` (pass 21: a resume replaced a user's run moved in
    at the name of a sample whose row was lost)."""
    try:
        with directory(root, follow=True) as fd:
            entry = (entries(read_mark(fd)) or {}).get("/".join(parts(rel)))
        if not is_run(entry):
            return False
        with directory(root, parts(rel)) as nfd:
            return same_run(entry, nfd)
    except (OSError, UnsafeOutput):
        return False


def same_run(value, fd: int) -> bool:
    """Whether the run directory ``fd`` is the one the entry ``value`` was written for: its manifest's id."""
    rid = (read_mark(fd) or {}).get("id")
    return isinstance(value, str) and _RUN_ID.fullmatch(value) is not None and value == f"run:{rid}"

_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC
_NOFOLLOW = os.O_NOFOLLOW


class UnsafeOutput(MjtrackError):
    """A name mjtrack was to write or delete is a symlink or other non-file: refused, nothing written."""


def parts(rel: str | os.PathLike) -> tuple[str, ...]:
    """The components of ``rel``, a path inside an output directory: no absolute path, ``..`` or ``.``."""
    p = PurePosixPath(os.fspath(rel))
    if p.is_absolute() or not p.parts or any(c in ("..", ".") for c in p.parts):
        raise ValueError(f"not a path inside an output directory: {rel!r}")
    return p.parts


def _refuse(root: Path, rel: str, why: str):
    raise UnsafeOutput(f"refusing to write {Path(root) / rel}: {why} (mjtrack never writes through a symlink "
                       "or over what is not its regular file)")


def _open_sub(fd: int, name: str, create: bool, root: Path, rel: str) -> int:
    """``name`` inside the directory ``fd``, opened as a directory without following a symlink."""
    try:
        return os.open(name, _DIR_FLAGS | _NOFOLLOW, dir_fd=fd)
    except FileNotFoundError:
        if not create:
            raise
        try:
            os.mkdir(name, 0o777, dir_fd=fd)
        except FileExistsError:  # a dangling symlink, or made meanwhile: the open below decides
            pass
        return _open_sub(fd, name, False, root, rel)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):  # O_DIRECTORY | O_NOFOLLOW on a link: ENOTDIR on Linux
            link = stat.S_ISLNK(os.stat(name, dir_fd=fd, follow_symlinks=False).st_mode)
            _refuse(root, rel, f"{name} is {'a symlink' if link else 'not a directory'}")
        raise


@contextlib.contextmanager
def directory(root: Path, sub: tuple[str, ...] = (), create: bool = False, follow: bool = False):
    """A descriptor of ``root/sub``: ``root`` as named (itself not a symlink, unless ``follow``: a user's
    directory that a loose file goes into), each of ``sub`` opened relative to it without following
    links, and made if ``create`` (listed as ``"dir"``)."""
    try:
        fd = os.open(root, _DIR_FLAGS | (0 if follow else _NOFOLLOW))
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            _refuse(Path(root).parent, Path(root).name, "it is a symlink or not a directory")
        raise
    made = []
    try:
        for j, name in enumerate(sub):
            existed = _exists(fd, name)
            sub_fd = _open_sub(fd, name, create, root, "/".join(sub[:j + 1]))
            os.close(fd)
            fd = sub_fd
            if not existed:
                made.append("/".join(sub[:j + 1]))
        if made:
            record(root, dict.fromkeys(made, DIR))
        yield fd
    finally:
        os.close(fd)


def _exists(fd: int, name: str) -> bool:
    try:
        os.stat(name, dir_fd=fd, follow_symlinks=False)
        return True
    except FileNotFoundError:
        return False


def _regular_or_absent(fd: int, name: str, root: Path, rel: str) -> None:
    try:
        st = os.stat(name, dir_fd=fd, follow_symlinks=False)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        _refuse(root, rel, "it is a symlink" if stat.S_ISLNK(st.st_mode) else "it is not a regular file")


def _hasher(fd: int):
    h = hashlib.sha256()
    offset = 0
    while chunk := os.pread(fd, 1 << 20, offset):
        h.update(chunk)
        offset += len(chunk)
    return h


def _hash_fd(fd: int) -> str:
    return _hasher(fd).hexdigest()


def sha256_at(fd: int, name: str) -> str | None:
    """The sha256 of the regular file ``name`` in directory ``fd``; None if it is absent or not a regular file."""
    try:
        f = os.open(name, os.O_RDONLY | os.O_CLOEXEC | _NOFOLLOW | os.O_NONBLOCK, dir_fd=fd)
    except OSError:
        return None
    try:
        return _hash_fd(f) if stat.S_ISREG(os.fstat(f).st_mode) else None
    finally:
        os.close(f)


@contextlib.contextmanager
def opened(root: Path, rel: str | os.PathLike, loose: bool = False, follow: bool = False):
    """A binary file to write ``root/rel`` anew: what is written replaces the name atomically on exit
    (and is listed with its hash in ``root``'s manifest), or is discarded if the block raises.

    ``loose``: ``root`` is a user's directory, not a run directory; list the file in ``FILES_MARK``.
    ``follow``: ``root`` itself may be a symlink (a user's directory). The module docstring says what is
    refused.
    """
    *sub, name = parts(rel)
    rel = "/".join((*sub, name))
    with directory(root, tuple(sub), create=True, follow=follow) as dfd:
        _regular_or_absent(dfd, name, root, rel)
        if (sub or name not in MARKS) and _exists(dfd, name) and not _listed(root, rel, follow):
            _refuse(root, rel, "no manifest of mjtrack's lists it: it is not mjtrack's")
        while True:
            tmp = f".{name[:200]}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW | os.O_CLOEXEC, 0o666, dir_fd=dfd)
                break
            except FileExistsError:  # something planted at that name (or a rare clash): never touched, a new name
                continue
        try:
            with os.fdopen(fd, "w+b") as f:
                yield f
                f.flush()
                os.fsync(f.fileno())
                digest = _hash_fd(f.fileno())
            _regular_or_absent(dfd, name, root, rel)
            os.replace(tmp, name, src_dir_fd=dfd, dst_dir_fd=dfd)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp, dir_fd=dfd)  # ours: created with O_EXCL just above
            raise
    if name not in MARKS or sub:
        record(root, {rel: digest}, loose=loose)


def _listed(root: Path, rel: str, follow: bool) -> bool:
    """Whether a manifest of ``root`` (its run's, a temporary's, or its loose files') lists ``rel`` as a file:
    what the one writer may replace. A listed file whose hash no longer holds is still mjtrack's (a store
    cut short by a crash, which ``--resume`` repairs); a command that redraws files from data refuses an
    edited one first (``check_replaceable``)."""
    with directory(root, follow=follow) as fd:
        return any(is_file_entry((entries(read_mark(fd, mark)) or {}).get(rel)) for mark in MARKS)


def write(root: Path, rel: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` as ``root/rel`` through ``opened``; returns the path."""
    with opened(root, rel) as f:
        # a lone surrogate (untrusted text the doors did not see: a controller's message) is written as its
        # escape, \udcff, as the terminal shows it, never a UnicodeEncodeError that loses the run
        f.write(data.encode("utf-8", "backslashreplace") if isinstance(data, str) else data)
    return Path(root) / rel


def savefig(fig, root: Path, rel: str, **kw) -> Path:
    """``fig.savefig`` into ``root/rel`` through ``opened`` (the format from the name's suffix)."""
    with opened(root, rel) as f:
        fig.savefig(f, format=Path(rel).suffix.lstrip("."), **kw)
    return Path(root) / rel


def makedirs(root: Path, rel: str | os.PathLike) -> Path:
    """Make ``root/rel`` (and its parents) without following a symlink; each one made is listed as ``"dir"``."""
    with directory(root, parts(rel), create=True):
        pass
    return Path(root) / rel


#: (device, inode) -> (size, sha256 object) of a file ``append`` extends: rows arrive one by one, and
#: hashing the whole table at each would cost its square.
_running: dict[tuple[int, int], tuple[int, object]] = {}


def append(root: Path, rel: str | os.PathLike, data: bytes) -> None:
    """Append ``data`` to the regular file ``root/rel`` (made if missing), synced, and list its new hash."""
    *sub, name = parts(rel)
    with directory(root, tuple(sub), create=True) as dfd:
        try:
            fd = os.open(name, os.O_RDWR | os.O_APPEND | os.O_CREAT | _NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK,
                         0o666, dir_fd=dfd)
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
                _refuse(root, "/".join(parts(rel)), "it is a symlink or not a regular file")
            raise
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                _refuse(root, "/".join(parts(rel)), "it is not a regular file")
            size, h = _running.get((st.st_dev, st.st_ino), (-1, None))
            if size != st.st_size:
                h = _hasher(fd)
            os.write(fd, data)
            os.fsync(fd)
            h.update(data)
            _running[st.st_dev, st.st_ino] = (st.st_size + len(data), h.copy())
        finally:
            os.close(fd)
    record(root, {"/".join(parts(rel)): h.hexdigest()})


# --- the manifest ---------------------------------------------------------------------------------


def read_mark(fd: int, name: str = RUN_MARK) -> dict | None:
    """The JSON record ``name`` in directory ``fd`` (``read_json``'s kind of file), or None."""
    try:
        return read_json(name, dir_fd=fd)
    except (OSError, ValueError):  # none there, a link, a FIFO, a nesting past the parser: none of mjtrack's
        return None


#: The largest JSON file of mjtrack's that is read back (summary.json, a manifest, a campaign's record).
JSON_LIMIT = 64 << 20
#: The largest other file of an output directory read back whole (a log, a table, a figure, frames).
READ_LIMIT = 1 << 30


def _read_regular(path: str | os.PathLike, dir_fd: int | None, limit: int) -> bytes:
    """The bytes of the regular file ``path`` (relative to ``dir_fd``, if given): the one open by which
    mjtrack reads back a file it finds in a directory. OSError where it cannot be opened (a link at its
    name: ``O_NOFOLLOW``); ValueError for a FIFO or a device (opened without blocking, never read) or
    more than ``limit`` bytes."""
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | _NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError("it is not a regular file")
        if st.st_size > limit:
            raise ValueError(f"it is over {limit} bytes")
        with os.fdopen(os.dup(fd), "rb") as f:
            return f.read(limit)  # one that grows meanwhile is read up to the limit
    finally:
        os.close(fd)


def read_bytes(root: Path, rel: str | os.PathLike, limit: int | None = None) -> bytes:
    """The bytes of ``root/rel``, a file of an output directory someone may have handed over: each
    component of ``rel`` opened without following a link (``root`` is as the user named it), and the
    file itself through ``_read_regular`` (at most ``limit`` bytes, ``READ_LIMIT`` by default).

    Raises
    ------
    FileNotFoundError
        None there.
    ValueError
        One line, why, for anything else: a symlink at the name or on its way, not a regular file, too large.
    """
    *sub, name = parts(rel)
    with directory(root, follow=True) as top:
        try:
            dfd = _open_path(top, sub)
        except FileNotFoundError:
            raise
        except OSError as exc:  # ENOTDIR for a link (O_DIRECTORY | O_NOFOLLOW) as for a file
            raise ValueError(f"a directory on its way is a symlink or not a directory ({exc.strerror})") from None
        try:
            return _read_regular(name, dfd, READ_LIMIT if limit is None else limit)
        except FileNotFoundError:
            raise
        except OSError as exc:
            raise ValueError("it is a symlink (never followed)" if exc.errno == errno.ELOOP
                             else f"it cannot be read ({exc.strerror})") from None
        finally:
            if dfd != top:
                os.close(dfd)


def read_json(path: str | os.PathLike, kind: type = dict, dir_fd: int | None = None):
    """The JSON value of ``path`` (relative to the directory ``dir_fd``, if given), a file mjtrack wrote, if it
    is a ``kind``.

    Raises
    ------
    OSError
        Where it cannot be opened (none there, a link: never followed).
    ValueError
        One line, why, for anything but such a file: a FIFO or a device (opened without blocking, never
        read), over ``JSON_LIMIT`` bytes, not UTF-8, not JSON, nested deeper than the parser goes, or a
        value of another type.
    """
    raw = _read_regular(path, dir_fd, JSON_LIMIT)
    try:
        value = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError("it is not UTF-8") from None
    except RecursionError:
        raise ValueError("it nests deeper than mjtrack reads") from None
    except ValueError as exc:
        raise ValueError(f"it is not valid JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(value, kind):
        raise ValueError(f"it is not a JSON {'object' if kind is dict else kind.__name__}")
    return value


def entries(rec: dict | None) -> dict[str, str] | None:
    """A manifest's ``files`` (path -> sha256, ``"dir"`` or ``"run"``), or None if it vouches for nothing
    (no list, an older mjtrack's list of names without hashes, or one written by hand). One that names a
    path outside its directory (absolute, ``..``, ``.``) or a value that is neither vouches for nothing
    either: mjtrack never wrote it, and deleting by it would reach outside."""
    files = (rec or {}).get("files")
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, str) and _inside(k)
                                              and (v in (DIR, RUN, "?") or _SHA256.fullmatch(v) or _RUN_ID.fullmatch(v))
                                              for k, v in files.items()):
        return None
    return files


_SHA256 = re.compile("[0-9a-f]{64}")


def _inside(rel: str) -> bool:
    try:
        return "/".join(parts(rel)) == rel
    except ValueError:
        return False


def record(root: Path, new: dict[str, str], loose: bool = False) -> None:
    """Add ``new`` (path -> sha256 or kind) to ``root``'s manifest: ``RUN_MARK``, else a temporary's
    ``PARTIAL_MARK`` (so that what a killed writer left can be removed by it), else nothing is recorded,
    unless ``loose``: then ``FILES_MARK`` holds them."""
    with directory(root, follow=loose) as fd:
        why = loose_mark_refusal(fd) if loose else None
        if why:  # never replaced, nor taken as a list: the user's file, or a link or a FIFO planted at its name
            _refuse(root, why.split(" ")[0], why)
        rec = read_mark(fd, RUN_MARK)
        name = RUN_MARK
        if rec is None and not loose:
            name, rec = PARTIAL_MARK, read_mark(fd, PARTIAL_MARK)
        if rec is None and loose:
            name, rec = FILES_MARK, read_mark(fd, FILES_MARK) or {"mjtrack": "files", "files": {}}
        if rec is None or not isinstance(rec.get("files"), dict):
            return
        if all(rec["files"].get(k) == v for k, v in new.items()):
            return
        rec["files"] = dict(sorted({**rec["files"], **new}.items()))
    with opened(root, name, follow=loose) as f:
        f.write((json.dumps(rec) + "\n").encode())  # json.dumps escapes every non-ASCII character


def loose_mark_refusal(fd: int) -> str | None:
    """Why a loose file (a video) may not be listed in the directory ``fd``, or None. It is listed in the run's
    manifest, if ``RUN_MARK`` there is mjtrack's; else in ``FILES_MARK``, if that is absent or mjtrack's own list.
    Anything else at either name (a file of the user's, whatever its text, a link, a FIFO, a directory) is never
    replaced, nor taken as a list: checked before a run whose video goes there (``rundir``), and again as the list
    is written."""
    for name, kind in ((RUN_MARK, None), (FILES_MARK, "files")):
        try:
            st = os.stat(name, dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            continue
        if not stat.S_ISREG(st.st_mode):
            return f"{name} there is a symlink" if stat.S_ISLNK(st.st_mode) else f"{name} there is not a regular file"
        rec = read_mark(fd, name)
        if not (isinstance(rec, dict) and isinstance(rec.get("mjtrack"), str) and rec["mjtrack"] == (kind or rec["mjtrack"])
                and entries(rec) is not None):
            return f"{name} there is not mjtrack's list of the files it wrote (move it away)"
        return None  # mjtrack's run directory, or its list of loose files: the first found holds the file
    return None


def owned(root: Path, rel: str) -> bool:
    """True iff ``root``'s manifest (``RUN_MARK``, else ``FILES_MARK``) lists ``rel`` with the hash it has now, or, for
    a file of a run nested in ``root`` (listed ``RUN``), that run's manifest does."""
    *sub, name = parts(rel)
    try:
        with directory(root, follow=True) as fd:
            files = entries(read_mark(fd)) or entries(read_mark(fd, FILES_MARK)) or {}
            for i in range(1, len(sub) + 1):  # a run nested in this one (a comparison's): its own manifest vouches
                if is_run(entry := files.get("/".join(sub[:i]))):
                    inner = Path(root, *sub[:i])
                    if not stat.S_ISDIR(os.lstat(inner).st_mode):
                        return False
                    with directory(inner) as ifd:
                        if not same_run(entry, ifd):
                            return False
                    return owned(inner, "/".join((*sub[i:], name)))
            want = files.get("/".join(parts(rel)))
            if not is_file_entry(want):
                return False
            with directory(root, tuple(sub), follow=True) as dfd:
                return sha256_at(dfd, name) == want
    except (OSError, UnsafeOutput):
        return False


def check_replaceable(root: Path, rels) -> None:
    """UnsafeOutput naming the first of ``rels`` that is there and not ``owned``: checked for a whole command's
    files before it writes the first, so that a refusal leaves nothing rewritten (``opened`` refuses each one
    again as it comes)."""
    for rel in rels:
        if os.path.lexists(Path(root) / rel) and not owned(root, rel):
            _refuse(root, rel, "mjtrack did not write it as it is now (its manifest does not list it with the hash it "
                               "has now: it was edited, or is not mjtrack's)")


def check_sources(root: Path, rels) -> None:
    """ConfigError naming the first of ``rels`` that is there and not ``owned``, where ``root`` holds mjtrack's
    mark: checked before a command draws from them (plot, render, report). What it draws into a marked
    directory is listed there as mjtrack's, so it is drawn only from what mjtrack wrote. In a directory
    without a mark the files are the user's own data, and what is drawn from them is listed nowhere."""
    from ..errors import ConfigError

    try:
        with directory(root, follow=True) as fd:
            marked = read_mark(fd) is not None
    except (OSError, UnsafeOutput):
        return  # not a directory mjtrack can open: the reader that comes next says why, in its own line
    for rel in rels if marked else ():
        try:  # a link or a FIFO there is the reader's to refuse, as what it is
            regular = stat.S_ISREG(os.lstat(Path(root) / rel).st_mode)
        except OSError:
            regular = False
        if regular and not owned(root, rel):
            raise ConfigError(str(Path(root) / rel), "was changed after mjtrack wrote it (the run's manifest, "
                              f"{RUN_MARK}, lists it with another sha256 or not at all), and mjtrack draws in a "
                              "directory it marked only from its own files: copy the files to a new directory "
                              "to draw the edited ones")


def check_as_listed(root: Path, listed: dict[str, str]) -> None:
    """UnsafeOutput naming the first entry of ``listed`` (a manifest's path -> sha256 or ``DIR``) that ``root``
    does not hold as listed: a file missing, edited, a link or not a regular file; a directory missing or not
    a directory; or a directory on the way that is a link or not a directory."""
    for rel in sorted(listed, key=lambda r: (r.count("/"), r)):  # figures/ before figures/x.png: the cause first
        path = Path(root) / rel
        try:
            for up in [*reversed(path.relative_to(root).parents)][1:]:
                if not stat.S_ISDIR(os.lstat(Path(root) / up).st_mode):
                    _refuse(root, rel, f"{up} on its way is a link or not a directory")
            st = os.lstat(path)
        except FileNotFoundError:
            _refuse(root, rel, "it is listed in the manifest and missing")
        if listed[rel] == DIR:
            if not stat.S_ISDIR(st.st_mode):
                _refuse(root, rel, "it is listed as a directory and is a link or not a directory")
        elif not owned(root, rel):
            _refuse(root, rel, "mjtrack did not write it as it is now (its manifest does not list it with the hash "
                               "it has now: it was edited, or is not mjtrack's)")


def listing(root: Path) -> dict[str, str]:
    """What a fresh temporary ``root`` holds, as manifest entries: a nested marked directory is one ``"run"``."""
    out = {}
    for here, dirs, names in os.walk(root):
        rel = Path(here).relative_to(root)
        for d in list(dirs):
            key = (rel / d).as_posix()
            if os.path.isfile(Path(here, d, RUN_MARK)) and not os.path.islink(Path(here, d)):
                out[key] = run_entry(Path(here, d))
                dirs.remove(d)
            else:
                out[key] = DIR
        with directory(Path(here)) as fd:
            for n in names:
                if not (rel == Path(".") and n in MARKS):
                    out[(rel / n).as_posix()] = sha256_at(fd, n) or "?"
    return dict(sorted(out.items()))


def remove_owned(root: Path, is_stale_temp=lambda fd, name: False, temporary: bool = False) -> bool:
    """Delete the directory ``root`` by its manifest (``RUN_MARK``, or a temporary's ``PARTIAL_MARK``): each
    listed file whose hash still matches, each nested ``"run"`` by its own manifest, each listed directory
    once empty, then the marks and ``root``.

    Nothing is followed and nothing unlisted is touched: ``is_stale_temp(fd, name)`` picks the killed
    writers' temporaries inside, and each goes by its own manifest the same way, never whole by its mark's
    text. Returns False if something was left (and ``root`` with it).
    """
    with directory(root) as fd:
        _remove_in(fd, is_stale_temp, temporary)
    try:
        os.rmdir(root)
        return True
    except OSError:
        return False


def _remove_in(fd: int, is_stale_temp, temporary: bool = False) -> None:
    """``remove_owned``'s work in the directory ``fd``, by the manifest there."""
    files = entries(read_mark(fd)) or entries(read_mark(fd, PARTIAL_MARK)) or {}
    for rel in sorted(files, key=lambda k: (-k.count("/"), k)):  # the deepest first: a directory after its files
        *sub, name = parts(rel)
        try:
            dfd = _open_path(fd, sub)
        except OSError:
            continue
        try:
            kind = files[rel]
            if kind == DIR or is_run(kind):
                if is_run(kind) or _is_dir(dfd, name):
                    with contextlib.suppress(OSError):
                        sfd = _open_path(dfd, [name])
                        try:
                            if is_run(kind):
                                if same_run(kind, sfd):  # another run moved in at its name is never ours to delete
                                    _remove_in(sfd, is_stale_temp, False)
                            else:
                                _remove_stale(sfd, is_stale_temp)
                        finally:
                            os.close(sfd)
                    with contextlib.suppress(OSError):
                        os.rmdir(name, dir_fd=dfd)
            elif sha256_at(dfd, name) == kind:
                os.unlink(name, dir_fd=dfd)
        finally:
            if dfd != fd:
                os.close(dfd)
    _remove_stale(fd, is_stale_temp)
    # the run's manifest, and a temporary's own mark; a file at another mark's name in a published run is not
    # mjtrack's (pass 21), and a loose files' list is never in a run
    for m in (RUN_MARK, PARTIAL_MARK) if temporary else (RUN_MARK,):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(m, dir_fd=fd)  # unlink never follows a link: a planted one goes, its target stays


def _remove_stale(fd: int, is_stale_temp) -> None:
    """The killed writers' temporaries in the directory ``fd``, each by its own manifest, then itself if empty."""
    for n in os.listdir(fd):
        if is_stale_temp(fd, n):
            with contextlib.suppress(OSError):
                sub = _open_path(fd, [n])
                try:
                    _remove_in(sub, is_stale_temp, True)
                finally:
                    os.close(sub)
                os.rmdir(n, dir_fd=fd)


def _is_dir(fd: int, name: str) -> bool:
    try:
        return stat.S_ISDIR(os.stat(name, dir_fd=fd, follow_symlinks=False).st_mode)
    except OSError:
        return False


def _open_path(fd: int, sub) -> int:
    """``sub`` below the directory ``fd``, each component opened without following a link (``fd`` itself if empty)."""
    cur = fd
    for name in sub:
        nxt = os.open(name, _DIR_FLAGS | _NOFOLLOW, dir_fd=cur)
        if cur != fd:
            os.close(cur)
        cur = nxt
    return cur


def unlink(root: Path, rel: str) -> None:
    """Remove the name ``root/rel`` if present; a link there goes, what it points to stays."""
    *sub, name = parts(rel)
    with contextlib.suppress(FileNotFoundError), directory(root, tuple(sub)) as fd:
        os.unlink(name, dir_fd=fd)


def place(tmp_dir: Path, path: Path, replace: bool) -> None:
    """Move the file ``tmp_dir/<path's name>`` (a temporary directory's, beside ``path``) to ``path`` and
    list it, with its hash, in the manifest of ``path``'s directory (``loose``: ``FILES_MARK`` there if it
    is not a run directory). ``replace``: an existing regular file there may be replaced (the caller
    checked that mjtrack wrote it); else FileExistsError if the name is taken.
    """
    from .rundir import rename_noreplace

    parent, name = (path.parent if str(path.parent) else Path(".")), path.name
    with directory(tmp_dir) as src, directory(parent, follow=True) as dst:
        digest = sha256_at(src, name)
        if replace:
            _regular_or_absent(dst, name, parent, name)
            os.replace(name, name, src_dir_fd=src, dst_dir_fd=dst)
        else:
            rename_noreplace(name, name, src_dir_fd=src, dst_dir_fd=dst)
    record(parent, {name: digest}, loose=True)
