"""A user's controller, live in a child process for one run: the session the runner asks for u at each step.

The box it runs in (its own process, namespaces, seccomp filter and read-only tree) is
``mjtrack.control.isolate``'s; this module is the run's side of it: the shared slots the state and u
cross, the frames, the deadline, and the child's serving loop, which builds the controller, resets it,
compiles its ``kernel``'s step (``compile_loop``) and answers ``evaluate``.
"""

from __future__ import annotations

import os
import select
import time

import numpy as np

from ..control.isolate import (GRACE_S, PROBE_LIMIT_S, Isolated, attempt, controllers_cache, decoded, encoded, fork,
                               identity, send_frame, shared_array, wait_ready)
from ..errors import ConfigError, ControllerFailure
from ..support import _signals
from ..support._children import describe_exit


class Session:
    """A user's controller, live in a child process for one run: the run asks it for u at each control step.

    The parent steps the plant, folds the verdict and writes the log; the child only builds the
    controller, resets it and answers ``evaluate``. Per step the parent writes the state it measured
    and p_d's row into memory the two share (``REQUEST``), and one byte into a pipe; the child writes
    u into the answer's slots and one frame back. Both sides poll before they sleep, so a round trip
    costs no wake-up where the other side answers in time (docs/controllers.md gives its cost). What the child can reach is u, nothing else: the
    answer is read as ``n_inputs`` floats, and an error or a death ends the run with status
    ``error``; a child that overruns the run's deadline is killed and the run ends ``timeout``.

    Parameters
    ----------
    isolated : Isolated
        What ``probe`` learnt of the controller.
    model : VehicleModel
        The nominal model the controller is handed (the child's is its own copy, by the fork).
    ref0 : ndarray
        p_d's row at t = 0, for a compiled ``kernel(model, ref0)``.
    n_inputs, dim : int
        The sizes of u and of p (w has one entry in the plane, three in space).
    """

    def __init__(self, isolated: Isolated, model, ref0, n_inputs: int, dim: int):
        nw = 1 if dim == 2 else 3
        self.isolated, self.model, self.ref0 = isolated, model, np.array(ref0, dtype=float)
        self.name, self.n_inputs, self.dim = isolated.name, n_inputs, dim
        at, self.slots = 1, {}
        for key, size in (("p", dim), ("R", dim * dim), ("v", dim), ("w", nw), ("ref", 4 * dim)):
            self.slots[key] = slice(at, at + size)
            at += size
        self.shared = shared_array((at + n_inputs,), np.float64)
        self.answer = slice(at, at + n_inputs)
        self.pid = None

    def start(self, deadline: float | None) -> str | None:
        """Fork the child, which builds the controller, resets it and compiles its ``kernel``'s step, if
        any. None once it is ready; else why the run ends here: "timeout", or an error's text.

        Raises
        ------
        ConfigError
            What the controller's build, ``reset`` or ``kernel`` raised (``probe`` built it once).
        """
        self.deadline = None if deadline is None else deadline + GRACE_S
        self.watch = fork(self._serve, controllers_cache(identity(self.isolated)))
        limit = time.perf_counter() + PROBE_LIMIT_S
        try:
            tag, answer = self._receive(limit if self.deadline is None else min(self.deadline, limit), at=0.0)
        except _signals.Deadline:
            return "timeout"
        if tag == b"e":
            if "config" in answer:
                self.close()
                raise ConfigError(*answer["config"])
            return answer["failed"]
        return None

    def evaluate(self, t: float, state, ref, n_inputs: int) -> np.ndarray:
        """u at the control step t from the child, as ``protocol.evaluate`` gives it from an object here.

        Raises
        ------
        ControllerFailure
            The controller raised, answered wrongly, or its process ended.
        Deadline
            It did not answer by the run's deadline (its process is killed).
        """
        shared, slots = self.shared, self.slots
        shared[0] = t
        shared[slots["p"]] = state.p
        shared[slots["R"]] = state.R.ravel()
        shared[slots["v"]] = state.v
        shared[slots["w"]] = state.w
        shared[slots["ref"]] = np.asarray(ref, dtype=float).ravel()
        if not self.watch.send(b"c", self.deadline):  # its requests unread, the pipe full until the deadline
            self.close()
            raise _signals.Deadline()
        tag, answer = self._receive(self.deadline, at=t)
        if tag == b"e":  # a configuration error mid-run is still the controller's failure, told in its words
            raise ControllerFailure(answer.get("failed") or f"the controller {self.name} raised at t = {t:.3f} s: "
                                                            f"{answer['config'][1]}")
        return shared[self.answer].copy()

    def _receive(self, deadline: float | None, at: float) -> tuple[bytes, dict]:
        """The child's next frame: (b"u", {}) for an answer in the shared slots, (b"r", facts) when it is
        ready, (b"e", {"failed": text} or {"config": ...}) for an error, made here where it died or
        said what is not a frame. Raises Deadline (its process killed) past ``deadline``."""
        try:
            frame = self.watch.frame(deadline)
        except BaseException:
            self.close()
            raise
        if frame is None:
            self.close()
            raise _signals.Deadline()
        tag, payload = frame
        if tag == b"u" and not payload:
            return tag, {}
        if tag in (b"r", b"e"):
            return tag, decoded(tag, payload, self.name)
        code = self.close()
        if tag == b"":
            why = f"the controller {self.name}'s process ended at t = {at:.3f} s ({describe_exit(code)})"
        else:
            why = f"the controller {self.name}'s process answered what is not mjtrack's frame at t = {at:.3f} s"
        return b"e", {"failed": why}

    def _serve(self, writer: int, reader: int) -> None:
        """The child's side: build, reset, compile, then answer each request until the pipe closes."""
        from ..control import protocol
        from ..plants.base import State

        def ready():
            controller = self.isolated.build()
            protocol.reset(controller)
            kind, P, X, module = protocol.kernel(controller, self.model, self.ref0)
            return controller, (P, X, _step_of(module)) if module is not None else None

        out = attempt(ready)
        if "value" not in out:
            failed = {"failed": f"the controller {self.name}'s run raised at t = 0.000 s: {out.get('raised')}"}
            send_frame(writer, b"e", encoded(out if "config" in out else failed))
            return
        controller, compiled = out["value"]
        shared, slots, dim = self.shared, self.slots, self.dim
        if compiled is not None:  # before it answers ready: the first control step is then as fast as the rest
            from .runner import compile_loop

            P, X, step = compiled
            compile_loop(step, (1, P, X, 0.0, self.ref0.copy(), *self._state()))
        send_frame(writer, b"r", encoded({"value": {}}))
        requests = select.poll()
        requests.register(reader, select.POLLIN)
        while wait_ready(requests, None) and os.read(reader, 1) == b"c":
            t = float(shared[0])
            p, R, v, w = self._state()
            ref = shared[slots["ref"]].reshape(4, dim).copy()
            try:
                if compiled is None:
                    u = protocol.evaluate(controller, t, State(t, p, R, v, w, np.zeros(0)), ref, self.model,
                                          self.n_inputs)
                else:
                    u = _stepped(compiled, self.name, t, ref, p, R, v, w, self.n_inputs)
            except ControllerFailure as exc:
                send_frame(writer, b"e", encoded({"failed": str(exc)}))
                return
            except BaseException as exc:  # raised while its error was told (a __str__ that raises SystemExit)
                said = attempt(lambda: f"{type(exc).__name__}: {protocol.line(exc)}").get("value", type(exc).__name__)
                send_frame(writer, b"e", encoded({"failed": f"the controller {self.name}'s run raised at t = {t:.3f} s: "
                                                        f"{said}"}))
                return
            shared[self.answer] = u
            send_frame(writer, b"u")

    def _state(self):
        """(p, R, v, w) from the shared slots, the child's own copies."""
        shared, slots, dim = self.shared, self.slots, self.dim
        return (shared[slots["p"]].copy(), shared[slots["R"]].reshape(dim, dim).copy(), shared[slots["v"]].copy(),
                shared[slots["w"]].copy())

    def close(self) -> int | None:
        """Kill the child, and every process it left behind; its exit code (None if it was closed before)."""
        watch = getattr(self, "watch", None)
        return watch.close() if watch is not None else None


def _step_of(module: str):
    """The user's compiled ``step``, caching where this child may write. A step imported by mjtrack's process
    before the fork (a run with isolation "none") keeps the cache it was decorated with, mjtrack's own,
    which is read-only here: it is pointed at the controllers' cache, and compiled uncached if even that
    fails."""
    import importlib

    step = importlib.import_module(module).step
    if getattr(step, "_cache", None) is not None and callable(getattr(step, "enable_caching", None)):
        try:
            step.enable_caching()  # its locator chosen anew, under this child's numba cache directory
        except (OSError, RuntimeError):  # numba's "no locator available"
            from numba.core.caching import NullCache

            step._cache = NullCache()
    return step


def _stepped(compiled, name, t, ref, p, R, v, w, n_inputs) -> np.ndarray:
    """A user's compiled step at t, as the compiled loop calls it when the controller is trusted."""
    from ..control.protocol import line

    P, X, step = compiled
    try:
        u = step(1, P, X, t, ref, p, R, v, w)
    except Exception as exc:  # numba's own (a ZeroDivisionError, an IndexError) or the step's raise
        raise ControllerFailure(f"the controller {name}'s compiled step raised {type(exc).__name__} at or after "
                      f"t = {t:.3f} s: {line(exc)}") from None
    if not isinstance(u, np.ndarray) or u.shape != (n_inputs,):
        raise ControllerFailure(f"the controller {name}'s compiled step returned other than the {n_inputs} inputs "
                      f"[u1, u2] at t = {t:.3f} s")
    return u
