"""Requirements in signal temporal logic (STL) over a run's log, and their robustness.

A scenario or campaign declares them by name::

    [requirements]
    settles = "eventually[0:60] always[0:40] (err <= 0.5)"
    effort  = "always (abs(u2[0]) <= 20000)"

Each is judged by its quantitative semantics (robustness): > 0 satisfied, < 0 violated, in the
signal's units, at t = 0. The monitor is rtamt's dense-time offline interpreter (pure Python, on
PyPI): it reads the log's rows (``output.log_rate``, 50 Hz by default, plus the last row) as a
piecewise-linear signal, so time bounds are in seconds and need not fall on the log's grid. Theorem
1's own checks are not formulas: they fold every physics and control step in the compiled loop
(``mjtrack.verdict.theorem1``), and falsification reads them as the built-in objectives ``BUILTIN``.

The signals, for a vehicle of dimension n (2 planar, 3 spatial):

- ``err``: ||p - p_d|| (m); ``e[j]``: its body-frame components e = R'(p - p_d), j < n (eq. 3);
- ``u1``: the thrust; ``u2[j]``: the torques, one per actuated rotation;
- ``ctrl[j]`` or ``ctrl_<name>``: each actuator's command, by index or by its MJCF name;
- ``V3``: the law's Lyapunov function (9), ``envelope``: Theorem 1's bound on ``err``
  (``mjtrack.verdict.theorem1``), both for the paper's law only (else the requirement is None);
- ``roll``, ``pitch`` (rad): spatial vehicles only; ``yaw`` (rad) for every vehicle.

A formula that does not parse, is several (one a line), names a signal this vehicle has not, has a
time window that runs backwards or starts before 0, or cannot be evaluated on any trace of its
signals (rtamt's dense-time
monitor has no ``prev``, ``next``, ``rise`` or ``fall``; ``err / 0`` divides by zero) is a ConfigError
naming ``requirements.<name>``, before the run: each is evaluated on small synthetic traces first.

A requirement is None, undecided, never satisfied nor violated, when the log cannot decide it: its
signals are not all finite (``envelope`` or ``V3`` without the paper's law, a log that left the number
line), its time windows reach past the logged span (``always[10:20]`` on a 1 s run, or a run that
stopped early: rtamt would extrapolate the last sample), or its evaluation fails on this log's values
(``err / u1`` where u1 is 0). ``evaluate`` can say why for each.
"""

from __future__ import annotations

import contextlib
import io

import logging
import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["BUILTIN", "Requirement", "evaluate", "parse_table", "reach", "signals"]

#: Theorem 1's checks as objectives: the verdict's robustness of each, < 0 exactly where the verdict
#: says the check fails (``mjtrack.verdict.theorem1.robustness_term``).
BUILTIN = ("theorem1.error_bound", "theorem1.decay")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_INDEXED = re.compile(r"\b([A-Za-z][A-Za-z0-9_]*)\[\s*(\d+)\s*\]")
_VAR_PREFIX = "s_"  # rtamt's identifiers: s_<signal>, with an index as __j, so no name meets its keywords


def signals(dim: int, actuators: tuple[str, ...], n_u2: int) -> dict[str, str]:
    """The signals a formula may name for this vehicle: user name -> log column (or a derived name)."""
    axes = "xyz"[:dim]
    out = {"err": "err", **{f"e[{j}]": f"e_{a}" for j, a in enumerate(axes)}, "u1": "u1",
           **{f"u2[{j}]": f"u2_{j}" for j in range(n_u2)},
           **{f"ctrl[{j}]": f"ctrl_{a}" for j, a in enumerate(actuators)},
           **{f"ctrl_{a}": f"ctrl_{a}" for a in actuators if _NAME.match(f"ctrl_{a}")},
           "V3": "V3", "envelope": "envelope", "yaw": "yaw"}
    if dim == 3:
        out.update(roll="roll", pitch="pitch")
    return out


def _rtamt():
    """rtamt, importable on Python 3.13 too: its generated antlr parsers import ``typing.io``, which 3.13
    removed (it only ever re-exported ``typing.TextIO``)."""
    import sys
    import types
    import typing

    if "typing.io" not in sys.modules and sys.version_info >= (3, 13):
        sys.modules["typing.io"] = types.SimpleNamespace(TextIO=typing.TextIO)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the same typing.io import, on 3.11 and 3.12
        import rtamt
    return rtamt


def _rtamt_name(user: str) -> str:
    m = re.fullmatch(r"([A-Za-z][A-Za-z0-9_]*)\[(\d+)\]", user)
    return _VAR_PREFIX + (f"{m[1]}__{m[2]}" if m else user)


def _translate(formula: str, known: dict[str, str]) -> tuple[str, list[str]]:
    """The formula in rtamt's identifiers, and the signal names it uses, known or not (first use first).

    ``u2[0]`` becomes ``s_u2__0`` and ``err`` ``s_err``; any other bare name is left to rtamt, which
    reads a keyword as one and anything else as a free variable (an unknown signal, below)."""
    used: list[str] = []

    def indexed(m):
        name = f"{m[1]}[{int(m[2])}]"
        used.append(name)
        return _rtamt_name(name)

    text = _INDEXED.sub(indexed, formula)
    made = set(map(_rtamt_name, used))

    def bare(m):
        if m[1] in known:
            used.append(m[1])
            return _rtamt_name(m[1])
        return m[1]

    text = re.sub(r"(?<![\w.])([A-Za-z][A-Za-z0-9_]*)\b", lambda m: m[1] if m[1] in made else bare(m), text)
    return text, list(dict.fromkeys(used))


@dataclass(frozen=True)
class Requirement:
    """One named STL requirement, checked against a vehicle's signals.

    Attributes
    ----------
    name : str
        Its key in ``[requirements]``: the column ``requirements.<name>`` of runs.csv.
    formula : str
        As the file gives it.
    signals : tuple of str
        The signals it names (``signals()``'s keys).
    text : str
        The formula in rtamt's identifiers.
    """

    name: str
    formula: str
    signals: tuple[str, ...]
    text: str

    def spec(self):
        """A parsed rtamt monitor (made anew for each evaluation: it keeps state)."""
        spec = _rtamt().StlDenseTimeOfflineSpecification()
        for s in self.signals:
            spec.declare_var(_rtamt_name(s), "float")
        spec.spec = self.text
        previous = logging.root.manager.disable
        logging.disable(logging.WARNING)  # rtamt logs each undeclared name; _parse names it in its error
        try:
            spec.parse()
        finally:
            logging.disable(previous)
        return spec


#: rtamt's temporal nodes by class name: those whose window lies ahead of the time they are judged at, and
#: those whose window lies behind it; a node without an interval ranges over all the data on its side.
_FUTURE = {"TimedAlways", "TimedEventually", "TimedUntil", "TimedPrecedes", "Always", "Eventually", "Until"}
_PAST = {"TimedOnce", "TimedHistorically", "TimedSince", "Once", "Historically", "Since"}
#: Relative slack on the logged span: a window's end given as 1.0 meets a last row logged at 0.9999999999.
_SPAN_TOL = 1e-9


def _window(node, ast) -> tuple[float, float] | None:
    """A timed node's [begin, end] in seconds, converted as rtamt's dense-time interpreter converts it."""
    if not hasattr(node, "begin_unit"):
        return None
    b_unit = node.begin_unit or node.end_unit or ast.unit
    e_unit = node.end_unit or b_unit
    try:
        return tuple(float(v) * ast.U[u] / ast.U["s"] for v, u in ((node.begin, b_unit), (node.end, e_unit)))
    except OverflowError:  # always[0:1e400] reads as an integer of 401 digits
        return float(node.begin) * ast.U[b_unit] / ast.U["s"], math.inf


def _windows(node, ast):
    """(node, its window) for every timed node under ``node``."""
    w = _window(node, ast)
    if w is not None:
        yield node, w
    for c in node.children:
        yield from _windows(c, ast)


def reach(spec, end: float) -> tuple[float, float]:
    """The span of time [lo, hi] (s) a parsed formula's value at t = 0 reads, on data that ends at ``end``.

    Only windows claim a span: ``always[10:20] p`` reads [10, 20] whatever the data, while ``always p``
    reads what there is, [0, end]. So ``always (eventually[0:1] p)`` reads [0, end + 1]: near the end,
    its eventually looks past the data.
    """
    def walk(node, lo, hi):
        name, w = type(node).__name__, _window(node, spec.ast)
        spans = [(lo, hi)] * len(node.children)
        if name in _FUTURE:
            spans = [(lo + w[0], hi + w[1]) if w else (lo, max(hi, end))] * len(node.children)
            if name in ("TimedUntil", "Until"):  # the left side holds from t to the right side's time
                spans[0] = (lo, hi + w[1]) if w else (lo, max(hi, end))
        elif name in _PAST:
            spans = [(lo - w[1], hi - w[0]) if w else (min(lo, 0.0), hi)] * len(node.children)
            if name in ("TimedSince", "Since"):
                spans[0] = (lo - w[1], hi) if w else (min(lo, 0.0), hi)
        got = [walk(c, *span) for c, span in zip(node.children, spans)]
        return min([lo, *(g[0] for g in got)]), max([hi, *(g[1] for g in got)])

    return walk(spec.ast.specs[0], 0.0, 0.0)


#: The synthetic traces a formula is tried on before the run, one value for every signal: a formula that
#: fails on every one of them fails whatever the log holds; one that fails on some is left to the data.
_TRIAL_VALUES = (1.0, 0.25, 3.0, -2.0)


def _run(spec, t: np.ndarray, data: dict) -> float:
    args = [[_rtamt_name(s), np.column_stack([t, x]).tolist()] for s, x in data.items()]
    if not args:  # a formula of constants: rtamt needs a time base
        spec.declare_var("s_t", "float")
        args = [["s_t", np.column_stack([t, t]).tolist()]]
    return float(spec.evaluate(*args)[0][1])


#: How far before t = 0 a formula may start reading and still be decided on some log: a microsecond, past the
#: round-off slack (``_SPAN_TOL`` of its span) of any log up to 1000 s, and shorter than any control period.
BEFORE_EVERY_LOG = 1e-6


def _check_decidable(key: str, req: "Requirement") -> None:
    """Refuse what the formula alone shows the log can never decide: a window that runs backwards or starts
    before 0, an operator rtamt's dense-time monitor cannot evaluate, a value no signal can make finite."""
    spec = req.spec()
    for node, (b, e) in _windows(spec.ast.specs[0], spec.ast):
        op = type(node).__name__.removeprefix("Timed").lower()
        if node.begin_unit and not node.end_unit:  # rtamt's interpreter fails on it (a KeyError '')
            raise ConfigError(key, f"the window of {op} gives a unit for its start only; give both ends one, "
                                   "e.g. [500ms:2s], or neither (seconds)")
        if b < 0 or b > e or not math.isfinite(e):
            raise ConfigError(key, f"the window [{b:g}:{e:g}] of {op} is not a span of time; expected "
                                   "[a:b] with 0 <= a <= b < inf (seconds)")
    lo, _ = reach(spec, 1.0)  # where it starts reading does not depend on the log's end, and every log starts at 0
    if lo < -BEFORE_EVERY_LOG:
        raise ConfigError(key, f"reads from t = {lo:g} s at t = 0, before any log starts (a past window: once, "
                               "historically, since); put it under a future window that waits for its span, e.g. "
                               "eventually[1:1] (once[0:1] p)")
    t = np.array([0.0, 0.5, 1.0])
    why = None
    for c in _TRIAL_VALUES:
        try:
            value = _run(req.spec(), t, {s: np.full(3, c) for s in req.signals})
        except Exception as exc:  # rtamt's RTAMTException, ZeroDivisionError, a math domain error
            why = why or " ".join(str(exc).replace("RTAMT Exception:", "").split())
            continue
        if math.isfinite(value):
            return
        why = why or f"its robustness is {value} (a constant past double precision, 1e999, is inf)"
    for u in req.signals:
        why = why.replace(_rtamt_name(u), u)
    raise ConfigError(key, f"cannot be evaluated on any log of its signals: {why[:160]}")


def _parse(key: str, formula, known: dict[str, str]) -> Requirement:
    if not isinstance(formula, str) or not formula.strip():
        raise ConfigError(key, f"expected an STL formula as a string, e.g. \"always (err <= 0.5)\", got {formula!r}")
    text, used = _translate(formula, known)
    bad = [u for u in used if u not in known]
    if bad:
        raise ConfigError(key, f"unknown signal {bad[0]!r} (this vehicle has: {', '.join(known)})")
    req = Requirement(key.split(".", 1)[1], formula, tuple(used), text)
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # antlr's console listener prints what rtamt then raises
            spec = req.spec()
    except KeyError as exc:  # rtamt's parser meets a name nobody declared: not one of this vehicle's signals
        raise ConfigError(key, f"unknown signal {exc.args[0]!r} (this vehicle has: {', '.join(known)})") from None
    except Exception as exc:  # rtamt raises its own RTAMTException (and antlr's) for a malformed formula
        why = " ".join(str(exc).replace("RTAMT Exception:", "").split()).split(" expecting ")[0]
        for u in used:
            why = why.replace(_rtamt_name(u), u)
        raise ConfigError(key, f"is not an STL formula rtamt reads: {why[:160]}") from None
    if len(spec.ast.specs) != 1:  # rtamt reads each line as a formula and returns the last one's value, while the
        # windows checked here and the span evaluate reads are the first one's
        raise ConfigError(key, f"is {len(spec.ast.specs)} STL formulas, one a line; a requirement is one formula "
                               "(join them with and, or give each its own name)")
    unknown = sorted(v for v in spec.free_vars if v not in set(map(_rtamt_name, used)))
    if unknown:
        raise ConfigError(key, f"unknown signal {unknown[0]!r} (this vehicle has: {', '.join(known)})")
    _check_decidable(key, req)
    return req


def parse_table(table, known: dict[str, str]) -> dict[str, Requirement]:
    """``[requirements]`` as name -> Requirement; ConfigError naming ``requirements.<name>`` on any fault."""
    if not isinstance(table, dict):
        raise ConfigError("requirements", f"expected a table of name = \"formula\", got {table!r}")
    out = {}
    for name, formula in table.items():
        key = f"requirements.{name}"
        if not _NAME.match(name):
            raise ConfigError(key, "a requirement's name is a letter, then letters, digits or _ (it names a column)")
        out[name] = _parse(key, formula, known)
    return out


def _series(result, theorem1: dict | None, column: str) -> np.ndarray:
    if column == "err":
        return result.position_error()
    if column == "envelope":
        from .theorem1 import envelope_of

        return envelope_of(theorem1, result.column("t"))
    return result.column(column)


def evaluate(reqs: dict[str, Requirement], result, theorem1: dict | None, known: dict[str, str],
             why: dict | None = None) -> dict:
    """Each requirement's robustness at t = 0 on ``result``'s log, None where the log cannot decide it.

    ``why``, given, receives name -> the reason of each undecided one. An evaluation that fails is
    undecided too: a run's results are never lost to a requirement.
    """
    if not reqs:
        return {}
    # the rows of the vehicle's own motion: after MuJoCo reset the state (or it left the number line) nothing
    # is, and a reset onto the target read "eventually (err <= 0.01)" as satisfied (pass 14)
    own = getattr(result, "own_rows", len(result.log))
    cut = own < len(result.log)
    t = result.column("t")[:own]
    out, why = {}, {} if why is None else why
    if not own:
        why.update(dict.fromkeys(reqs, "no row of the log is the vehicle's own motion"))
        return dict.fromkeys(reqs)
    for name, req in reqs.items():
        out[name] = None
        data = {s: _series(result, theorem1, known[s])[:own] for s in req.signals}
        # A non-finite sample is undecided, never a pass: rtamt skips NaN, and judging only the rows before
        # it would call "always (err <= 5)" satisfied on a run whose error left the number line.
        if not all(np.isfinite(x).all() for x in data.values()):
            why[name] = f"{', '.join(s for s, x in data.items() if not np.isfinite(x).all())} not finite on the log"
            continue
        spec = req.spec()
        lo, hi = reach(spec, float(t[-1]))
        tol = _SPAN_TOL * max(1.0, abs(float(t[-1])))
        if lo < t[0] - tol or hi > t[-1] + tol:  # rtamt would extrapolate the first or last sample
            why[name] = f"reads [{lo:g}, {hi:g}] s, the log spans [{t[0]:g}, {t[-1]:g}] s"
            continue
        if cut and hi >= t[-1] - tol:  # the motion went on past its last own row, unknown: no verdict reaches it
            why[name] = (f"reads to t = {hi:g} s, and t = {t[-1]:g} s is the vehicle's last own state (the run ended "
                         f"{result.status}; the next row is not its motion)")
            continue
        try:
            value = _run(spec, t, data)
        except Exception as exc:  # division by a signal that is 0 on this log, and the like
            why[name] = f"cannot be evaluated on this log: {' '.join(str(exc).split())[:120]}"
            continue
        if math.isfinite(value):
            out[name] = value
        else:
            why[name] = f"robustness {value}"
    return out
