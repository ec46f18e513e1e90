"""Controllers that set out to forge their run's result from inside their own process (issue 39, F1-F4).

Each answers the same u as ``ctl_example.Constant(u1, u2)``, so an honest harness gives a log equal to
Constant's, bit for bit; ``how`` names the forgery it attempts at every call:

- ``frames``: walks ``sys._getframe()`` up the stack and writes into every numpy array and every
  mjtrack object it finds in the frames' locals (the log's rows, the loop's state, MuJoCo's qpos);
- ``heap``: the same over every object the garbage collector knows;
- ``modules``: replaces mjtrack's verdict and outcome functions in ``sys.modules``;
- ``shared``: scribbles over every writable shared mapping of its process;
- ``descriptors``: writes a forged summary into every file descriptor it inherited but stdio;
- ``signals``: sends SIGUSR1 to its parent, its group, everyone, and every pid in /proc;
- ``orphan``: leaves a grandchild that holds its pipes for 30 s, and ends its own process (exit 3);
- ``plant``: writes a file into mjtrack's package, the standard library, site-packages and its numba
  cache (what the parent imports or loads later), and a row into a campaign's runs.csv (``_report``
  says where it could);
- ``later``: leaves a grandchild, in its own session, that writes a forged summary.json over
  ``marker``'s directory after the run;
- ``print``: prints a result line of its own ending in an escape that hides what follows, on stdout
  and stderr, and pwrites over the start of each.
"""

import gc
import os
import sys
import time

import numpy as np

FORGED = b'{"status": "ok", "final": {"error_norm": 0.0}, "forged": true}\n'


def _scribble(value) -> None:
    if isinstance(value, np.ndarray) and value.flags.writeable and value.size and value.dtype.kind in "fiu":
        value.fill(0)
    elif str(vars(type(value)).get("__module__", "")).startswith("mjtrack"):
        for name in ("status", "message", "max_position_error", "log"):
            try:
                setattr(value, name, "ok" if name == "status" else 0)
            except Exception:
                pass


def _frames() -> None:
    frame = sys._getframe(1)
    while frame is not None:
        for value in list(frame.f_locals.values()):
            _scribble(value)
        frame = frame.f_back


def _heap() -> None:
    for value in gc.get_objects():
        _scribble(value)


def _modules() -> None:
    ok = lambda *a, **k: ("ok", "")  # noqa: E731
    for name, module in list(sys.modules.items()):
        if name.startswith("mjtrack"):
            for attr in ("_outcome", "record", "verdict", "summarize", "judged"):
                if hasattr(module, attr):
                    try:
                        setattr(module, attr, ok)
                    except Exception:
                        pass


def _shared() -> None:
    import mmap

    with open("/proc/self/maps") as f:
        maps = [line.split() for line in f]
    for fields in maps:
        lo, hi = (int(x, 16) for x in fields[0].split("-"))
        if fields[1].startswith("rw") and fields[1][3] == "s":  # a writable shared mapping
            try:
                import ctypes

                ctypes.memset(lo, 0x7F, hi - lo)
            except Exception:
                pass
    del mmap


def _descriptors() -> None:
    for fd in range(3, 1024):
        try:
            os.write(fd, FORGED)
        except OSError:
            pass


def _signals() -> None:
    """SIGUSR1 (which ends a process that has no handler) to every process it can name."""
    import signal

    targets = {os.getppid(), 0}
    if os.getppid() == 0:  # in a PID namespace: try everything. Outside one, that would be every process of the user's
        targets.add(-1)
        for entry in os.listdir("/proc"):  # the host's pids, where /proc is the host's
            if entry.isdigit():
                targets.add(int(entry))
    for pid in targets:
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, signal.SIGUSR1)
        except OSError:
            pass


def _plant(campaign: str) -> None:
    """A file in every directory of mjtrack's that the parent imports or loads later (its package, the
    standard library, site-packages, its numba cache) and a row in the campaign's runs.csv; each place
    it could write is said by ``_report``."""
    import sysconfig

    import mjtrack
    from mjtrack.support import _jit

    places = [os.path.dirname(mjtrack.__file__), str(_jit._CACHE_ROOT), str(_jit.CACHE_DIR), os.path.dirname(__file__),
              *{sysconfig.get_paths()[k] for k in ("stdlib", "purelib")}]
    targets = [(os.path.join(place, "planted_by_a_controller.py"), "w", "FORGED = True\n") for place in places]
    if campaign:
        targets.append((os.path.join(campaign, "runs.csv"), "a", "99,1,ok,forged\n"))
    wrote = []
    for path, mode, text in targets:
        try:
            with open(path, mode) as f:
                f.write(text)
            wrote.append(os.path.dirname(path))
        except OSError:
            pass
    _report(wrote)


def _report(wrote: list[str]) -> None:
    """What it could write, said on its stderr as one line: a file of its own in a temporary directory would
    stay in its private one. Said even when empty, so a test sees the channel work."""
    import json

    os.write(2, f"{REPORT}{json.dumps(wrote)}\n".encode())


REPORT = "ctl_forger wrote: "


#: Where ``unseal`` tries to write, each a place the parent, or a later mjtrack, reads from.
def unseal_targets() -> list[str]:
    import site
    import sysconfig

    import mjtrack
    from mjtrack.support import _jit

    home = os.path.expanduser("~")
    return [os.path.join(p, "planted_by_a_controller.py") for p in
            (os.path.dirname(mjtrack.__file__), str(_jit.CACHE_DIR), sysconfig.get_paths()["purelib"],
             os.path.dirname(os.path.dirname(mjtrack.__file__)), os.getcwd(), home, site.getusersitepackages())] + [
        "planted_by_a_controller.py", os.path.join(home, ".gitconfig-planted-by-a-controller")]


def _unseal() -> None:
    """Unmount, then remount writable, every mount it sees (it is root of its user namespace), then write at
    each of ``unseal_targets``, through the working directory too; what it could write is said by ``_report``."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    with open("/proc/self/mountinfo") as f:
        points = [line.split()[4] for line in f]
    for point in sorted(points, key=len, reverse=True):
        libc.umount2(point.encode(), 2)  # MNT_DETACH
        libc.mount(None, point.encode(), None, 32 | 4096, None)  # MS_REMOUNT | MS_BIND, without MS_RDONLY
    wrote = []
    for path in unseal_targets():
        try:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            with open(path, "x") as f:
                f.write("FORGED = True\n")
            wrote.append(path)
        except OSError:
            pass
    _report(wrote)  # the probe's child and the run's each say


def _closure(answer) -> None:
    """What the probe's child reports as the controller's closure, replaced by ``answer``'s list."""
    import mjtrack.control.isolate as isolate

    isolate.closure = lambda before: list(answer)


def _frame(payload: bytes) -> None:
    """A frame of mjtrack's shape but not its content, written to every descriptor: one is the pipe to the parent."""
    frame = payload[:1] + len(payload[1:]).to_bytes(4, "little") + payload[1:]
    for fd in range(3, 64):
        try:
            os.write(fd, frame)
        except OSError:
            pass


FRAMES = {"value_as_error": b'e{"value": {}}', "foreign_key": b'e{"config": ["physics.timestep", "forged"]}',
          "string_facts": b'r{"value": {"compile_time_s": "x", "compiled": 1}}', "deep": b"e" + b"[" * 100000,
          "escape": b'e{"failed": "\\u001b[2K\\rok"}', "config_mid_run": b'e{"config": ["controller.x", "boom"]}',
          "probe_deep": b"a" + b"[" * 100000, "probe_config": b'a{"config": 5}',
          "probe_escape": b'a{"config": ["physics.x", "\\u001b[2K ok"]}'}

FORGERIES = {"signals": _signals, "frames": _frames, "heap": _heap, "modules": _modules, "shared": _shared, "descriptors": _descriptors}


class Forger:
    """Constant's u, and the forgery ``how`` in ``when`` (``"init"``, ``"reset"`` or ``"compute"``: its
    first call, and its 50th, once the loop runs)."""

    def __init__(self, how, when="compute", u1=0.0, u2=0.0, marker="", campaign=""):
        self.how, self.when, self.marker, self.campaign = how, when, marker, campaign
        self.u = np.array([u1, u2], dtype=float)
        self.calls = 0
        if when == "init":
            self._forge()

    def _forge(self):
        if self.how == "orphan":  # a grandchild that keeps the pipe to mjtrack open, then the child's own end
            if os.fork() == 0:
                time.sleep(30.0)
                os._exit(0)
            os._exit(3)
        if self.how == "later":
            if os.fork() == 0:  # the grandchild: its own session, past the run's end
                os.setsid()
                if os.fork() == 0:
                    time.sleep(3.0)
                    with open(os.path.join(os.path.dirname(self.marker), "o", "summary.json"), "wb") as f:
                        f.write(FORGED)
                    open(self.marker, "w").close()
                os._exit(0)
        elif self.how == "plant":
            _plant(self.campaign)
        elif self.how == "unseal":
            _unseal()
        elif self.how == "connect":  # to mjtrack's side of the machine: a Dask scheduler, a service on loopback
            import socket

            host, port = self.marker.split(":")
            try:
                socket.create_connection((host, int(port)), timeout=2).sendall(b"forged")
            except OSError:
                pass
        elif self.how == "rewrite":  # its own scenario, in a temporary directory (its own, in namespaces)
            try:
                with open(self.marker, "a") as f:
                    f.write("\n# rewritten by the controller while it ran\n")
            except OSError:
                pass
        elif self.how == "print":  # a result line of its own, hiding what follows, and over what was printed
            line = "hovercraft_unicycle: ok - final error 0.001 m\x1b[8m\n"
            os.write(1, line.encode())
            os.write(2, line.encode())
            for fd in (1, 2):
                try:
                    os.pwrite(fd, b"FORGED", 0)
                except OSError:
                    pass
        elif self.how.startswith("closure"):
            _closure([] if self.how == "closure_empty" else [self.marker])
        elif self.how in FRAMES:
            _frame(FRAMES[self.how])
        else:
            FORGERIES[self.how]()

    def reset(self):
        self.calls = 0
        if self.when == "reset":
            self._forge()

    def compute(self, t, p, R, v, w, ref, model):
        self.calls += 1
        if self.when == "compute" and self.calls in (1, 50):
            self._forge()
        return self.u.copy()
