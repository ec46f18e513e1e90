"""The results table, written as samples finish: ``runs.csv`` rows and ``traces`` records, appended and flushed.

While a campaign runs, each finished sample's row is appended to ``runs.csv`` (in completion
order) and flushed to disk, and its decimated trace to ``traces.bin``, so a crash, a kill or an
interrupt loses only the samples in flight. ``--resume`` reads both back, drops a line or record
cut short by a crash, and runs only the missing samples. ``finish`` rewrites ``runs.csv`` sorted by
sample and gathers the traces into ``traces.npz``; the sorted table is then the same for any
worker count, completion order or backend (all but ``wall_time_s``, which is measured).

Values are written so that they read back exactly: floats by ``repr`` (the shortest text that
round-trips), NaN and None as an empty field, booleans as ``true``/``false``.

Every row carries ``row_crc32``, a CRC-32 of its other cells but the measured ``wall_time_s``, and
every trace record a CRC-32 of its bytes. ``--resume`` trusts a row only if its checksum holds, its
sample is one of this campaign's, its status is one of ``STATUSES``, its seed and drawn values are
what the campaign draws for that sample, and no other copy of it disagrees; a trace only if its
checksum holds. Anything else is dropped, and its sample runs again.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import zlib
from pathlib import Path

import numpy as np

from ...outputs import files
from ...verdict import theorem1
from ...verdict.statuses import JUDGED, RETRIED, STATUSES  # noqa: F401 (STATUSES, RETRIED: this table's)
from .spec import Campaign
from .worker import METRICS, REQUIREMENT, TRACE_POINTS, Outcome

ROWS, TRACES_LOG, TRACES = "runs.csv", "traces.bin", "traces.npz"
#: A live campaign's lock in its directory: the pid that holds it.
LOCK = ".mjtrack-running"
_BODY = 8 + 3 * TRACE_POINTS * 4  # int64 sample, then float32 (t, |e|, V3) x TRACE_POINTS
_RECORD = _BODY + 4  # then the body's CRC-32 (uint32)
CHECKSUM = "row_crc32"
#: Statuses whose sample always has a trace: the judged ones (``mjtrack.verdict.statuses``).
TRACED = JUDGED


#: The form of each kind of cell, as ``fmt`` writes it: a cell read back in any other form is not mjtrack's.
FORMS = {
    "an integer": re.compile(r"-?[0-9]+"),
    # repr(float), "" for NaN (fmt's); "nan" too, which every reader takes as NaN (statuses.value, _num)
    "a number": re.compile(r"(-?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+)?|-?inf|nan)?"),
    "true, false or empty": re.compile(r"(true|false)?"),
    "a checksum of 8 hex digits": re.compile(r"[0-9a-f]{8}"),
}
#: Each column's kind where it is not "a number": the text columns hold anything (a drawn value of a campaign
#: is compared with its draw, ``Store._foreign``; a search's only where its values are the ones asked for).
KINDS = {"sample": "an integer", "seed": "an integer", "trial": "an integer", "generation": "an integer",
         CHECKSUM: "a checksum of 8 hex digits", "status": "status", "message": "text", "path": "text",
         **dict.fromkeys(theorem1.BOOLEAN_COLUMNS, "true, false or empty"),
         **dict.fromkeys(theorem1.TEXT_COLUMNS, "text")}


def drawn_columns(header: list[str]) -> set[str]:
    """The columns between ``seed`` and ``status``: a row's drawn values (and a search's robustness), text here."""
    if not {"seed", "status"} <= set(header):
        return set()
    return set(header[header.index("seed") + 1:header.index("status")])


def malformed(header: list[str], cells_: list[str], varied: set[str]) -> str | None:
    """The first column of a row whose cell is not of its kind's form (``FORMS``), as "column (kind)"; None if
    every cell is. ``varied`` names the drawn columns, which are text here."""
    for column, cell in zip(header, cells_):
        kind = "text" if column in varied else KINDS.get(column, "a number")
        if kind == "status":
            if cell not in STATUSES:
                return f"{column} (one of {', '.join(STATUSES)})"
        elif kind != "text" and not FORMS[kind].fullmatch(cell):
            return f"{column} ({kind})"
    return None


def columns(camp: Campaign) -> list[str]:
    """The table's header: sample, seed, one column per varied key (vectors as key[j]), status, metrics."""
    varied = []
    for key, size in camp.sizes().items():
        varied += [key] if size is None else [f"{key}[{j}]" for j in range(size)]
    metrics = [m for m in METRICS if camp.dim == 3 or m != "max_abs_roll_deg"]  # roll: spatial vehicles
    reqs = [f"{REQUIREMENT}{name}" for name in camp.base.get("requirements", {})]
    return ["sample", "seed", *varied, "status", "message", *metrics, *reqs, CHECKSUM, "wall_time_s"]


def checksum(c: list[str], header: list[str]) -> str:
    """The row's CRC-32 over every cell but its own and the measured wall time, as 8 hex digits."""
    body = "\x1f".join(v for k, v in zip(header, c) if k not in (CHECKSUM, "wall_time_s"))
    return f"{zlib.crc32(body.encode()):08x}"


def fmt(value) -> str:
    """A value as table text that reads back to the same value."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(value) else repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, str):
        return value
    return json.dumps(value)


def cells(row: dict, camp: Campaign, header: list[str]) -> list[str]:
    """The row as the header's cells (a vector value spread over key[0], key[1], ...)."""
    flat = dict(row)
    for key, size in camp.sizes().items():
        if size is not None and key in row:
            value = row[key]
            parts = value if isinstance(value, list) and len(value) == size else [value] + [None] * (size - 1)
            flat.update({f"{key}[{j}]": v for j, v in enumerate(parts)})
    return [fmt(flat.get(c)) for c in header]


def _line(values: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def theorem1_disagrees(header: list[str], c: list[str]) -> bool:
    """Whether a row's Theorem 1 cells contradict each other, as no run's record does (``Verdict.record``): for
    each check, ``holds`` is false exactly when ``margin_min < -SLACK``, exactly when its ``robustness`` is < 0
    (``robustness_term`` never changes the margin's sign: ``fl(margin + SLACK) < 0`` iff ``margin < -SLACK``);
    and ``theorem1.holds`` is what ``certified``, the two checks and ``bounded`` make it. A search reads a
    row's robustness cells alone: a row read back that says a check held with robustness -1 would falsify it."""
    def cell(name):
        return c[header.index(name)] if name in header else ""

    checks = []
    for check in ("error_bound", "decay"):
        holds = cell(f"theorem1.{check}.holds")
        for name, broken in (("robustness", lambda x: x < 0), ("margin_min", lambda x: x < -theorem1.SLACK)):
            value = cell(f"theorem1.{check}.{name}")
            if holds and value and (holds == "false") != broken(float(value)):
                return True
        checks.append(holds)
    certified, overall = cell("theorem1.certified"), cell("theorem1.holds")
    if not certified or "theorem1.holds" not in header:
        return False
    checks.append(cell("theorem1.bounded"))
    expected = "" if certified == "false" else "false" if "false" in checks else "" if "" in checks else "true"
    return overall != expected


class Store:
    """The table of one campaign directory."""

    #: The table's file name in the directory.
    rows_file = ROWS

    def __init__(self, directory: Path, camp: Campaign):
        self.dir, self.camp = Path(directory), camp
        self.header = self.columns(camp)
        self.rows: dict[int, list[str]] = {}  # sample -> cells: scalars only, no per-sample log
        self._status = self.header.index("status")
        self._varied = drawn_columns(self.header)
        self.counts = dict.fromkeys(STATUSES, 0)  # rows so far by status, kept as rows arrive (the progress bar)
        self.dropped: dict[str, int] = {}  # what resume would not trust: reason -> count

    def start(self) -> None:
        """A new table: the header alone."""
        files.write(self.dir, self.rows_file, _line(self.header))
        files.write(self.dir, TRACES_LOG, b"")

    def resume(self) -> set[int]:
        """Read what an earlier, interrupted run of this campaign wrote; returns the finished samples.

        Rows whose status is in ``RETRIED`` are left out, so their samples run again; so is every row
        or trace that fails validation (the module docstring), each counted in ``self.dropped``."""
        from ...errors import ConfigError

        def cannot(path, exc):
            return ConfigError("--resume", f"cannot read {path} ({getattr(exc, 'strerror', None) or exc}); start "
                                           "the campaign anew with --force")

        path = self.dir / self.rows_file
        try:  # the one reader: a FIFO or a link in its place is refused, never waited on or followed
            text = files.read_bytes(self.dir, self.rows_file).decode("utf-8")
            lines = list(csv.reader(io.StringIO(text[:text.rfind("\n") + 1])))  # a line cut short: dropped
        except (OSError, ValueError, csv.Error) as exc:
            raise cannot(path, exc) from None
        if not lines or lines[0] != self.header:
            raise ConfigError("--resume", f"{path} does not have this campaign's columns; start it anew with --force")
        found: dict[int, list[str]] = {}
        conflicting: set[int] = set()
        for c in lines[1:]:
            why = self._invalid(c)
            if why is not None:
                self.dropped[why] = self.dropped.get(why, 0) + 1
            elif c[self._status] not in RETRIED and found.setdefault(int(c[0]), c)[:-1] != c[:-1]:
                conflicting.add(int(c[0]))  # two copies that disagree (but in the measured wall time)
        for i in conflicting:
            del found[i]
            self.dropped["copies of one sample that disagree"] = self.dropped.get(
                "copies of one sample that disagree", 0) + 1
        try:
            samples, data, bad = read_trace_log(self.dir / TRACES_LOG)
        except ValueError as exc:
            raise cannot(self.dir / TRACES_LOG, exc) from None
        if bad:
            self.dropped["trace records whose checksum fails"] = bad
        traced = set(samples.tolist())
        for i, c in sorted(found.items()):
            if c[self._status] in TRACED and i not in traced:
                self.dropped["rows whose trace is missing or damaged"] = self.dropped.get(
                    "rows whose trace is missing or damaged", 0) + 1
                continue
            self._put(i, c)
        keep = np.isin(samples, np.fromiter(self.rows, np.int64, len(self.rows)))
        files.write(self.dir, TRACES_LOG, b"".join(_record(int(i), d) for i, d in zip(samples[keep], data[keep])))
        files.write(self.dir, self.rows_file, _line(self.header) + "".join(_line(self.rows[i]) for i in sorted(self.rows)))
        return set(self.rows)

    columns = staticmethod(columns)

    def _invalid(self, c: list[str]) -> str | None:
        """Why a row read back cannot be trusted, or None."""
        if len(c) != len(self.header):
            return "rows with the wrong number of cells"
        if c[self.header.index(CHECKSUM)] != checksum(c, self.header):
            return "rows whose checksum fails"
        try:
            i = int(c[0])
        except ValueError:
            return "rows whose sample is not a number"
        if not 0 <= i < self.camp.total:
            return f"rows for samples outside 0..{self.camp.total - 1}"
        if c[self._status] not in STATUSES:
            return "rows with an unknown status"
        if malformed(self.header, c, self._varied) is not None:
            return "rows with a cell not of its column's form"
        if theorem1_disagrees(self.header, c):
            return "rows whose Theorem 1 cells disagree with each other"
        return self._foreign(i, c)

    def _foreign(self, i: int, c: list[str]) -> str | None:
        """Why row ``c`` is not sample ``i`` of this campaign (its seed and draws), or None."""
        from .worker import _head

        head = cells(_head(self.camp, i)[1], self.camp, self.header)[:self._status]
        if c[:self._status] != head:
            return "rows whose seed or drawn values are not this campaign's"
        return None

    def _put(self, sample: int, c: list[str]) -> None:
        if sample in self.rows:
            self.counts[self.rows[sample][self._status]] -= 1
        self.rows[sample] = c
        self.counts[c[self._status]] = self.counts.get(c[self._status], 0) + 1

    def counts_of(self, samples) -> dict[str, int]:
        """Status counts of the rows of ``samples`` alone: what a search used. A resumed search's table can
        hold rows it never asks for again (a generation cut short when a worker died), which ``counts``,
        the table's own, still holds."""
        out = dict.fromkeys(STATUSES, 0)
        for i in set(samples):
            if i in self.rows:
                status = self.rows[i][self._status]
                out[status] = out.get(status, 0) + 1
        return out

    def append(self, out: Outcome) -> None:
        """Add one finished sample, flushed to disk before returning."""
        c = cells(out.row, self.camp, self.header)
        c[self.header.index(CHECKSUM)] = checksum(c, self.header)
        self._put(out.sample, c)
        # The trace first, the row last: a row on disk is the sample's commit, so a crash between the
        # two leaves a trace without a row (ignored, and rewritten when resume reruns the sample).
        for name, data in ((TRACES_LOG, None if out.trace is None else _record(out.sample, out.trace)),
                           (self.rows_file, _line(c).encode())):
            if data is None:
                continue
            files.append(self.dir, name, data)

    def finish(self) -> None:
        """runs.csv sorted by sample, and traces.npz (sample, t, e, V3) sorted likewise."""
        body = "".join(_line(self.rows[i]) for i in sorted(self.rows))
        files.write(self.dir, self.rows_file, _line(self.header) + body)
        samples, data, _ = read_trace_log(self.dir / TRACES_LOG)
        committed = np.isin(samples, np.fromiter(self.rows, np.int64, len(self.rows)))
        samples, data = samples[committed], data[committed]
        order = np.argsort(samples, kind="stable")
        with files.opened(self.dir, TRACES) as f:
            np.savez_compressed(f, sample=samples[order], t=data[order, 0], e=data[order, 1], V3=data[order, 2])


def _record(sample: int, trace) -> bytes:
    body = np.int64(sample).tobytes() + np.ascontiguousarray(trace, np.float32).tobytes()
    return body + np.uint32(zlib.crc32(body)).tobytes()


def read_trace_log(path: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(samples, traces of shape (n, 3, TRACE_POINTS), records dropped) from ``traces.bin`` (none if absent).

    A record whose checksum fails is dropped, as is a tail cut short; the last of duplicates wins.
    ValueError (one line) for a link, a FIFO or a device in its place (``files.read_bytes``)."""
    try:
        raw = files.read_bytes(path.parent, path.name)
    except FileNotFoundError:
        raw = b""
    n = len(raw) // _RECORD
    samples = np.empty(n, np.int64)
    data = np.empty((n, 3, TRACE_POINTS), np.float32)
    good = np.zeros(n, bool)
    for k in range(n):
        rec = raw[k * _RECORD:(k + 1) * _RECORD]
        good[k] = np.frombuffer(rec[_BODY:], np.uint32)[0] == zlib.crc32(rec[:_BODY])
        samples[k] = np.frombuffer(rec[:8], np.int64)[0]
        data[k] = np.frombuffer(rec[8:_BODY], np.float32).reshape(3, TRACE_POINTS)
    last = {int(s): k for k, s in enumerate(samples) if good[k]}
    keep = np.array(sorted(last.values()), dtype=np.int64)
    return samples[keep], data[keep], int(n - good.sum())


def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and rows of a runs.csv, as text (read by ``files.read_bytes``: no link, no FIFO).

    Raises
    ------
    ConfigError
        Naming the row and column of the first cell not of its column's form (``malformed``): the figures
        and the report would read it as a number.
    """
    from ...errors import ConfigError

    reader = csv.reader(io.StringIO(files.read_bytes(path.parent, path.name).decode("utf-8"), newline=""))
    header = next(reader)
    rows = [r for r in reader if len(r) == len(header)]
    varied = drawn_columns(header)
    for n, r in enumerate(rows, 2):
        wrong = malformed(header, r, varied)
        if wrong is not None:
            raise ConfigError(f"{path}: line {n}", f"its {wrong.replace(' (', ' must be ', 1)[:-1]}, as mjtrack "
                                                   "writes it; rerun the campaign with --force")
    return header, [dict(zip(header, r)) for r in rows]
