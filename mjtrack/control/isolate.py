"""A user's controller runs in a child process, from its import on, so that nothing it does reaches mjtrack's.

``controller.type = "python"`` runs code mjtrack did not write. In mjtrack's own process a segfault
in an extension, ``os._exit``, a constructor with side effects, or a C call that masks every signal
and never returns would take the run down with no message, or hold it past any limit; and code
that went looking could rewrite the log, the verdict or MuJoCo's state. So with
``controller.isolation = "process"`` (the default) mjtrack itself never imports the user's module:

- ``probe`` (when the scenario is built): a forked child imports it, checks the protocol on the
  class, builds it with ``[controller.params]`` and calls its ``check(model)``. The parent learns
  the outcome, whether it offers a compiled ``kernel``, and the files of every module the import
  brought in from outside the standard library and site-packages (what provenance and ``--resume``
  hash: the controller's closure, not its target module alone).
- ``mjtrack.sim.session.Session`` (each run, on this module's box): a child forked for the run builds the controller afresh, resets it, and
  answers u at each control step. The plant, the loop, the verdict and the log stay in the parent:
  the child receives the measured state and p_d's row, and what it sends back is read as the
  inputs' floats, nothing else. A controller can choose its u, which is its job, and nothing more.

Nothing crosses back but JSON (never a pickle: unpickling runs code) and those floats. Before the
user's code runs, a child closes every descriptor it inherited but its own pipes (a campaign
worker's socket, a store, a lock), ignores the terminal's signals (the parent decides what they
mean) and is killed by the kernel if the parent dies (PR_SET_PDEATHSIG). Where the kernel allows
(``sandboxed``), the user's code then runs as the first process of user, PID and mount namespaces of
its own: it can name no process of mjtrack's, what it forks dies with it, and it sees read-only
everything the parent imports from or loads later (``protected``); a temporary directory (a campaign's
under /tmp, say) is a private, empty one. Elsewhere the child's first process is a subreaper: what the controller forks and
orphans is adopted there, and killed when the run ends, before any result is written (mjtrack's own
process adopts nothing, so it never mistakes a process of an API user's for one of the controller's). While a child
lives the parent is not dumpable, so a process of the same user can neither ptrace it nor write
its memory through /proc. If the child dies, overruns the run's wall-time limit, or answers what is
not a frame, the run ends (``error``, or ``timeout``) with a line naming how, and keeps its log up
to that control step. ``controller.isolation = "none"`` runs a trusted controller in mjtrack's own
process, at full speed.

What is not closed: the user's other files are the controller's to write (it runs as the user),
and without namespaces a child can signal its parent and write where the parent imports from.
"""

from __future__ import annotations

import gc
import json
import mmap
import os
import re
import select
import signal
import sys
import time

import numpy as np

from ..support import _signals
from ..support._children import describe_exit, die_with
from ..errors import ConfigError
from .closure import _roots, _user_file, _within, closure, static_closure

#: Values of ``controller.isolation``: the default, and the opt-out for a trusted controller.
ISOLATION = ("process", "none")

#: Seconds past a run's wall-time limit that a child may still take to answer: the loop checks the limit
#: between segments, with its last row, and that is the better end.
GRACE_S = 2.0
#: Seconds a controller's import, construction and ``check`` may take in ``probe`` (importing torch
#: takes seconds; a constructor that never returns would otherwise hold the command forever).
PROBE_LIMIT_S = 120.0
#: The exit code of a child whose sandbox could not be made as ``sandboxed`` had found it could.
SANDBOX_FAILED = 98
#: Seconds a relay may take to end the user's code and what it left behind (``_relay``) before it is killed.
RELAY_S = 2.0
#: Characters of a line the child printed that mjtrack's stderr shows, and of all it printed.
SAID_LIMIT, SHOWN_LIMIT = 2000, 1 << 20
#: Bytes of JSON a child may answer with: a Result's scalars, a closure of module paths.
ANSWER_LIMIT = 1 << 22
#: Where a child looks for bytecode: a path below a file, so that nothing is ever read from, or written to, it.
NO_PYCACHE = "/dev/null/mjtrack-reads-sources"
#: The most module files a probe's child may name (each is hashed at every run's start).
REPORTED_LIMIT = 4096


class Isolated:
    """A user's controller, named by ``target`` and built from ``params``, to run in a child process.

    The parent holds no object of the user's: ``has_kernel`` and ``files`` (the closure's module
    files) are what ``probe``'s child reported.
    """

    def __init__(self, target: str, params: dict, has_kernel: bool, files: list[str]):
        self.target, self.params, self.has_kernel, self.files = target, params, has_kernel, files
        self.name = target.partition(":")[2]

    def build(self):
        """The controller itself: only ever called in a child."""
        from . import protocol

        return protocol.load(self.target, self.params)


def probe(target: str, params: dict, model, ref0) -> Isolated:
    """Import, check and build the controller ``target`` in a child, call its ``check(model)``, and its
    ``kernel(model, ref0)`` if it has one: the module that names is part of its closure.

    Raises
    ------
    ConfigError
        What the child's build raised, or how the child ended before it answered.
    """
    def build():
        from . import protocol

        # what the import prints (`this`, a banner) is not mjtrack's to show: the run's child keeps its stdout
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        before = set(sys.modules)
        obj = protocol.load(target, params)
        protocol.check(obj, "python", model)
        has_kernel = callable(protocol.attribute(obj, "kernel"))
        step = protocol.kernel(obj, model, ref0)[3] if has_kernel else None  # imports the step's module
        return {"has_kernel": has_kernel, "files": closure(before), "step": step}

    answer = in_child(build, time.perf_counter() + PROBE_LIMIT_S)
    name = target.partition(":")[2] or target
    if answer is None:
        raise ConfigError("controller.target", f"building {name} did not finish within {PROBE_LIMIT_S:g} s "
                                               "(its process was killed)")
    if "config" in answer:
        raise ConfigError(*answer["config"])
    if "died" in answer:
        raise ConfigError("controller.target", f"{name}'s process ended while it was imported and built "
                                               f"({answer['died']}), before it answered")
    if "raised" in answer:
        raise ConfigError("controller.target", f"building {name} raised {answer['raised']}")
    value = answer.get("value")
    reported = value.get("files") if isinstance(value, dict) else None
    if not (isinstance(value, dict) and isinstance(value.get("has_kernel"), bool) and isinstance(reported, list)):
        raise ConfigError("controller.target", f"building {name} answered what is not a probe's answer")
    # The child's list can only add to what the parent finds itself: it cannot hide the target or a helper. And
    # only what an import could have found: a file on this process's sys.path (not a library's, not one its
    # box hid), at most REPORTED_LIMIT of them, for the parent hashes each at every run's start.
    roots = _roots()
    places = {os.path.realpath(p or os.curdir) for p in sys.path if isinstance(p, str)}
    found = [f for g in reported[:REPORTED_LIMIT] if (f := _user_file(g, roots)) and any(_within(f, p) for p in places)]
    files = set(static_closure(target)) | set(found)
    if isinstance(value.get("step"), str):  # the kernel's module, and what its text imports, found here too
        files |= set(static_closure(value["step"]))
    return Isolated(target, dict(params), value["has_kernel"], sorted(files))


def shared_array(shape, dtype) -> np.ndarray:
    """A zeroed array in anonymous shared memory: a child forked after this writes where the parent reads."""
    n = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return np.frombuffer(mmap.mmap(-1, max(n, 1)), dtype=dtype, count=int(np.prod(shape))).reshape(shape)


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):  # what the child printed, before os._exit drops it
        try:
            stream.flush()
        except BaseException:
            pass


def attempt(fn) -> dict:
    """``{"value": fn()}``, or what it raised: ``{"config": [key, message]}`` or ``{"raised": text}``."""
    from .protocol import line

    try:
        return {"value": fn()}
    except ConfigError as exc:
        return {"config": [exc.key, exc.message]}
    except BaseException as exc:  # SystemExit included: it is the controller's, not a reason to stop mjtrack
        return {"raised": f"{type(exc).__name__}: {line(exc)}{_where(exc)}"}


def _where(exc: BaseException) -> str:
    """`` at FILE:LINE``, the innermost frame ``exc`` was raised in, for a user to find it by."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__) if exc.__traceback__ is not None else []
    return f" at {os.path.basename(frames[-1].filename)}:{frames[-1].lineno}" if frames else ""


def _answer(fn) -> bytes:
    """``fn()``'s value, or what it raised, as the JSON a child sends."""
    try:
        return json.dumps(attempt(fn), allow_nan=True).encode()
    except (TypeError, ValueError) as exc:
        return json.dumps({"raised": f"an answer that is not JSON ({exc})"}).encode()


def in_child(fn, deadline: float | None) -> dict | None:
    """``fn()`` in a forked child: ``{"value": ...}`` (JSON), ``{"config": [key, message]}``, ``{"raised":
    text}`` or ``{"died": how}``; None if the child overran ``deadline`` (a ``time.perf_counter()``
    value) and was killed. A signal to the parent kills the child and is raised here."""
    watch = fork(lambda writer, reader: send_frame(writer, b"a", _answer(fn)))
    try:
        frame = watch.frame(deadline)
    finally:
        code = watch.close()
    if frame is None:
        return None
    tag, payload = frame
    if tag != b"a":
        return {"died": describe_exit(code)} if tag == b"" else {"raised": "an answer that is not a frame of mjtrack's"}
    try:
        answer = json.loads(payload)
    except (ValueError, RecursionError):
        return {"raised": "an answer that is not JSON"}
    if not (isinstance(answer, dict) and len(answer) == 1):
        return {"raised": "an answer of the wrong shape"}
    if "config" in answer:  # the key stays the controller's, the text one printable line, as a run's frames
        return _error(answer["config"]) or {"raised": "an answer of the wrong shape"}
    if "raised" in answer:
        from .protocol import printable

        return {"raised": printable(str(answer["raised"]))[:2000]}
    return answer if "value" in answer else {"raised": "an answer of the wrong shape"}


def _error(c) -> dict | None:
    """A child's ``[key, message]`` as ``{"config": ...}``: the key under ``controller.`` (else
    ``controller.target``: a controller's error cannot blame another key), the message one printable
    line; None for anything else."""
    from .protocol import printable

    if isinstance(c, list) and len(c) == 2 and all(isinstance(x, str) for x in c):
        key = c[0] if c[0].startswith("controller.") and c[0].isprintable() else "controller.target"
        return {"config": [key, printable(c[1])[:2000]]}
    return None


#: Seconds either side of a run's pipes polls for the other's next frame before it sleeps in the kernel.
#: A round trip of sleeping processes costs two wake-ups, polling a fraction of that (docs/controllers.md,
#: ``benchmarks/bench_isolation.py``). It covers a cheap controller's compute and the physics
#: between control steps, and bounds what a waiting process takes from another run's core.
SPIN_S = 100e-6


def wait_ready(poll, deadline: float | None) -> list[int]:
    """The descriptors of ``poll`` that are ready, polled for ``SPIN_S``, then slept on until ``deadline``
    (a ``time.perf_counter()`` value; None: no limit); empty past it."""
    now = time.perf_counter()
    end = now + SPIN_S
    while now < end:
        ready = poll.poll(0)
        if ready:
            return [fd for fd, _ in ready]
        now = time.perf_counter()
    ms = None if deadline is None else max(0, int((deadline - now) * 1e3) + 1)
    return [fd for fd, _ in poll.poll(ms)]


def send_frame(fd: int, tag: bytes, payload: bytes = b"") -> None:
    """A frame to the parent: a tag byte, the payload's length (4 bytes) and the payload."""
    view = memoryview(tag + len(payload).to_bytes(4, "little") + payload)
    while view:
        view = view[os.write(fd, view):]


def fork(body, cache: str | None = None) -> "_Watch":
    """A forked child that runs ``body(writer, reader)``, its two ends of the pipes to and from the parent,
    and leaves without running the parent's exit handlers; the parent's ``_Watch`` of it. ``cache``: the
    numba cache the child may keep (``controllers_cache``'s), if any."""
    to_child, from_parent = os.pipe()
    from_child, to_parent = os.pipe()
    said, says = os.pipe()  # the child's stdout and stderr, which mjtrack's process relays (``_Watch.relay``)
    parent, boxed = os.getpid(), sandboxed()
    sealed = protected() if boxed else []
    guard_parent()
    pid = os.fork()
    if pid == 0:
        # The parent's heap is never collected here: its garbage's finalizers (a TemporaryDirectory's removal,
        # a lazy import) are the parent's to run, not to run again, at random, inside the user's code.
        gc.freeze()
        try:
            _enter_child(parent, keep=(to_parent, to_child), output=says)
            if boxed:  # the user's code runs in a grandchild, pid 1 of a namespace of its own
                if not _unshare(sealed, cache):  # as sandboxed() found it would: never the user's code unsealed
                    os._exit(SANDBOX_FAILED)
            _relay(cache, boxed)
            body(to_parent, to_child)
        finally:
            _flush()
            os._exit(0)
    os.close(to_child)
    os.close(to_parent)
    os.close(says)
    return _Watch(pid, from_child, from_parent, said)


#: clone(2) flags (linux/sched.h).
CLONE_NEWNS, CLONE_NEWUSER, CLONE_NEWPID, CLONE_NEWNET = 0x00020000, 0x10000000, 0x20000000, 0x40000000
CLONE_NEWIPC = 0x08000000
#: mount(2) flags (linux/mount.h), and statvfs's flags that a remount in a user namespace must keep.
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 1, 2, 4, 8, 32, 4096, 16384, 1 << 18
_KEPT = tuple((getattr(os, name, st), ms) for name, st, ms in (  # the os constants are Linux's only, as is this
    ("ST_NOSUID", 2, 2), ("ST_NODEV", 4, 4), ("ST_NOEXEC", 8, 8), ("ST_NOATIME", 1024, 1024),
    ("ST_NODIRATIME", 2048, 2048), ("ST_RELATIME", 4096, 1 << 21)))
_namespaces: dict[str, bool] = {}
def protected() -> list[str]:
    """What a child of mjtrack's sees read-only within the temporary directories (the rest of the tree is
    read-only to it anyway): everything the parent imports from, reads or runs later. Every entry of ``sys.path`` (a module planted in the user's own directory would
    shadow matplotlib when the parent draws the figures), mjtrack's package and checkout, the
    interpreter's prefixes and user site directory (what a later mjtrack starts from), the home, the
    working directory, PATH, the configuration directories, and mjtrack's numba cache (a planted entry
    would be the parent's machine code); each that exists, the cache made first."""
    import site

    from ..support import _jit

    roots = {str(_jit._CACHE_ROOT), str(_jit.cache_dir())}  # the second, where _degrade chose a private one
    for root in roots:
        os.makedirs(root, exist_ok=True)  # else a child could make it, with entries of its own
    from ..support import digest

    # the standard library, site-packages and mjtrack's package (the modules that are not the user's), and
    # the checkout mjtrack may be in (its models, its .git: git runs a repository's filters)
    paths = {*_roots(), str(digest.CHECKOUT), *roots}
    paths |= {sys.prefix, sys.exec_prefix, sys.base_prefix, sys.base_exec_prefix}
    paths |= {os.path.abspath(p or os.curdir) for p in sys.path if isinstance(p, str)}
    # what the parent reads or runs after the run, where a temporary directory would leave it writable: the
    # working directory (matplotlib reads ./matplotlibrc), the programs on PATH (git, ffmpeg, latex) and
    # the configuration and cache directories (matplotlib's rc and font cache)
    paths.add(os.getcwd())
    paths.add(os.path.expanduser("~"))  # read-only anyway unless it is in a temporary directory: then all of it
    paths |= {p for p in os.environ.get("PATH", "").split(os.pathsep) if p}
    paths |= {os.environ[k] for k in ("MPLCONFIGDIR", "XDG_CONFIG_HOME", "XDG_CACHE_HOME") if os.environ.get(k)}
    if site.ENABLE_USER_SITE:
        paths.add(site.getusersitepackages())
    return sorted({os.path.realpath(p) for p in paths if os.path.exists(p)})


def sandboxed() -> bool:
    """Whether this kernel lets a child of mjtrack's take the namespaces ``_unshare`` and ``_lock`` make, with
    the tree read-only (Linux, where unprivileged user namespaces are allowed): then the user's code
    cannot name, so cannot signal, any process outside its run, holds no capability over the parent even
    when run by root, and can write only in the temporary directories. Tried once, in a throwaway child."""
    if "ok" not in _namespaces:
        if not sys.platform.startswith("linux"):
            _namespaces["ok"] = False
        else:
            sealed = protected()
            pid = os.fork()
            if pid == 0:
                ok = _unshare(sealed) and (not sealed or not os.access(sealed[0], os.W_OK))
                if ok:  # the user's side too: its own namespace, where the mounts are locked
                    pid = os.fork()
                    if pid == 0:
                        os._exit(0 if _lock(None) and not os.access(sealed[0], os.W_OK) else 1)
                    ok = _reap(pid) == 0
                os._exit(0 if ok else 1)
            _namespaces["ok"] = _reap(pid) == 0
        if not _namespaces["ok"]:  # said, not silently taken: what the user's code can reach is less closed
            from ..support import _jit

            _jit.say("namespaces", "this kernel gives a user's controller no namespaces of its own: it runs in a "
                                   "process of its own, which can signal mjtrack's and write where mjtrack reads "
                                   "(docs/controllers.md)")
    return _namespaces["ok"]


def _unshare(sealed: list[str], cache: str | None = None) -> bool:
    """Enter new user, PID, mount and network namespaces (the next child is the PID namespace's first), with this
    user's uid and gid mapped to themselves, so files look as they did; False where the kernel refuses any of it.

    The whole tree is read-only there, and each temporary directory is a private, empty one (a tmpfs,
    gone with the namespace): nothing the child writes outlives it, so no earlier run's results, no
    PATH entry yet to be made, nothing the parent or a later mjtrack reads, whatever its name. Into those
    come back, read-only, the ``sealed`` paths that lie in them (the child imports its own modules from
    there), and read-write its numba ``cache``. A temporary directory that is itself sealed (a working
    directory of /tmp) stays as it is, read-only.
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    ids = os.getuid(), os.getgid()
    try:
        # and a network of its own, with nothing in it: a Dask scheduler takes any client that reaches it; and
        # System V IPC of its own: another process's shared memory segment is found by its key alone
        if libc.unshare(CLONE_NEWUSER | CLONE_NEWPID | CLONE_NEWNS | CLONE_NEWNET | CLONE_NEWIPC) != 0:
            return False
        _map_ids(*ids)
        if libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None) != 0:  # nothing of this propagates back
            return False
        holes = _holes()
        # The devices first (their handles are taken before /dev is replaced): a read-only mount still
        # lets a device or a FIFO be written, the user's terminal (/dev/pts) and, as root, a disk's sectors.
        if not _private_dev(libc):
            return False
        # The whole tree read-only and without devices: what the parent reads later is its to trust. The
        # mounts inside the temporary directories too, for what a sealed path brings back with it (MS_REC).
        for path in _mount_points():
            if not _within(path, "/dev") and os.path.lexists(path) and not _remount(libc, path, read_only=True):
                return False
        for path in KERNEL_KNOBS:
            if os.path.exists(path) and not (libc.mount(os.fsencode(path), os.fsencode(path), None, MS_BIND, None) == 0
                                             and _remount(libc, path, read_only=True)):
                return False
        # Handles on what comes back, taken in this namespace (a bind's source must be one of its mounts)
        # before the private directories hide it.
        back = [p for p in sealed if any(_within(p, h) for h in holes)]
        steps = [(p, "tmpfs") for p in holes if p not in sealed] + [(p, "ro") for p in back]
        if cache is not None:
            steps.append((os.path.realpath(cache), "rw"))
        handles = {p: os.open(p, os.O_PATH | os.O_CLOEXEC) for p, how in steps if how != "tmpfs"}
        order = {"tmpfs": 0, "ro": 1, "rw": 2}
        for path, how in sorted(steps, key=lambda s: (s[0].count(os.sep), order[s[1]])):
            target = os.fsencode(path)
            if how == "tmpfs":
                os.makedirs(path, exist_ok=True)  # a temporary directory within another, now empty
                if libc.mount(b"tmpfs", target, b"tmpfs", 0, b"mode=1777") != 0:
                    return False
                continue
            _mount_point(path, os.path.isdir(f"/proc/self/fd/{handles[path]}"))
            if libc.mount(os.fsencode(f"/proc/self/fd/{handles[path]}"), target, None, MS_BIND | MS_REC, None) != 0:
                return False
            if not _remount(libc, path, read_only=how == "ro"):  # a bind keeps its source's flags: "/" is read-only
                return False
        for fd in handles.values():
            os.close(fd)
    except (OSError, AttributeError):
        return False
    return True


def _mount_point(path: str, directory: bool) -> None:
    """``path`` made, where a private directory hid it, to mount a directory (or a file) on."""
    if os.path.lexists(path):
        return
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if directory:
        os.mkdir(path)
    else:
        os.close(os.open(path, os.O_CREAT | os.O_WRONLY, 0o600))


def _map_ids(uid: int, gid: int) -> None:
    """In a user namespace just entered: the uid and gid its caller had before (inside, unmapped, it reads
    as the overflow id) mapped to themselves, so files look as they did (setgroups denied, as the kernel
    asks of an unprivileged map)."""
    for name, text in (("setgroups", "deny"), ("uid_map", f"{uid} {uid} 1"), ("gid_map", f"{gid} {gid} 1")):
        with open(f"/proc/self/{name}", "w") as f:
            f.write(text)


#: Mounts the relay leaves as they are: procfs (the user code's process writes its /proc/self/uid_map there,
#: then makes it read-only, ``_lock``; its /proc/sys is made read-only before, ``KERNEL_KNOBS``), and filesystems with nothing in them
#: a process of this user may write (nsfs, binfmt_misc: real root's alone; autofs, which mounts on access).
#: Every other, sysfs, cgroup and devtmpfs included, is read-only to the child: a user who is root would
#: otherwise set the kernel's knobs (core_pattern names a program the kernel runs as root) and cgroup limits.
PSEUDO = {"proc", "nsfs", "binfmt_misc", "autofs"}
#: In procfs, what sets the kernel's state rather than a process's: read-only to the child.
KERNEL_KNOBS = ("/proc/sys", "/proc/sysrq-trigger")


def _holes() -> list[str]:
    """Where a controller may write: the temporary directories (its own numba cache among them)."""
    import tempfile

    paths = {tempfile.gettempdir(), "/tmp", "/var/tmp"}
    return sorted({os.path.realpath(p) for p in paths if os.path.isdir(p)})


def controllers_cache(identity: str | None = None) -> str:
    """The numba cache of a user's compiled step: in the temporary directory, the user's own, one for
    each ``identity`` (a digest of the controller's files), so a controller writes only where its own
    later runs read; never loaded by mjtrack's process."""
    import tempfile

    path = os.path.join(tempfile.gettempdir(), f"mjtrack-controllers-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.lstat(path)
        if not (st.st_uid == os.getuid() and not os.path.islink(path)):
            path = tempfile.mkdtemp(prefix="mjtrack-controllers-")  # someone else's, or a link: this run's own
    except OSError:
        path = tempfile.mkdtemp(prefix="mjtrack-controllers-")
    if identity is None:
        return path
    path = os.path.join(path, identity)
    os.makedirs(path, mode=0o700, exist_ok=True)
    return path


def identity(isolated: "Isolated") -> str:
    """A digest of a controller's target and the content of its files: the name of its numba cache."""
    import hashlib

    from ..support import digest

    text = json.dumps([isolated.target, sorted(digest.hashes(isolated.files).items())])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _mount_points() -> list[str]:
    """This mount namespace's mount points but ``PSEUDO``'s, shallowest first."""
    out = []
    with open("/proc/self/mountinfo", "rb") as f:
        for line in f:
            fields = line.split()
            fstype = fields[fields.index(b"-") + 1]
            if os.fsdecode(fstype) not in PSEUDO:
                out.append(mountinfo_path(fields[4]))
    return sorted(set(out), key=lambda p: p.count(os.sep))


def mountinfo_path(field: bytes) -> str:
    """A path as /proc/self/mountinfo writes it: its bytes as they are, but a space, a tab, a newline and a
    backslash as three octal digits (the kernel's ``mangle``). Decoded as bytes, then by the file system's
    encoding: a name in UTF-8 (a USB stick's "Données") is not a Latin-1 escape."""
    return os.fsdecode(re.sub(rb"\\([0-7]{3})", lambda m: bytes([int(m.group(1), 8)]), field))


def _remount(libc, path: str, read_only: bool) -> bool:
    """``path``'s mount remounted read-only or writable, and without devices, keeping the flags a user
    namespace may not drop."""
    kept = sum(ms for st, ms in _KEPT if os.statvfs(path).f_flag & st)
    flags = MS_REMOUNT | MS_BIND | MS_NODEV | (MS_RDONLY if read_only else 0) | kept
    return libc.mount(None, os.fsencode(path), None, flags, None) == 0


#: The devices a child's /dev holds (its stdin is /dev/null; numpy and Python read the random ones): each
#: bound from the original, read or written as it is. No terminal, no disk, no /dev/shm of another's.
DEVICES = ("null", "zero", "full", "random", "urandom")


def _private_dev(libc) -> bool:
    """/dev replaced by an empty tmpfs holding ``DEVICES``, the links to /proc/self/fd a program expects,
    and a private /dev/shm; then read-only. True where there is no /dev to replace."""
    import stat

    if not os.path.isdir("/dev"):
        return True
    handles = {}
    for name in DEVICES:
        try:
            fd = os.open(f"/dev/{name}", os.O_PATH | os.O_CLOEXEC | os.O_NOFOLLOW)
        except OSError:
            continue
        if stat.S_ISCHR(os.fstat(fd).st_mode):
            handles[name] = fd
        else:
            os.close(fd)
    try:
        if libc.mount(b"tmpfs", b"/dev", b"tmpfs", MS_NOSUID | MS_NOEXEC, b"mode=755") != 0:
            return False
        for name, fd in handles.items():
            os.close(os.open(f"/dev/{name}", os.O_CREAT | os.O_WRONLY, 0o666))
            if libc.mount(os.fsencode(f"/proc/self/fd/{fd}"), os.fsencode(f"/dev/{name}"), None, MS_BIND, None) != 0:
                return False
        for i, name in enumerate(("stdin", "stdout", "stderr")):
            os.symlink(f"/proc/self/fd/{i}", f"/dev/{name}")
        os.symlink("/proc/self/fd", "/dev/fd")
        os.mkdir("/dev/shm")
        if libc.mount(b"tmpfs", b"/dev/shm", b"tmpfs", MS_NOSUID | MS_NODEV, b"mode=1777") != 0:
            return False
        return libc.mount(None, b"/dev", None, MS_REMOUNT | MS_NOSUID | MS_NOEXEC | MS_RDONLY, b"mode=755") == 0
    finally:
        for fd in handles.values():
            os.close(fd)


def _lock(cache: str | None) -> bool:
    """In the grandchild that runs the user's code: a further user and mount namespace, below the ones its
    relay made, so that every mount it inherits is locked (the kernel's rule for a less privileged
    namespace): as root of its own namespace it could otherwise unmount or remount the read-only ones.
    Its working directory is entered again, through the new mounts, and its numba cache is ``cache`` (or,
    for a child that compiles nothing of its own to keep, one in its private temporary directory)."""
    import ctypes

    ids = os.getuid(), os.getgid()
    libc = ctypes.CDLL(None, use_errno=True)
    try:
        if libc.unshare(CLONE_NEWUSER | CLONE_NEWNS) != 0:
            return False
        _map_ids(*ids)
        # procfs read-only, its last write (the map above) done: as root, /proc/irq and the like set the
        # machine's state. This namespace is the user code's own, so the filter below denies every mount call.
        if not _remount(libc, "/proc", read_only=True):
            return False
        try:
            os.chdir(os.getcwd())
        except OSError:
            os.chdir("/")
    except (OSError, AttributeError):
        return False
    try:
        _own_numba_cache(cache or controllers_cache())
    except OSError:  # a temporary directory read-only to it (a working directory of /tmp), without one made yet
        return False
    return _no_unix_sockets()


#: (AUDIT_ARCH, socket's, socketpair's syscall numbers, and those denied whatever their arguments) of the machines
#: ``_no_unix_sockets`` knows: io_uring_setup, and the mount calls (mount, umount2, pivot_root, and the new
#: mount API's open_tree, move_mount, fsopen, fsconfig, fsmount, fspick, mount_setattr).
_NEW_MOUNT_API = (428, 429, 430, 431, 432, 433, 442)
_SYSCALLS = {"x86_64": (0xC000003E, 41, 53, (425, 165, 166, 155, *_NEW_MOUNT_API)),
             "aarch64": (0xC00000B7, 198, 199, (425, 40, 39, 41, *_NEW_MOUNT_API))}


def _no_unix_sockets() -> bool:
    """A seccomp filter on this process and what it forks: ``socket(AF_UNIX, ...)`` and ``socketpair(AF_UNIX,
    ...)`` fail (EACCES), and so do io_uring, which would make one past the filter, every mount call (the user's
    code is root of its own namespace, where it could remount /proc writable again), and every call under
    another architecture's numbers (i386's, x32's). A path's socket is reached through the file tree
    whatever mount it is on, read-only or not, and whatever network namespace: the user's D-Bus, ssh-agent,
    a Docker daemon's. True once it is in place; where the machine is not one it knows, True without it
    (the limit docs/controllers.md states)."""
    import ctypes
    import platform

    arch = _SYSCALLS.get(platform.machine())
    if arch is None:
        return True
    audit, nr_socket, nr_pair, denied = arch
    ld, jeq, jge, ret = 0x20, 0x15, 0x35, 0x06
    allow, deny = 0x7FFF0000, 0x00050000 | 13  # SECCOMP_RET_ALLOW, SECCOMP_RET_ERRNO | EACCES
    # (code, k, where it jumps if true, if false): a label, or None for the next instruction
    program = [
        (ld, 4, None, None),  # the architecture
        (jeq, audit, None, "deny"),  # another (i386's int 0x80 from a 64-bit process): denied, every call
        (ld, 0, None, None),  # the syscall's number
        (jge, 0x40000000, "deny", None),  # x32's numbers: denied
        *((jeq, nr, "deny", None) for nr in denied),
        (jeq, nr_socket, "domain", None),
        (jeq, nr_pair, "domain", "allow"),  # a socketpair's socket can sendto() a datagram socket's path
        ("domain", 16, None, None),  # the first argument, the domain (its low 32 bits)
        (jeq, 1, "deny", "allow"),  # AF_UNIX
        ("allow", allow, None, None),
        ("deny", deny, None, None),
    ]
    at = {code: i for i, (code, *_) in enumerate(program) if isinstance(code, str)}
    opcode = {"domain": ld, "allow": ret, "deny": ret}
    # each jump counts the instructions it skips
    program = [(opcode.get(code, code), 0 if t is None else at[t] - i - 1, 0 if f is None else at[f] - i - 1, k)
               for i, (code, k, t, f) in enumerate(program)]

    class Filter(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte), ("k", ctypes.c_uint)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Filter))]

    filters = (Filter * len(program))(*(Filter(*f) for f in program))
    prog = Program(len(program), filters)
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong]
    PR_SET_NO_NEW_PRIVS, PR_SET_SECCOMP, SECCOMP_MODE_FILTER = 38, 22, 2
    if libc.prctl(PR_SET_NO_NEW_PRIVS, 1, None, 0, 0) != 0:
        return False
    return libc.prctl(PR_SET_SECCOMP, SECCOMP_MODE_FILTER, ctypes.cast(ctypes.pointer(prog), ctypes.c_void_p), 0, 0) == 0


def _own_numba_cache(mine: str) -> None:
    """A writable numba cache for the user's compiled step, beside mjtrack's (which the child sees
    read-only, and the parent alone loads from)."""
    os.environ["NUMBA_CACHE_DIR"] = mine
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.CACHE_DIR = mine


def _relay(cache: str | None, boxed: bool) -> None:
    """In the child (in its namespaces, if ``boxed``): fork the grandchild that runs the user's code (return
    there), then wait for it, end what it left behind, and end as it ended, so the parent's report of an
    exit code or a signal is the user's code's.

    In namespaces the grandchild is the PID namespace's first process, whose end takes every process in it
    along. Elsewhere this process is a subreaper: what the user's code orphans is adopted here, and killed
    here. A controller can then still kill this process first (it may signal any process of its user's),
    and what it orphaned would outlive the run: the limit ``"isolation": "process"`` states.
    """
    if not boxed:
        _prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    relay = os.getpid()
    pid = os.fork()
    if pid == 0:
        die_with(None if boxed else relay)
        if boxed and os.getppid() != 0:  # 0: its parent is outside its namespace, as it should be; else it died
            os._exit(0)
        os.setsid()  # a group of its own: kill(0, ...) reaches nothing of mjtrack's
        # Every module the user's code imports from here on is compiled from its source, the file mjtrack hashed:
        # a planted .pyc (an unchecked hash, or a timestamp copied from the source) would run instead.
        sys.pycache_prefix, sys.dont_write_bytecode = NO_PYCACHE, True
        if boxed and not _lock(cache):
            os._exit(SANDBOX_FAILED)
        if not boxed:
            if cache is not None:
                _own_numba_cache(cache)
            if not _drop_capabilities():
                os._exit(SANDBOX_FAILED)
        return
    # The parent ends a run with SIGTERM here: the grandchild is killed, then what it left behind.
    signal.signal(signal.SIGTERM, lambda signum, frame: os.kill(pid, signal.SIGKILL))
    code = _reap(pid)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _reap_strays()
    _flush()
    if code < 0:
        if -code not in (signal.SIGKILL, signal.SIGSTOP):  # those two take no handler, and need none
            signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    os._exit(code & 0xFF)


class _Watch:
    """The parent's end of a child: its frames, read until a deadline or until the child is gone.

    The child is watched by a pidfd as well as its pipe: a grandchild that inherited the pipe's other
    end would otherwise keep it open, and the parent waiting, after the child itself had died.
    """

    def __init__(self, pid: int, reader: int, writer: int, output: int):
        self.pid, self.reader, self.writer, self.output = pid, reader, writer, output
        self.said, self.shown = b"", 0
        os.set_blocking(output, False)
        os.set_blocking(writer, False)  # a full pipe never blocks the parent (``send``)
        try:
            self.pidfd = os.pidfd_open(pid)
        except (AttributeError, OSError):
            self.pidfd = None
        self.poll = select.poll()
        for fd in (reader, self.pidfd, output):
            if fd is not None:
                self.poll.register(fd, select.POLLIN)

    def frame(self, deadline: float | None) -> tuple[bytes, bytes] | None:
        """(tag, payload); (b"", b"") if the child ended first, (b"x", text) for a frame over the limit;
        None past ``deadline``."""
        with _signals.immediate():
            header = self._read(5, deadline)
            if header is None:
                return None
            if len(header) < 5:
                return b"", b""
            size = int.from_bytes(header[1:], "little")
            if size > ANSWER_LIMIT:
                return b"x", f"an answer over {ANSWER_LIMIT} bytes".encode()
            payload = self._read(size, deadline) if size else b""
            if payload is None:
                return None
            return (header[:1], payload) if len(payload) == size else (b"", b"")

    def _read(self, n: int, deadline: float | None) -> bytes | None:
        data = b""
        while len(data) < n:
            ready = wait_ready(self.poll, deadline)
            if not ready or (deadline is not None and time.perf_counter() > deadline):  # a flood keeps it ready
                return None
            if self.output in ready:
                self.relay()
                if self.reader not in ready and self.pidfd not in ready:
                    continue
            if self.reader not in ready and not select.select([self.reader], [], [], 0)[0]:
                break  # the child is gone and said nothing more
            chunk = os.read(self.reader, n - len(data))
            if not chunk:
                break
            data += chunk
        return data

    def relay(self, final: bool = False) -> None:
        """What the child printed, each whole line (and, ``final``, the rest) on mjtrack's stderr, as
        ``controller: `` and the line made printable (``protocol.printable``), at most ``SAID_LIMIT``
        characters of it."""
        from .protocol import printable

        for _ in range(64 if final else 4):  # a flood is drained a little at a time, between deadline checks
            if self.output is None:
                break
            try:
                chunk = os.read(self.output, 1 << 16)
            except BlockingIOError:
                break
            except OSError:
                chunk = b""
            if not chunk:  # it closed: nothing more will come
                self.poll.unregister(self.output)
                os.close(self.output)
                self.output, final = None, True
                break
            self.said += chunk
        lines = self.said.split(b"\n")
        self.said = b"" if final else lines.pop()
        if len(self.said) > 4 * SAID_LIMIT:  # a line without an end: shown in parts
            lines.append(self.said)
            self.said = b""
        text = (printable(line.decode("utf-8", "backslashreplace"))[:SAID_LIMIT] for line in lines)
        out = "".join(f"controller: {t}\n" for t in text if t)
        if self.shown >= SHOWN_LIMIT:  # a flood: the rest is drained, and not shown
            out = ""
        elif self.shown + len(out) > SHOWN_LIMIT:
            out, self.shown = "controller: (what it prints from here on is not shown)\n", SHOWN_LIMIT
        else:
            self.shown += len(out)
        if out:
            try:
                sys.stderr.write(out)
                sys.stderr.flush()
            except (OSError, ValueError, AttributeError):  # a closed stderr: nobody to tell
                pass

    def send(self, byte: bytes, deadline: float | None = None) -> bool:
        """A request byte to the child; False past ``deadline``. A child that stops reading its requests can
        fill the pipe (its frames written ahead, unread): the write then waits as a frame does, until the
        pipe drains, the child ends or the deadline passes, and a signal ends the wait."""
        with _signals.immediate():
            while True:
                try:
                    os.write(self.writer, byte)
                    return True
                except BlockingIOError:
                    pass
                except OSError:  # it is gone: the next frame says how
                    return True
                wait = None if deadline is None else deadline - time.perf_counter()
                if wait is not None and wait <= 0:
                    return False
                ended, _, _ = select.select([self.pidfd] if self.pidfd is not None else [], [self.writer], [], wait)
                if ended:
                    return True

    def close(self) -> int | None:
        """End the child (what it had to say is read): its relay ends the user's code and what that left
        behind (``_relay``), or is killed past ``RELAY_S``. Its exit code, None if it was closed before."""
        if self.pid is None:
            return None
        pid, self.pid = self.pid, None
        code = None
        if self.pidfd is not None:
            try:
                os.kill(pid, signal.SIGTERM)
                if select.select([self.pidfd], [], [], RELAY_S)[0]:
                    code = _reap(pid)
            except ProcessLookupError:
                pass
        if code is None:
            code = _kill(pid)
        self.relay(final=True)
        for fd in (self.reader, self.writer, self.pidfd, self.output):
            if fd is not None:
                os.close(fd)
        release_parent()
        return code


def encoded(obj) -> bytes:
    try:
        return json.dumps(obj, allow_nan=True).encode()[:ANSWER_LIMIT]
    except (TypeError, ValueError) as exc:
        return json.dumps({"failed": f"an answer that is not JSON ({exc})"}).encode()


def decoded(tag: bytes, payload: bytes, name: str) -> dict:
    """A frame's JSON as its tag allows: a ready frame's ``{"value": {}}`` (whatever the child says of
    itself is not taken), an error's ``{"failed": text}`` or ``{"config": [key, message]}`` with a key
    under ``controller.``, each text one printable line. Anything else is an error naming ``name``."""
    from .protocol import printable

    try:
        answer = json.loads(payload)
    except (ValueError, RecursionError):
        answer = None
    if isinstance(answer, dict) and len(answer) == 1:
        if tag == b"r" and isinstance(answer.get("value"), dict):
            return {"value": {}}
        if tag == b"e" and isinstance(answer.get("failed"), str):
            return {"failed": printable(answer["failed"])[:2000]}
        if tag == b"e" and (config := _error(answer.get("config"))):
            return config
    return {"failed": f"the controller {name}'s process answered what is not a frame of mjtrack's"}


def _reap(pid: int) -> int:
    """The child's exit code, multiprocessing's way (negative: the signal that ended it)."""
    try:
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    except ChildProcessError:  # reaped elsewhere
        return -signal.SIGKILL


def _kill(pid: int) -> int:
    """Kill and reap the child ``pid``; its exit code."""
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    return _reap(pid)


def _enter_child(parent: int, keep: tuple[int, ...], output: int) -> None:
    """What a forked child does before the user's code runs: it dies with ``parent``, leaves the
    terminal's signals to it, names no crash in a traceback (the parent tells it in one line), writes
    its stdout and stderr into ``output`` (a pipe the parent relays, line by line and printable: a
    controller's own print could otherwise pass for mjtrack's result line, or pwrite over what a file
    of mjtrack's output already holds), reads nothing from stdin, and closes every descriptor it
    inherited but those and ``keep``: a campaign worker's socket to its scheduler, a store's file or a
    lock are mjtrack's, and a controller that wrote there would forge what the parent reports."""
    import faulthandler

    die_with(parent)
    faulthandler.disable()
    for s in _signals.SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(output, 1)
    os.dup2(output, 2)
    for fd in (null, output):
        os.close(fd)
    sys.stdout = open(1, "w", buffering=1, encoding="utf-8", errors="backslashreplace", closefd=False)
    sys.stderr = open(2, "w", buffering=1, encoding="utf-8", errors="backslashreplace", closefd=False)
    try:
        fds = sorted(int(f) for f in os.listdir("/proc/self/fd"))
    except OSError:
        fds = list(range(3, 1024))
    for fd in fds:
        if fd > 2 and fd not in keep:
            try:
                os.close(fd)
            except OSError:
                pass


#: prctl(2) options (linux/prctl.h).
PR_GET_DUMPABLE, PR_SET_DUMPABLE, PR_SET_CHILD_SUBREAPER = 3, 4, 36
_guards = {"depth": 0, "dumpable": None}


def _prctl(*args) -> int:
    if not sys.platform.startswith("linux"):
        return -1
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl(*(ctypes.c_ulong(a) for a in args))
    except (OSError, AttributeError):
        return -1


#: prctl's options for the capability bounding set and the ambient set (linux/prctl.h).
PR_CAPBSET_DROP, PR_CAP_AMBIENT, PR_CAP_AMBIENT_CLEAR_ALL = 24, 47, 4


def _drop_capabilities() -> bool:
    """Without namespaces, the user's code holds no capability (nor can it gain one by exec): run by root, it
    would otherwise write any process's memory, non-dumpable or not (CAP_SYS_PTRACE), mjtrack's included.
    True once all are gone; True at once where the process has none."""
    import ctypes

    class Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class Data(ctypes.Structure):
        _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32), ("inheritable", ctypes.c_uint32)]

    libc = ctypes.CDLL(None, use_errno=True)
    header, data = Header(0x20080522, 0), (Data * 2)()  # _LINUX_CAPABILITY_VERSION_3: two 32-bit words
    if libc.capget(ctypes.byref(header), data) != 0:
        return False
    if not any(d.effective or d.permitted or d.inheritable for d in data):
        return True
    for cap in range(64):  # the bounding set first (it needs CAP_SETPCAP); past the last one, EINVAL
        if _prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 and cap < 32:
            return False
    _prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_CLEAR_ALL, 0, 0, 0)
    return libc.capset(ctypes.byref(header), (Data * 2)()) == 0


def guard_parent() -> None:
    """Before a child runs a user's code: this process is not dumpable (a process of the same user can
    no longer ptrace it or write its /proc/PID/mem, so a controller cannot rewrite the parent's
    arrays)."""
    if _guards["depth"] == 0:
        from ..support import digest

        digest.git()  # asked once per process, and here before any user's code could write git's config
        _guards["dumpable"] = _prctl(PR_GET_DUMPABLE, 0, 0, 0, 0)
        _prctl(PR_SET_DUMPABLE, 0, 0, 0, 0)
    _guards["depth"] += 1


def release_parent() -> None:
    _guards["depth"] = max(0, _guards["depth"] - 1)
    if _guards["depth"] == 0 and _guards["dumpable"] == 1:
        _prctl(PR_SET_DUMPABLE, 1, 0, 0, 0)


def _children_of_self() -> set[int]:
    """The pids of this process's children, from /proc (empty where there is none)."""
    out = set()
    try:
        for task in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{task}/children") as f:
                out |= {int(p) for p in f.read().split()}
    except OSError:
        pass
    return out


def _reap_strays(rounds: int = 1000) -> None:
    """In a relay (``_relay``), once the user's code has ended: kill and reap every child of this process,
    what that code forked and orphaned, adopted here. Until none is left: a stray may fork again before
    its kill lands."""
    for _ in range(rounds):
        strays = _children_of_self()
        if not strays:
            return
        for pid in strays:
            _kill(pid)
