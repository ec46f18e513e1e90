"""A user's controller runs in a child process, from its import on, so that nothing it does reaches mjtrack's.

``controller.type = "python"`` runs code mjtrack did not write. In mjtrack's own process a segfault
in an extension, ``os._exit``, a constructor with side effects, or a C call that masks every signal
and never returns would take the run down with no message, or hold it past any limit. So with
``controller.isolation = "process"`` (the default) mjtrack itself never imports the user's module:

- ``probe`` (when the scenario is built): a forked child imports it, checks the protocol on the
  class, builds it with ``[controller.params]`` and calls its ``check(model)``. The parent learns
  the outcome, whether it offers a compiled ``kernel``, and the files of every module the import
  brought in from outside the standard library and site-packages (what provenance and ``--resume``
  hash: the controller's closure, not its target module alone).
- ``run_isolated`` (each run): a child forked for the whole run, not each call, because a pipe's
  round trip costs 0.2 to 0.6 ms here, more than a control step. It builds the controller afresh
  and runs the loop, writing its log into memory it shares with the parent as it goes.

Nothing crosses back but JSON (never a pickle: unpickling runs code) and the shared arrays, whose
shapes the parent fixed; the parent builds the Result itself. If the child dies, the run ends with
status ``error`` and a line naming how, and keeps its log up to the last row written. A signal to
the parent, or a wall-time limit the child overruns, kills the child. The child ignores the
terminal's signals (the parent decides what they mean) and is killed by the kernel if the parent
dies (PR_SET_PDEATHSIG). ``controller.isolation = "none"`` runs a trusted controller in mjtrack's own
process.

What this closes is a controller's crash, hang or side effect reaching mjtrack, and its writes to
what it is given (copies: the runner's own arrays stay its own). Code that sets out to forge its
child's log by reaching into the interpreter is not closed: the log is written in the child.
"""

from __future__ import annotations

import json
import mmap
import os
import select
import signal
import sys
import sysconfig
import time

import numpy as np

from .. import _signals
from .._children import describe_exit, die_with
from ..errors import ConfigError

#: Values of ``controller.isolation``: the default, and the opt-out for a trusted controller.
ISOLATION = ("process", "none")

#: Seconds past a run's wall-time limit before its child is killed: the child stops itself at the
#: limit between segments, with its last row, and that is the better end.
GRACE_S = 2.0
#: Seconds a controller's import, construction and ``check`` may take in ``probe`` (importing torch
#: takes 5 s here; a constructor that never returns would otherwise hold the command forever).
PROBE_LIMIT_S = 120.0
#: Bytes of JSON a child may answer with: a Result's scalars, a closure of module paths.
ANSWER_LIMIT = 1 << 22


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


def closure(before: set[str]) -> list[str]:
    """The files of the user's modules (outside the standard library, site-packages and mjtrack) that
    were imported since ``before`` (names in ``sys.modules``), with every user module their text imports
    anywhere, a function's body included: a helper imported only once ``compute`` runs decides the
    numbers too, and a build never imports it."""
    roots = {os.path.realpath(p) for key in ("stdlib", "platstdlib", "purelib", "platlib")
             if (p := sysconfig.get_paths().get(key))}
    roots.add(os.path.realpath(os.path.dirname(os.path.dirname(__file__))))

    def users(f) -> str | None:
        if not isinstance(f, str) or not os.path.isfile(f):
            return None
        real = os.path.realpath(f)
        return None if any(real == r or real.startswith(r + os.sep) for r in roots) else real

    todo = [f for name, module in list(sys.modules.items()) if name not in before
            and (f := users(getattr(module, "__file__", None)))]
    out = set()
    while todo:
        f = todo.pop()
        if f not in out:
            out.add(f)
            todo += [g for name in _imports(f) if (g := users(_origin(name)))]
    return sorted(out)


def _imports(path: str) -> set[str]:
    """The absolute module names ``path``'s text imports, wherever in it (relative imports left out)."""
    import ast

    try:
        tree = ast.parse(open(path, "rb").read())
    except (OSError, SyntaxError, ValueError):
        return set()
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
    return names


def _origin(name: str) -> str | None:
    """The file of module ``name`` as the import system would find it, or None."""
    import importlib.util

    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError, AttributeError):
        return None
    except BaseException:  # a parent package that raises as it is imported: the child's, and not ours to stop
        return None
    return spec.origin if spec is not None else None


def probe(target: str, params: dict, model) -> Isolated:
    """Import, check and build the controller ``target`` in a child, and call its ``check(model)``.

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
        return {"has_kernel": callable(protocol.attribute(obj, "kernel")), "files": closure(before)}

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
    value = answer["value"]
    return Isolated(target, dict(params), bool(value["has_kernel"]), [str(f) for f in value["files"]])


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


def _answer(fn) -> bytes:
    """``fn()``'s value, or what it raised, as the JSON a child sends."""
    from ..control.protocol import line

    try:
        out = {"value": fn()}
    except ConfigError as exc:
        out = {"config": [exc.key, exc.message]}
    except BaseException as exc:  # SystemExit included: it is the controller's, not a reason to stop mjtrack
        out = {"raised": f"{type(exc).__name__}: {line(exc)}"}
    try:
        return json.dumps(out, allow_nan=True).encode()
    except (TypeError, ValueError) as exc:
        return json.dumps({"raised": f"an answer that is not JSON ({exc})"}).encode()


def in_child(fn, deadline: float | None) -> dict | None:
    """``fn()`` in a forked child: ``{"value": ...}`` (JSON), ``{"config": [key, message]}``, ``{"raised":
    text}`` or ``{"died": how}``; None if the child overran ``deadline`` (a ``time.perf_counter()``
    value) and was killed. A signal to the parent kills the child and is raised here."""
    reader, writer = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the child: answer, then leave without running the parent's exit handlers
        try:
            os.close(reader)
            import faulthandler

            die_with(parent)
            faulthandler.disable()  # the parent names a crash in one line; a traceback dump would break it
            for s in _signals.SIGNALS:
                signal.signal(s, signal.SIG_IGN)
            data = _answer(fn)
            view = memoryview(data)
            while view:
                view = view[os.write(writer, view):]
        finally:
            _flush()
            os._exit(0)
    os.close(writer)
    chunks, size = [], 0
    try:
        with _signals.immediate():
            while True:
                limit = None if deadline is None else max(0.0, deadline - time.perf_counter())
                if not select.select([reader], [], [], limit)[0]:
                    _kill(pid)
                    return None
                chunk = os.read(reader, 1 << 16)
                if not chunk:
                    break
                chunks.append(chunk)
                size += len(chunk)
                if size > ANSWER_LIMIT:
                    _kill(pid)
                    return {"raised": f"an answer over {ANSWER_LIMIT} bytes"}
    except BaseException:
        _kill(pid)
        raise
    finally:
        os.close(reader)
    code = _reap(pid)
    try:
        answer = json.loads(b"".join(chunks))
    except ValueError:
        return {"died": describe_exit(code)}
    return answer if isinstance(answer, dict) and len(answer) == 1 else {"raised": "an answer of the wrong shape"}


def run_isolated(run, partial, shapes: dict, setup, plant, progress, frame_every, deadline):
    """``run(setup, ...)`` with ``setup.controller`` built in a forked child, which runs it; its Result.

    ``shapes`` are the arrays the run writes as it goes (``runner.buffer_shapes``), made here in
    shared memory; ``partial(setup, buffers, status, message, wall, frame_every, **facts)`` makes the
    Result from them and the child's scalars (``runner.partial_result``). Raises the ConfigError the
    child's build or the controller's ``reset`` raised; a signal to the parent kills the child and
    is raised here.
    """
    import dataclasses

    buffers = {name: _shared(shape, dtype) for name, (shape, dtype) in shapes.items()}
    name = setup.controller.name

    def child():
        inner = dataclasses.replace(setup, controller=setup.controller.build())
        r = run(inner, plant, progress, frame_every, deadline, buffers=buffers)
        return {"status": r.status, "message": r.message, "steps": r.steps, "wall_time_s": r.wall_time_s,
                "compile_time_s": r.compile_time_s, "compiled": r.compiled, "last_valid": r.last_valid}

    t0 = time.perf_counter()
    answer = in_child(child, None if deadline is None else deadline + GRACE_S)
    wall = time.perf_counter() - t0
    from ..loop import K

    t = int(buffers["si"][K]) * setup.timestep  # the steps taken
    if answer is None:  # it overran its limit and did not stop itself
        return partial(setup, buffers, "timeout", f"wall-time limit reached at t = {t:.3f} s (the controller "
                                                  f"{name} did not return; its process was killed)", wall, frame_every)
    if "config" in answer:
        raise ConfigError(*answer["config"])
    if "died" in answer:
        return partial(setup, buffers, "error", f"the controller {name}'s process ended at t = {t:.3f} s "
                                                f"({answer['died']})", wall, frame_every)
    if "raised" in answer:
        return partial(setup, buffers, "error", f"the controller {name}'s run raised at t = {t:.3f} s: "
                                                f"{answer['raised']}", wall, frame_every)
    facts = answer["value"]
    if not isinstance(facts, dict) or facts.get("status") not in ("ok", "diverged", "error", "timeout"):
        return partial(setup, buffers, "error", f"the controller {name}'s process answered what is not a run's "
                                                "outcome", wall, frame_every)
    return partial(setup, buffers, facts["status"], str(facts["message"]), float(facts["wall_time_s"]), frame_every,
                   steps=int(facts["steps"]), compile_time_s=float(facts["compile_time_s"]),
                   compiled=bool(facts["compiled"]), last_valid=int(facts["last_valid"]))


def compile_isolated(run, setup, plant) -> None:
    """The loop of ``setup``'s isolated controller compiled (or loaded) into numba's cache on disk, by a
    child, for a controller with a compiled ``kernel``: compiling it calls the user's code."""
    import dataclasses

    def child():
        run(dataclasses.replace(setup, controller=setup.controller.build()), plant, compile_only=True)
        return True

    answer = in_child(child, None)
    if "config" in answer:
        raise ConfigError(*answer["config"])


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
