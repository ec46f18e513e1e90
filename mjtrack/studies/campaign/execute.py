"""Running a campaign's samples: local worker processes by default, a Dask distributed cluster when asked.

Both backends sit behind one loop: submit the missing samples, take each ``Outcome`` as it
completes, hand it to the store. Each sample is a pure function of (campaign, index), so the
backend, the worker count and the completion order never change a row. A task is an index, or an
(index, values) pair when a search (``mjtrack.studies.falsify``) chose the values; ``run`` may be called
again with more tasks, on the same workers, until ``close``.

Local
    One process per worker, forked (spawned where fork is unavailable) after the parent has
    loaded the compiled law once, so workers never race to compile it into numba's cache.
    Each worker runs one sample at a time over its own pipe, so when a worker dies the parent
    knows exactly which sample it was running: that sample is an ``error`` row, a new worker
    takes its place, and the campaign goes on. (``concurrent.futures`` cannot say which task a
    dead worker held: it fails every task in flight.)

Dask
    ``--scheduler tcp://HOST:PORT`` submits the samples to a running ``dask scheduler`` with its
    ``dask worker`` processes (or any deployment: dask-jobqueue, Kubernetes). A task whose
    workers keep dying ends as ``KilledWorker`` after Dask's own retries: a ``lost`` row, which ``--resume``
    runs again. Only Dask's TCP comm is taken (``SCHEDULER_FORMS``).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import re
import signal
import time
import uuid
from collections import deque
from multiprocessing.connection import wait
from typing import Callable

from ...support import _signals
from ...support._children import describe_exit, die_with
from ...errors import ConfigError
from ...outputs.rundir import OutputError
from .spec import Campaign
from .worker import Outcome, failed, run_sample

#: A sample that has not reported this long after its own timeout_s is killed (hung in compiled code).
HARD_TIMEOUT_GRACE_S = 30.0


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def warm_up(camp: Campaign) -> dict[str, str]:
    """Load (or compile, once) everything a sample runs, in this process, before any worker starts; the
    input files' SHA-256 as its build read them (``Setup.input_sha256``), for the campaign's record.

    Forked workers inherit it, and the others find it in numba's cache, so no sample's wall-time
    limit pays a compile. The loop is compiled with the samples' own controller, a user's compiled
    step included, without running it; then two control steps run what a run calls around its loop.
    """
    import copy

    from ...inputs import scenario as scenario_mod
    from ...sim.runner import make_plant, run

    raw = copy.deepcopy(camp.base)
    setup = scenario_mod.build(raw)
    setup.duration = 2 * setup.control_every * setup.timestep
    run(setup, make_plant(setup, "mujoco"), compile_only=True)
    if raw["controller"]["type"] == "python":
        setup.controller = None  # a user's compute is untrusted (it may block): nothing of it runs here
    run(setup, make_plant(setup, "mujoco"))
    return setup.input_sha256


def _task(task) -> tuple[int, dict | None]:
    """(index, values or None) of a task: an index, or an (index, values) pair."""
    return (task, None) if isinstance(task, int) else task


def _worker_main(conn, camp: Campaign, keep_logs: str | None, parent: int | None = None) -> None:
    # The parent owns interrupts: a signal to the whole process group (Ctrl-C, kill -TERM -PGID) must
    # not look like workers dying. The parent stops its workers itself and writes what finished;
    # a worker whose parent is gone is killed by the kernel (or finds its pipe closed) and exits.
    for s in _signals.SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    if parent is not None:
        die_with(parent)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            i, values = _task(task)
            conn.send(run_sample(camp, i, keep_logs, values))
    except (EOFError, OSError):
        return


class _Worker:
    def __init__(self, ctx, camp: Campaign, keep_logs: str | None):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, camp, keep_logs, os.getpid()), daemon=True)
        self.proc.start()
        child.close()
        self.sample = None  # the task it runs: an index, or (index, values)
        self.started = math.nan

    def give(self, task) -> None:
        self.sample, self.started = task, time.perf_counter()
        self.conn.send(task)

    def stop(self, kill: bool = False) -> None:
        if self.proc.is_alive():
            if kill:
                self.proc.kill()
            else:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
                self.proc.join(2.0)
                if self.proc.is_alive():
                    self.proc.kill()
        self.proc.join()
        self.conn.close()


class LocalExecutor:
    """Samples on ``workers`` local processes (started at the first ``run``, kept until ``close``)."""

    backend = "local"

    def __init__(self, camp: Campaign, workers: int, keep_logs: str | None):
        self.camp, self.workers, self.keep_logs = camp, workers, keep_logs
        methods = mp.get_all_start_methods()
        self.ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        self.pool: list[_Worker] = []

    def close(self) -> None:
        """Stop every worker (killing any still running a task)."""
        with _signals.deferred():
            for w in self.pool:
                w.stop(kill=w.sample is not None)
            self.pool = []

    def run(self, todo: list, on_done: Callable[[Outcome], None]) -> None:
        queue = deque(todo)
        hard = None if self.camp.timeout_s is None else self.camp.timeout_s + max(HARD_TIMEOUT_GRACE_S,
                                                                                    0.5 * self.camp.timeout_s)
        while len(self.pool) < min(self.workers, len(queue)):
            self.pool.append(_Worker(self.ctx, self.camp, self.keep_logs))
        pool = self.pool

        def give(k: int, task) -> None:
            """A task to worker k; a worker that died idle (its pipe broken) is replaced, and the task,
            which never started, goes to the new one."""
            try:
                pool[k].give(task)
            except OSError:
                pool[k].stop(kill=True)
                pool[k] = _Worker(self.ctx, self.camp, self.keep_logs)
                pool[k].give(task)

        try:
            for k in range(min(len(pool), len(queue))):
                give(k, queue.popleft())
            while any(w.sample is not None for w in pool):
                busy = [w for w in pool if w.sample is not None]
                ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=1.0))
                for k, w in enumerate(pool):
                    if w.sample is None:
                        continue
                    out = None
                    if w.conn in ready or w.proc.sentinel in ready:
                        try:
                            out = w.conn.recv() if w.conn.poll() else None
                        except (EOFError, OSError):
                            out = None
                        if out is None:  # no result and the process ended: it died running this sample
                            w.proc.join(5.0)
                            i, values = _task(w.sample)
                            out = failed(self.camp, i, "lost", "the worker process died running this "
                                         f"sample ({describe_exit(w.proc.exitcode)})",
                                         time.perf_counter() - w.started, values)
                            w.stop(kill=True)
                            pool[k] = w = _Worker(self.ctx, self.camp, self.keep_logs)
                    elif hard is not None and time.perf_counter() - w.started > hard:
                        i, values = _task(w.sample)
                        out = failed(self.camp, i, "timeout", f"no result {hard:.0f} s after it started "
                                     f"(timeout_s = {self.camp.timeout_s} s); its worker was killed",
                                     time.perf_counter() - w.started, values)
                        w.stop(kill=True)
                        pool[k] = w = _Worker(self.ctx, self.camp, self.keep_logs)
                    if out is None:
                        continue
                    w.sample = None
                    on_done(out)
                    if queue:
                        give(k, queue.popleft())
        except BaseException:
            # Deferred: a second Ctrl-C 10 ms after the first cut this loop short, and the worker it
            # never stopped (it ignores SIGTERM) hung the interpreter's exit, which joins its children.
            self.close()
            raise


#: The address forms ``--scheduler`` takes: Dask's plain TCP. Its other comms need what mjtrack does not pass
#: (tls:// a security configuration, ucx:// ucx-py), and failed there as a TypeError traceback.
SCHEDULER_FORMS = ("tcp://HOST:PORT", "HOST:PORT")


def scheduler_address(address) -> str:
    """``address`` if it is one of ``SCHEDULER_FORMS``, else a ConfigError naming ``--scheduler``."""
    ok = isinstance(address, str) and re.fullmatch(r"(tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):[0-9]{1,5}", address)
    if not ok:
        raise ConfigError("--scheduler", f"expected {' or '.join(SCHEDULER_FORMS)} (Dask's TCP comm), got "
                                         f"{address!r}")
    return address


class DaskExecutor:
    """Samples as tasks on a Dask distributed cluster."""

    backend = "dask"

    def __init__(self, camp: Campaign, address: str, keep_logs: str | None):
        scheduler_address(address)
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler", "needs Dask distributed: pip install 'mjtrack[cluster]'") from None
        self.camp, self.keep_logs = camp, keep_logs
        self._scattered = None
        try:
            self.client = Client(address, timeout="10s")
        except Exception as exc:  # distributed's own (OSError, TimeoutError, ValueError, a comm's TypeError)
            raise ConfigError("--scheduler", f"cannot reach a Dask scheduler at {address} "
                                             f"({type(exc).__name__}: {exc})") from None

    @property
    def workers(self) -> int:
        """Worker processes the cluster has now (it may grow or shrink while the campaign runs). Each runs
        one sample at a time whatever its thread count (worker.PROCESS_LOCK), so processes are what count."""
        try:
            return len(self.client.scheduler_info()["workers"])
        except Exception:  # the scheduler went away: the count is unknown
            return 0

    def run(self, todo: list[int], on_done: Callable[[Outcome], None]) -> None:
        from distributed import as_completed

        run_id = uuid.uuid4().hex[:8]
        if self._scattered is None:
            self._scattered = self.client.scatter(self.camp, broadcast=True)
        camp = self._scattered
        futures = {}
        for task in todo:
            i, values = _task(task)
            futures[self.client.submit(run_sample, camp, i, self.keep_logs, values, key=f"mjtrack-{run_id}-{i}",
                                       pure=False)] = task
        try:
            for fut in as_completed(futures):
                i, values = _task(futures[fut])
                try:
                    out = fut.result()
                except Exception as exc:  # KilledWorker after Dask's retries, or a task that could not run
                    if self.client.status not in ("running", "connecting"):
                        raise
                    out = failed(self.camp, i, "lost", f"the Dask task failed: {type(exc).__name__}: {exc}"
                                 .replace("\n", " "), values=values)
                fut.release()
                on_done(out)
                _signals.check()
        except Exception as exc:
            raise OutputError(f"lost the Dask scheduler ({type(exc).__name__}: {exc}); the finished samples are "
                              "in runs.csv, and --resume runs the rest") from None
        finally:
            try:
                self.client.cancel(list(futures))
            except Exception:  # the scheduler is gone: nothing left to cancel
                pass

    def close(self) -> None:
        self.client.close()
