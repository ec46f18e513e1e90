"""The project's one JIT switch.

The hot path (the law, the vehicles' forces, the small linear algebra) is
plain numpy-style Python compiled by numba, cached on disk, in nopython mode
and without fastmath, so results stay IEEE-exact and repeatable. Setting
MJTRACK_NO_JIT=1 runs the same source as ordinary Python (slow, for debugging
and for checking the compiled code against the interpreter).

numba's cache checks only the source file of the function it caches, not of
the functions it calls and inlines, so a change to the law would leave the
runner's cached step stale. The cache therefore lives in a directory named
after a hash of the compiled code's sources and the numba version: every file
that defines a compiled function, with every mjtrack module those import, and
the specialiser that copies them. An edit elsewhere (the CLI, the outputs, a
campaign) keeps the cache warm; compiled code can only reach a name through
an import, so the closure covers everything it can read.
"""

import ast
import atexit
import hashlib
import json
import os
import pickle
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path

JIT = os.environ.get("MJTRACK_NO_JIT") != "1"
_PACKAGE = Path(__file__).resolve().parents[1]  # mjtrack/, this module being in mjtrack/support/
_CACHE_ROOT = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjtrack"


def _module_file(package: Path, name: str) -> Path | None:
    base = package.parent.joinpath(*name.split("."))
    return next((c for c in (base.with_suffix(".py"), base / "__init__.py") if c.is_file()), None)


def _imported(package: Path, f: Path) -> set[Path]:
    """The source files of ``package`` that ``f`` imports (absolute or relative), modules or packages."""
    out = set()
    here = list(f.relative_to(package.parent).parts[:-1])
    for node in ast.walk(ast.parse(f.read_bytes())):
        if isinstance(node, ast.ImportFrom):
            mod = ".".join(here[:len(here) - node.level + 1] + [node.module or ""]).strip(".") if node.level \
                else node.module or ""
            names = [f"{mod}.{a.name}" for a in node.names] + [mod]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] == package.name and (m := _module_file(package, name)) is not None:
                out.add(m)
                break
    return out


def _regular(path) -> bytes:
    """The bytes of the cache file ``path``, opened without following a link and without blocking, and read
    only if it is a regular file: a FIFO or a device planted in the cache would hang the open or the read,
    where SIGTERM could not stop it. FileNotFoundError where there is none (numba's miss); ValueError for a
    link or anything but a regular file (a damaged entry, which is said)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        raise
    except OSError as exc:  # ELOOP: a link
        raise ValueError(f"{path} cannot be opened as a file of its own ({exc.strerror})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError(f"{path} is not a regular file")
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read()
    finally:
        os.close(fd)


def compiled_sources(package: Path = _PACKAGE) -> list[Path]:
    """Every file whose text the compiled code depends on (the module docstring says why these).

    Parsing the imports at every start of every process is slow; the list is
    kept beside the caches and reused while no source file's size or modification time has changed
    (what Python's own bytecode cache trusts). Only the list is kept: the hash reads the files.
    """
    files = sorted(package.rglob("*.py"))
    stamp = [[str(f), st.st_mtime_ns, st.st_size] for f in files for st in (f.stat(),)]
    memo = _CACHE_ROOT / f"compiled-sources-{hashlib.sha256(str(package).encode()).hexdigest()[:16]}.json"
    try:
        kept = json.loads(_regular(memo))  # a FIFO or a link planted there hung every import (pass 14)
        # each entry one of the package's own files, as stamped: a bit flipped in a path (kernal.py, or one
        # outside the package) broke every import with a traceback, before the memo could be rewritten (pass 15)
        if kept["stamp"] == stamp and set(kept["closure"]) <= {str(f) for f in files}:
            return [Path(f) for f in kept["closure"]]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    seeds = [f for f in files if re.search(rb"@njit|\bnjit\(", f.read_bytes())]
    done, todo = set(), [*seeds, package / "support" / "specialise.py"]
    while todo:
        f = todo.pop()
        if f not in done:
            done.add(f)
            todo += _imported(package, f) - done
    closure = sorted(done)
    try:  # a read-only or full cache directory only costs the parse next time
        memo.parent.mkdir(parents=True, exist_ok=True)
        if memo.is_symlink() or (memo.exists() and not memo.is_file()):
            return closure  # a link or a FIFO at the memo's name is not mjtrack's to replace: the parse each time
        tmp = memo.with_name(f"{memo.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"stamp": stamp, "closure": [str(f) for f in closure]}))
        os.replace(tmp, memo)
    except OSError:
        pass
    return closure


def source_hash(package: Path = _PACKAGE, compiled: bool = False) -> str:
    """A hash of ``package``'s sources (only ``compiled_sources`` with ``compiled``) and numba's version."""
    h = hashlib.sha256()
    for f in sorted(compiled_sources(package) if compiled else package.rglob("*.py")):
        h.update(f.relative_to(package).as_posix().encode())
        h.update(f.read_bytes())
    try:
        from importlib.metadata import version

        h.update(version("numba").encode())
    except Exception:
        pass
    return h.hexdigest()[:16]


#: A hash of every mjtrack source file and the numba version: a campaign's inputs (``mjtrack.inputs.provenance``).
SOURCE_HASH = source_hash()
#: A hash of the compiled code's sources (``compiled_sources``) and the numba version: names the cache.
CACHE_HASH = source_hash(compiled=True)
CACHE_DIR = _CACHE_ROOT / f"numba-{CACHE_HASH}"


#: The kind of ``say``'s line for damaged entries: one line for all of them, however many there are.
DAMAGED = "damaged"


def say(kind: str, text: str, said: set = set()) -> None:
    """One line on stderr, once per process for each ``kind``: the cache is a speed, never a reason to stop."""
    if kind not in said:
        said.add(kind)
        try:
            sys.stderr.write(f"mjtrack: {text}\n")
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):  # a closed or full stderr: nobody to tell
            pass


_say = say


def _unusable(directory: Path) -> str | None:
    """Why numba could not keep its cache in ``directory`` (it then refuses to compile at all), or None."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".mjtrack-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


#: The suffix of the file beside each cache entry that holds its SHA-256.
CHECKSUM = ".sha256"


def private_dir(made: list = []) -> Path:
    """A cache directory of this process's own (made once, removed at its exit by it, not by its children):
    where the compiled code goes when the shared cache cannot take it."""
    if not made:
        made.append(Path(tempfile.mkdtemp(prefix="mjtrack-numba-")))
        owner = os.getpid()
        atexit.register(lambda: os.getpid() == owner and shutil.rmtree(made[0], ignore_errors=True))
    return made[0]


def cache_dir() -> Path:
    """The cache directory in use: numba's, as ``_degrade`` settled it (the shared one, or a private one)."""
    # empty is unset, as numba reads it: Path("") is the working directory, where 40 MB of cache landed (pass 14)
    return Path(os.environ.get("NUMBA_CACHE_DIR") or CACHE_DIR)


def _degrade() -> None:
    """Make numba's cache degrade instead of failing (issue 39): an unwritable directory gives way to a
    private one for this process and its children; an unreadable index or entry (truncated, bit-flipped,
    another build's) is a miss, compiled afresh and written over. Each entry is written with its SHA-256
    and read only if it matches. Each says so in one line."""
    from numba.core import caching

    wanted = cache_dir()
    why = _unusable(wanted)
    if why is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(private_dir())
        say("unusable", f"numba's cache directory {wanted} is unusable ({why}); compiling without it (slower, not cached)")
    else:
        os.environ["NUMBA_CACHE_DIR"] = str(wanted)
    load_index, load_overload = caching.IndexDataCacheFile._load_index, caching.Cache.load_overload

    def index_or_empty(self):
        try:
            try:
                _regular(self._index_path)  # numba's own open would wait forever on a FIFO
            except FileNotFoundError:
                pass  # numba's miss
            return load_index(self)
        except Exception as exc:  # pickle's errors are of many kinds (UnpicklingError, EOFError, ValueError...)
            _say(DAMAGED, f"numba's cache has unreadable entries (first: the index {self._index_path}, "
                          f"{type(exc).__name__}); compiling them afresh")
            return {}

    def overload_or_miss(self, sig, target_context):
        try:
            return load_overload(self, sig, target_context)
        except Exception as exc:  # a damaged entry: LLVM's bitcode reader, pickle, a missing symbol
            _say(DAMAGED, f"numba's cache has unreadable entries (first: the entry for {self._name}, "
                          f"{type(exc).__name__}); compiling them afresh")
            return None

    def save_data(self, name, data):
        raw = self._dump(data)
        path = self._data_path(name)
        with self._open_for_write(path) as f:
            f.write(raw)
        with self._open_for_write(path + CHECKSUM) as f:
            f.write(hashlib.sha256(raw).hexdigest().encode())

    def load_data(self, name):
        # numba trusts its entries: one flipped bit of machine code is a segfault at the first call. An
        # entry without its checksum (numba's own, an older mjtrack's) is a miss (OSError: numba's load).
        path = self._data_path(name)
        raw = _regular(path)
        if _regular(path + CHECKSUM) != hashlib.sha256(raw).hexdigest().encode():
            raise ValueError("its checksum does not match")
        return pickle.loads(raw)

    save_overload = caching.Cache.save_overload

    def save_or_skip(self, sig, data):
        try:
            save_overload(self, sig, data)
        except Exception as exc:  # a directory or another file in an entry's place, which numba cannot replace
            _say(DAMAGED, f"numba's cache has unreadable entries (first: the entry for {self._name}, "
                          f"{type(exc).__name__}); compiling them afresh")

    caching.Cache.save_overload = save_or_skip
    caching.IndexDataCacheFile._load_index = index_or_empty
    caching.IndexDataCacheFile._save_data = save_data
    caching.IndexDataCacheFile._load_data = load_data
    caching.Cache.load_overload = overload_or_miss


if JIT:
    _degrade()
    from numba import njit as _njit

    def njit(fn=None, *, inline=False):
        """Compile ``fn`` (cached, nogil). ``inline=True`` inlines it into its callers' numba IR: it
        then has no machine code of its own, so a large callee is generated once per entry point
        instead of once more for itself (``mjtrack.control.kernel``)."""
        if fn is None:
            return lambda f: njit(f, inline=inline)
        return _njit(cache=True, nogil=True, inline="always" if inline else "never")(fn)
else:
    def njit(fn=None, *, inline=False):
        return fn if fn is not None else (lambda f: f)


#: numba's index files of the two entry points a run compiles: the law Python calls, and the loop.
#: The names follow ``mjtrack.support.specialise.specialised_name`` and the functions' names.
COMPILED_RUN = ("*kernel__*.law_of-*.nbi", "*loop__*.advance-*.nbi")


def cache_is_cold() -> bool:
    """True when no vehicle's law and loop are both cached yet (the first run compiles them, ~25 s)."""
    if not JIT:
        return False
    cache = cache_dir()
    return not all(any(cache.rglob(pattern)) for pattern in COMPILED_RUN)
