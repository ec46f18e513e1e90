"""A user's controller runs in a child process, so that its crash ends the run, not mjtrack.

``controller.type = "python"`` runs code mjtrack did not write. In the runner's own process a
segfault in an extension, ``os._exit``, or a C call that masks every signal and never returns
would take the run down with no message, or hold it past any limit. So a run whose controller is
``Isolated`` goes on in a child forked for it (``run_isolated``): the whole run, not each call,
because on these machines a pipe's round trip costs 0.2 to 0.6 ms, more than a control step.
The child writes its log into memory it shares with the parent as it goes; if it dies, the run
ends with status ``error`` and a line naming how, and keeps its log up to the last row written.
A signal to the parent, or a wall-time limit the child overruns, kills the child.

The child is forked, so it inherits the setup, the plant and the compiled code as they are;
nothing is pickled but its Result. It ignores the terminal's signals (the parent decides what
they mean) and is killed by the kernel if the parent dies (PR_SET_PDEATHSIG).
``controller.isolation = "none"`` runs a trusted controller in mjtrack's own process.
"""

from __future__ import annotations

import dataclasses
import mmap
import os
import signal
import sys
import time

import numpy as np

from .. import _signals
from .._children import describe_exit, die_with
from ..errors import ControllerFailure

#: Values of ``controller.isolation``: the default, and the opt-out for a trusted controller.
ISOLATION = ("process", "none")

#: Seconds past a run's wall-time limit before its child is killed: the child stops itself at the
#: limit between segments, with its last row, and that is the better end.
GRACE_S = 2.0


class Isolated:
    """``controller`` (a user's, built and checked), marked to run in a child process.

    Its ``reset`` and ``compute`` are the controller's own: ``mjtrack.runner.run`` sees the mark and
    hands the run to ``run_isolated``, which calls them in the child.
    """

    def __init__(self, controller):
        self.inner = controller
        self.name = type(controller).__name__

    def __getattr__(self, attr):  # check() and any attribute a user reads
        if attr == "inner":
            raise AttributeError(attr)
        return getattr(self.inner, attr)

    def reset(self) -> None:
        self.inner.reset()

    def compute(self, t, p, R, v, w, ref, model):
        return self.inner.compute(t, p, R, v, w, ref, model)


def _shared(shape, dtype) -> np.ndarray:
    """A zeroed array in anonymous shared memory: a child forked after this writes where the parent reads."""
    n = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return np.frombuffer(mmap.mmap(-1, max(n, 1)), dtype=dtype, count=int(np.prod(shape))).reshape(shape)


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):  # what the child printed, before os._exit drops it
        try:
            stream.flush()
        except BaseException:
            pass


def run_isolated(run, partial, shapes: dict, setup, plant, progress, frame_every, deadline):
    """``run(setup, ...)`` with ``setup.controller``'s own controller, in a forked child; its Result.

    ``shapes`` are the arrays the run writes as it goes (``runner.buffer_shapes``), made here in
    shared memory; ``partial(setup, buffers, status, message, wall, frame_every)`` makes the Result
    of a child that died from them (``runner.partial_result``). Raises what the child's run raised
    (a ConfigError from the controller's ``reset``, say); a signal to the parent kills the child
    and is raised here.
    """
    from multiprocessing import Pipe
    from multiprocessing.connection import wait

    buffers = {name: _shared(shape, dtype) for name, (shape, dtype) in shapes.items()}
    inner = dataclasses.replace(setup, controller=setup.controller.inner)
    name = setup.controller.name
    reader, writer = Pipe(duplex=False)
    parent = os.getpid()
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # the child: run, answer, leave without running the parent's exit handlers
        try:
            reader.close()
            import faulthandler

            die_with(parent)
            faulthandler.disable()  # the parent names a crash in one line; a traceback dump would break it
            for s in _signals.SIGNALS:
                signal.signal(s, signal.SIG_IGN)
            try:
                answer = ("ok", run(inner, plant, progress, frame_every, deadline, buffers=buffers))
            except BaseException as exc:
                answer = ("raised", exc)
            try:
                writer.send(answer)
            except BaseException as exc:  # an exception that does not pickle
                writer.send(("raised", ControllerFailure(f"the controller {name}'s run raised "
                                                         f"{type(answer[1]).__name__} ({type(exc).__name__})")))
        finally:
            _flush()
            os._exit(0)
    writer.close()
    try:
        with _signals.immediate():
            limit = None if deadline is None else max(0.0, deadline + GRACE_S - time.perf_counter())
            ready = wait([reader], limit)
            answer = reader.recv() if ready else None
    except EOFError:
        answer = ()
    except BaseException:
        _kill(pid)
        raise
    finally:
        reader.close()
    if answer:
        _reap(pid)
        if answer[0] == "ok":
            return answer[1]
        raise answer[1]
    from ..loop import K

    t = int(buffers["si"][K]) * setup.timestep  # the steps taken
    if answer is None:  # it overran its limit and did not stop itself
        _kill(pid)
        return partial(setup, buffers, "timeout", f"wall-time limit reached at t = {t:.3f} s (the controller "
                              f"{name} did not return; its process was killed)", time.perf_counter() - t0, frame_every)
    code = _reap(pid)
    return partial(setup, buffers, "error", f"the controller {name}'s process ended at t = {t:.3f} s "
                          f"({describe_exit(code)})", time.perf_counter() - t0, frame_every)


def _reap(pid: int) -> int:
    """The child's exit code, multiprocessing's way (negative: the signal that ended it)."""
    try:
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    except ChildProcessError:  # reaped elsewhere
        return -signal.SIGKILL


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    _reap(pid)
