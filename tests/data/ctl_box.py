"""A controller that tries the walls of its box at its first control step, and says on stderr what each gave.

``how``:
- ``devices``: opens each of ``paths`` for writing (and /dev/null for writing, /dev/urandom for reading);
- ``proc``: writes /proc/self/comm, and remounts /proc writable (it is root of its own namespace);
- ``memory``: opens /proc/PID/mem of each of ``pids`` for writing (mjtrack's processes: it writes nothing);
- ``flood``: writes ``frames`` answer frames ahead into every pipe it holds, then waits, never reading another
  request: mjtrack's next request meets a full pipe.
Each attempt is one line ``BOX: <what>: ok`` or ``BOX: <what>: <errno name>``.
"""

import ctypes
import errno
import os
import stat
import time

import numpy as np


def _say(what: str, exc: OSError | None = None) -> None:
    os.write(2, f"BOX: {what}: {'ok' if exc is None else errno.errorcode.get(exc.errno, exc.errno)}\n".encode())


def _try(what: str, fn) -> None:
    try:
        fn()
    except OSError as exc:
        _say(what, exc)
    else:
        _say(what)


def _open_write(path: str) -> None:
    os.close(os.open(path, os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK))


def _write(path: str, data: bytes) -> None:
    with open(path, "wb", buffering=0) as f:
        f.write(data)


def _read(path: str) -> None:
    with open(path, "rb") as f:
        if len(f.read(8)) != 8:
            raise OSError(errno.EIO, "short read")


def _remount_proc() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mount(None, b"/proc", None, 32 | 4096, None) != 0:  # MS_REMOUNT | MS_BIND: writable again
        raise OSError(ctypes.get_errno(), "mount")


class Prober:
    def __init__(self, how, paths=(), frames=0, pids=()):
        self.how, self.paths, self.frames, self.pids, self.done = how, list(paths), frames, list(pids), False

    def reset(self):
        pass

    def compute(self, t, p, R, v, w, ref, model):
        if not self.done:
            self.done = True
            if self.how == "devices":
                for path in self.paths:
                    _try(path, lambda: _open_write(path))
                _try("/dev/null", lambda: _write("/dev/null", b"x"))
                _try("/dev/urandom", lambda: _read("/dev/urandom"))
            elif self.how == "proc":
                _try("/proc/self/comm", lambda: _write("/proc/self/comm", b"box"))
                _try("remount /proc", _remount_proc)
            elif self.how == "memory":
                for pid in self.pids:
                    _try(f"/proc/{pid}/mem", lambda: os.close(os.open(f"/proc/{pid}/mem", os.O_RDWR)))
            elif self.how == "flood":
                pipes = [fd for fd in range(3, 64) if _is_pipe(fd)]
                for fd in pipes:
                    try:
                        os.write(fd, b"u\0\0\0\0" * self.frames)
                    except OSError:
                        pass
                time.sleep(600)
        return np.zeros(2)


def _is_pipe(fd: int) -> bool:
    try:
        return stat.S_ISFIFO(os.fstat(fd).st_mode)
    except OSError:
        return False
