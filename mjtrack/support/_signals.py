"""How the command line ends on SIGINT, SIGTERM and SIGHUP: quietly, with one line and 128 + signal.

Two phases:

- **start-up** (imports, before anything is written): the handler prints one line
  and leaves at once with ``os._exit``. An exception raised in the middle of an
  import, or of a ctypes call, would print a traceback instead.
- **running**: SIGTERM and SIGHUP raise ``Terminated`` (SIGINT raises
  KeyboardInterrupt, as usual), so every ``try/except BaseException`` that
  removes a temporary runs before the process exits.

Inside the simulation and render loops, which call compiled code thousands of
times a second, an exception raised by a handler can land inside numba's
dispatcher and come out as a SystemError. There the handler only records the
signal (``deferred``), and the loop raises it at its next safe point
(``check``, at every log row or frame). ``interrupting`` finds a signal that
still arrived wrapped in another exception.
"""

from __future__ import annotations

import os
import signal
import sys
from contextlib import contextmanager

SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Terminated(BaseException):
    """SIGTERM or SIGHUP arrived; ``signum`` says which. A BaseException, like KeyboardInterrupt."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


class Deadline(BaseException):
    """A wall-time limit (a campaign's ``timeout_s``) passed while a user's controller computed."""


@contextmanager
def alarm(deadline: float | None):
    """Within the block, raise ``Deadline`` at the ``time.perf_counter()`` value ``deadline`` (SIGALRM).

    For a user's controller that blocks: the compiled loop checks its deadline between segments, but
    Python code that never returns would otherwise hold a sample until its hard limit. Only the main
    thread can take a signal; elsewhere (a Dask worker's thread) the block runs unguarded.
    """
    import threading
    import time

    if deadline is None or threading.current_thread() is not threading.main_thread() \
            or not hasattr(signal, "setitimer"):
        yield
        return
    left = deadline - time.perf_counter()
    if left <= 0:
        raise Deadline()

    def _fire(signum, frame):
        raise Deadline()

    saved = signal.signal(signal.SIGALRM, _fire)
    signal.setitimer(signal.ITIMER_REAL, left)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, saved)


def exit_code(signum: int) -> int:
    return 128 + int(signum)


def _name(signum: int) -> str:
    return signal.Signals(signum).name


def _leave_now(signum, frame):
    try:
        sys.stderr.write(f"mjtrack: {'interrupted' if signum == signal.SIGINT else 'terminated by ' + _name(signum)}"
                         " during start-up; nothing was written\n")
        sys.stderr.flush()
    finally:
        os._exit(exit_code(signum))


_pending: int | None = None
_defer = 0


def _exception(signum: int) -> BaseException:
    exc = KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)
    exc.mjtrack_signal = signum  # a signal's, told from a KeyboardInterrupt some code raised itself
    return exc


def _raise(signum, frame):
    global _pending
    if _defer:
        _pending = signum
        return
    raise _exception(signum)


@contextmanager
def deferred():
    """Within the block a signal is recorded, not raised; ``check`` raises it at a safe point."""
    global _defer
    _defer += 1
    try:
        yield
    finally:
        _defer -= 1
    check()


@contextmanager
def immediate():
    """Within a ``deferred`` block, a block where a signal is raised at once again: Python code that may
    block (a user's controller), where no compiled code can be interrupted mid-call. A signal
    recorded before it is raised on entry."""
    global _defer
    saved = _defer
    _defer = 0
    try:
        check()
        yield
    finally:
        _defer = saved


@contextmanager
def user_code():
    """A block that runs a user's code in mjtrack's own process (``isolation = "none"``): the handlers of
    ``SIGNALS`` it finds are put back on the way out, so a controller that installs its own (SIG_IGN, a
    handler that raises SystemExit) cannot take mjtrack's exit codes for the rest of the run (pass 14). A
    signal that arrives within the block goes to whatever handler the code set: no process can undo that
    for code it runs in itself, which is why a user's controller is isolated by default."""
    import threading

    main = threading.current_thread() is threading.main_thread()
    before = {s: signal.getsignal(s) for s in SIGNALS} if main else {}
    try:
        yield
    finally:
        for s, handler in before.items():
            if signal.getsignal(s) is not handler:
                signal.signal(s, handler)


def delivered_during(exc: BaseException) -> bool:
    """True when the interrupt behind ``exc`` came from a signal (not from code raising KeyboardInterrupt)."""
    sig = interrupting(exc)
    if sig is None:
        return False
    if getattr(sig, "mjtrack_signal", None) is not None:
        return True
    # a KeyboardInterrupt under another SIGINT handler (Python's own, in a notebook) cannot be told apart;
    # where SIGINT is ignored (an isolated run's child) it is the code's own
    # and under mjtrack's start-up handler, which leaves at once and raises nothing, it is the code's own too
    return isinstance(sig, KeyboardInterrupt) and signal.getsignal(signal.SIGINT) not in (_raise, _leave_now,
                                                                                           signal.SIG_IGN)


def check() -> None:
    """Raise a signal recorded inside ``deferred``, if any."""
    global _pending
    if _pending is not None:
        signum, _pending = _pending, None
        raise _exception(signum)


def interrupting(exc: BaseException) -> BaseException | None:
    """The KeyboardInterrupt or Terminated behind ``exc`` (itself, or its cause or context), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (KeyboardInterrupt, Terminated)):
            return exc
        seen.add(id(exc))
        # `raise ... from None` says the error is not the interrupt's doing (a controller's own KeyboardInterrupt
        # turned into a ConfigError): its context is then no interrupt of the user's
        exc = exc.__cause__ if exc.__cause__ is not None else None if exc.__suppress_context__ else exc.__context__
    return None


#: The handlers in place before the first ``startup``, for ``mjtrack.cli.main`` to restore.
SAVED: dict = {}


def startup() -> None:
    """Phase 1: any of the signals ends the process at once (nothing has been written yet)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return  # only the main thread may set handlers; a library caller's thread keeps its own
    for s in SIGNALS:
        SAVED.setdefault(s, signal.getsignal(s))
        signal.signal(s, _leave_now)


@contextmanager
def before_writing():
    """Back to phase 1 for a block that writes nothing (building the scenario, loading the compiled law).

    numba loads and compiles through ctypes callbacks from LLVM, where an exception raised by a
    handler is printed and swallowed, and the run carries on; an immediate exit is both safe and
    quicker there than deferring the signal past a first run's compile.
    """
    startup()
    try:
        yield
    finally:
        running()


def closing() -> None:
    """Phase 3, once the command is done and cleaned up: the process exits with its code in a moment,
    and a signal now (a second Ctrl-C) is ignored. A handler of Python's own would not do: the
    interpreter resets those to SIG_DFL as it finalizes, and a SIGINT then killed the process (-2)."""
    import threading

    if threading.current_thread() is threading.main_thread():
        for s in SIGNALS:
            signal.signal(s, signal.SIG_IGN)


def running() -> None:
    """Phase 2: the signals become exceptions, so clean-up code runs."""
    import threading

    global _pending
    _pending = None
    if threading.current_thread() is not threading.main_thread():
        return
    for s in SIGNALS:
        signal.signal(s, _raise)
