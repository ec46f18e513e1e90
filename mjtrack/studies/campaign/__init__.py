"""Validation campaigns: Theorem 1 checked over thousands of sampled runs.

A campaign is an analysis over runs, not a mode of the runner: each sample is a scenario plus
overrides, run by the same runner as ``mjtrack run``. The rooms:

- ``spec``: the campaign file's schema and distributions;
- ``sample``: the draws of sample i, from (seed, i) only;
- ``worker``: one sample, start to finish, as a pure function;
- ``execute``: local worker processes, or a Dask distributed cluster, behind one loop;
- ``store``: the results table, appended and flushed as samples finish (what ``--resume`` reads);
- ``report``: campaign.json and the figures.

Theorem 1's certificate itself is ``mjtrack.control.certificate``: every run reports it.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import stat
import sys
import time
from pathlib import Path

from ...support import _signals
from ...inputs import provenance
from ...errors import ConfigError
from ...outputs import files, rundir
from ...outputs.rundir import OutputError
from . import report
from ...support.validate import whole
from .spec import Campaign, load, portable_text
from .store import LOCK, TRACES_LOG, Store

__all__ = ["Campaign", "load", "run"]

META = report.META


def lock_holder(out: Path) -> int | None:
    """The pid of the live campaign that holds ``out``'s lock, or None (0 if it has not written its pid yet)."""
    try:
        with files.directory(out) as dfd:
            fd = os.open(LOCK, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK, dir_fd=dfd)
    except (OSError, files.UnsafeOutput):
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return None  # nobody holds it (what was written there is stale)
    except BlockingIOError:
        return _pid_in(fd)
    finally:
        os.close(fd)  # and with it the shared lock, if taken


def _pid_in(fd: int) -> int:
    try:
        return int(json.loads(os.pread(fd, 256, 0))["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _take_lock(out: Path) -> int:
    """Hold ``out/LOCK`` for this process; returns its descriptor, which holds the lock until closed. ConfigError
    naming --resume if a live campaign holds it.

    The lock is ``flock`` on a file that is never unlinked, so taking it is one atomic step: of any number
    of processes that find it stale (its holder crashed, or was killed: the kernel released it) exactly one
    wins. Unlinking a stale lock and creating a new one let two win.
    """
    with files.directory(out) as dfd:
        try:
            fd = os.open(LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK, 0o644,
                         dir_fd=dfd)
        except OSError as exc:  # a link (ELOOP) or a directory (EISDIR) planted there (pass 18: a traceback)
            raise ConfigError("--resume", f"{out / LOCK} cannot be taken as the campaign's lock ({exc.strerror}); "
                                          "mjtrack takes no lock through a link or a directory") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ConfigError("--resume", f"{out / LOCK} is not a regular file; mjtrack takes no lock through it")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _pid_in(fd)
        os.close(fd)
        raise ConfigError("--resume", f"{out} is being written by a running campaign (pid {holder})") from None
    except BaseException:
        os.close(fd)
        raise
    text = json.dumps({"pid": os.getpid()}).encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, text, 0)
    files.record(out, {LOCK: hashlib.sha256(text).hexdigest()})  # mjtrack's file: --force may delete it later
    return fd


def _seconds(value) -> float:
    """A meta record's wall time as it was written (a finite float); 0 for anything else (edited by hand)."""
    import math

    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0
    return float(value) if ok else 0.0


def _target(camp: Campaign, out_arg: str, resume: bool, force: bool, kind: str = "campaign") -> tuple[Path, bool]:
    """(directory, resuming): checked before anything runs or is written."""
    out = Path(out_arg)
    if resume and not out.exists() and not out.is_symlink():  # silently starting every sample is not a resume
        raise ConfigError("--resume", f"{out} does not exist, so there is nothing to resume; drop --resume to "
                                      f"start the {kind} there")
    if resume and out.exists():
        if not rundir.is_run_dir(out, kind):
            raise ConfigError("--resume", f"{out} is not a {kind} directory mjtrack wrote ({rundir.RUN_MARK})")
        try:
            meta = files.read_json(out / META)
        except (OSError, ValueError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else str(exc)
            raise ConfigError("--resume", f"{out} has no readable {META} ({why}); start anew with --force") from None
        if meta.get("digest") != camp.digest:
            before = meta.get("inputs")  # a record of another shape names nothing that changed
            changed = provenance.changed(before if isinstance(before, dict) else {}, camp.inputs)
            why = (f"{changed[0]} changed" + (f" (and {len(changed) - 1} more)" if len(changed) > 1 else "")
                   if changed else "its file or scenario changed")
            raise ConfigError("--resume", f"{out} holds {kind} {meta.get('campaign')!r} run with other inputs "
                                          f"({why}): its rows would mix with these; start anew with --force")
        holder = lock_holder(out)
        if holder is not None:
            raise ConfigError("--resume", f"{out} is being written by a running {kind} (pid {holder})")
        return out, True
    out = rundir.check_dir_target("--out", out_arg, force, kind=kind)
    holder = lock_holder(out) if out.exists() else None
    if holder is not None:
        raise ConfigError("--out", f"{out} is being written by a running {kind} (pid {holder})")
    return out, False


class Session:
    """One campaign directory opened for writing: its executor, its table, its meta record.

    ``open_session`` checks the target, takes the lock (a resume) or publishes a new directory with
    its mark, starts the executor and loads the compiled law once; ``close`` sorts the table, writes
    the meta record and removes the lock, whatever happened. ``mjtrack campaign`` and ``mjtrack
    falsify`` both drive one (``run`` here, ``mjtrack.studies.falsify.search``).
    """

    def __init__(self, out: Path, executor, store: Store, meta: dict, done: set[int], t0: float, lock: int):
        self.out, self.executor, self.store, self.meta, self.done, self.t0 = out, executor, store, meta, done, t0
        self.lock = lock  # the descriptor that holds the directory's lock (``_take_lock``)

    def rows(self) -> list[dict]:
        """The table so far, as text cells, sorted by sample."""
        return [dict(zip(self.store.header, self.store.rows[i])) for i in sorted(self.store.rows)]

    def close(self, then=None) -> None:
        """The table sorted, ``then()`` (the figures), the meta record's wall time and workers written, the lock
        removed and the executor stopped, whatever failed before."""
        try:
            self.store.finish()
            self.meta["workers"] = self.executor.workers
            if then is not None:
                then()
            self.meta["wall_time_s"] += time.perf_counter() - self.t0  # every run of it, resumes included
            files.write(self.out, META, json.dumps(self.meta, indent=2) + "\n")
        finally:
            try:
                self.executor.close()
            finally:
                from ...control.isolate import release_parent

                os.close(self.lock)  # released once no worker runs, whatever failed above (the file stays)
                release_parent()


#: The most local worker processes a campaign starts (each holds MuJoCo and the compiled law: ~0.3 GB).
MAX_WORKERS = 256


def _check_redrawn(out: Path, store_type: type) -> None:
    """Before a resume runs anything: every file of mjtrack's it rewrites or reads back at its end (its records,
    the figures, report.html, the witnesses, the file its report replays) is there as mjtrack wrote it, and
    every directory of them a directory, or it stops, nothing run (``files.check_as_listed``). A resume had
    replaced an edited report.html and figure without a word (pass 15), then an edited campaign.json or
    traces.npz, and with a link planted at one it simulated, then refused to write it (pass 17), and likewise
    for a file at figures/ (pass 18). The stores (the table and the traces' log) are checked row by row instead:
    a crash cuts them short, and the resume repairs them. The lock is this resume's, and per-sample logs
    (``runs/``) are never rewritten."""
    with files.directory(out) as fd:
        listed = files.entries(files.read_mark(fd)) or {}
    stores = {store_type.rows_file, TRACES_LOG, LOCK}
    try:
        files.check_as_listed(out, {rel: v for rel, v in listed.items() if not files.is_run(v) and rel not in stores
                                    and rel != "runs" and not rel.startswith("runs/")})
    except files.UnsafeOutput as exc:
        raise ConfigError("--resume", f"{exc}; restore it or move it away, and resume (a crash during its "
                                      "write leaves it so too)") from None


def open_session(camp: Campaign, out_arg: str, *, workers: int | None, scheduler: str | None, resume: bool,
                 keep_logs: bool, force: bool, kind: str = "campaign", store_type: type = Store,
                 first_files: dict[str, str] | None = None) -> Session:
    """Open ``out_arg`` for ``camp``'s rows (a ``kind`` directory): everything checked before anything is
    written, and a failed start leaves nothing of its own behind (module ``run``'s notes)."""
    from .execute import DaskExecutor, LocalExecutor, available_cores, warm_up

    t0 = time.perf_counter()
    out, resuming = _target(camp, out_arg, resume, force, kind)
    lock = None
    if resuming:  # before anything else: two resumes on one directory must not both pass the check
        lock = _take_lock(out)
    try:
        if resuming:
            _check_redrawn(out, store_type)
        if workers is not None:
            workers = whole("--workers", workers, 1, MAX_WORKERS)
        if scheduler is not None and workers is not None:
            raise ConfigError("--workers", "the Dask cluster decides its workers; give --workers or --scheduler")
        keep = str(out.resolve() / "runs") if keep_logs else None
        executor = (DaskExecutor(camp, scheduler, keep) if scheduler else
                    LocalExecutor(camp, workers or available_cores(), keep))
        try:
            known = warm_up(camp)  # the compiled law is loaded here once; forked workers inherit it
            store = store_type(out, camp)
            meta = {"campaign": camp.name, "scenario": camp.scenario, "samples": camp.total, "digest": camp.digest,
                    "inputs": camp.inputs, "workers": executor.workers, "backend": executor.backend,
                    "wall_time_s": 0.0, "provenance": provenance.record(camp.files, known, camp.reads),
                    "reference_path": camp.reference_path}
            if resuming:
                done = store.resume()
                if store.dropped:
                    print(f"mjtrack: --resume: dropped {', '.join(f'{n} {why}' for why, n in store.dropped.items())}; "
                          "their samples run again", file=sys.stderr)
                meta["wall_time_s"] = _seconds(files.read_json(out / META).get("wall_time_s"))  # read once above
            else:
                rundir.clean_stale(out)
                tmp = rundir.make_temp(out)
                try:
                    files.write(tmp, f"{kind}.toml", portable_text(camp))  # the report's replays read it
                    for name, text in (first_files or {}).items():
                        files.write(tmp, name, text)
                    files.write(tmp, META, json.dumps(meta, indent=2) + "\n")
                    store_type(tmp, camp).start()
                    rundir.mark_run(tmp, kind=kind, campaign=camp.name)
                    rundir.publish(tmp, out, force, kind=kind, keep_loser=False)
                except BaseException:
                    rundir.discard(tmp)
                    raise
                done = set()
            if not resuming:
                lock = _take_lock(out)
            if keep:
                files.makedirs(out, "runs")
        except BaseException:
            executor.close()
            raise
    except BaseException:
        if lock is not None:  # the lock taken above is ours: a failed start must not hold it
            os.close(lock)
        raise
    from ...control.isolate import guard_parent

    guard_parent()  # before any sample runs: no controller of one (isolation "process") writes this process's memory
    return Session(out, executor, store, meta, done, t0, lock)


def run(camp: Campaign, out_arg: str, workers: int | None = None, scheduler: str | None = None,
        resume: bool = False, keep_logs: bool = False, force: bool = False, quiet: bool = False,
        write_report: bool = True) -> dict:
    """Run (or resume) a campaign into ``out_arg``; returns the aggregate written as campaign.json (and,
    with ``write_report``, report.html once every sample has run).

    Rows are appended and flushed as samples finish; on an interrupt the samples in flight are
    lost, the table is sorted and campaign.json written with what finished, and the interrupt
    propagates. ``--resume`` then runs only the missing samples.
    """
    ses = open_session(camp, out_arg, workers=workers, scheduler=scheduler, resume=resume, keep_logs=keep_logs,
                       force=force)
    out, store, meta = ses.out, ses.store, ses.meta
    todo = [i for i in range(camp.total) if i not in ses.done]
    bar = _Bar(camp, len(ses.done), store, quiet)
    finished = False
    try:
        def on_done(outcome):
            with _signals.deferred():  # an interrupt waits until the row is on disk
                store.append(outcome)
                if keep_logs and rundir.is_run_dir(out / "runs" / str(outcome.sample)):  # the worker's, listed as ours
                    files.record(out, {f"runs/{outcome.sample}": files.run_entry(out / "runs" / str(outcome.sample))})
                bar.update()

        t_loop = time.perf_counter()
        ses.executor.run(todo, on_done)
        meta["loop_wall_time_s"] = time.perf_counter() - t_loop  # the samples alone (bench_campaign.py reads it)
        finished = True
    except OSError as exc:  # a full disk while appending a row: what is on disk is whole, and resumable
        raise OutputError(f"could not write to {out} ({exc.strerror or exc}); the samples finished before are in "
                          f"{out / 'runs.csv'}: free the space and add --resume") from None
    finally:
        with _signals.deferred():  # a second interrupt waits until the table is whole and the lock gone
            shown = bar.bar is not None
            bar.close()
            if finished and shown:  # the figures take seconds after the bar's 100 %: say so
                print(f"mjtrack: drawing {out}'s figures and report...", file=sys.stderr, flush=True)
            try:
                ses.close(then=(lambda: report.write_figures(out, store.header, ses.rows(), meta)) if finished else None)
                agg = report.write_aggregate(out, ses.rows(), meta)
                if finished and write_report:
                    from ...outputs import report as report_page

                    report_page.write(out, "campaign")
            except OSError as exc:
                if finished:  # else the error that ended the loop is the one to report
                    raise OutputError(f"could not finish {out} ({exc.strerror or exc}); its rows are in "
                                      f"{out / 'runs.csv'}: free the space and add --resume") from None
    return agg


class _Bar:
    """done/total, ETA and live status counts on a terminal (tqdm); silent elsewhere or with --quiet."""

    def __init__(self, camp: Campaign, done: int, store: Store, quiet: bool):
        self.bar, self.store = None, store
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked from this one
            self.bar = tqdm(total=camp.total, initial=done, desc=camp.name, unit="run", file=sys.stderr,
                            dynamic_ncols=True, smoothing=0.05)

    def update(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix({k: v for k, v in self.store.counts.items() if v}, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
