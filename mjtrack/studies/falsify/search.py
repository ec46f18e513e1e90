"""A falsification's trials: ask the optimizer for a generation, run it on the campaign's executors, tell it.

Each trial minimises the objective's robustness (< 0 is a violation) and stops at the first
violation, in ask order, or at its budget. A generation always runs whole, so the table holds the
same rows for any worker count; ``simulations`` counts, as a one-at-a-time tool would, the runs up
to and including the first violation, and ``simulated`` those that ran. Rows go to
``evaluations.csv`` as they finish (a campaign store, ``mjtrack.studies.campaign.store``). ``--resume``
replays every trial from its seed: a row on disk whose drawn values are the ones asked for is
taken instead of a simulation, so an interrupted and resumed falsification tells its optimizers the
same numbers in the same order as an uninterrupted one, and ends with the same result.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

from ...support import _signals
from ...verdict import statuses
from ..campaign import Session, _Bar, open_session
from ..campaign.store import Store, cells
from ..campaign.worker import REQUIREMENT
from ...outputs import files
from ...outputs.rundir import OutputError
from ...outputs.summary import write_summary
from .optimizers import NO_ROBUSTNESS, make
from .spec import Falsification

RESULT, EVALUATIONS, WITNESSES = "falsify.json", "evaluations.csv", "witnesses"
FIGURES = ("robustness.png", "witness_error.png")
#: The robustness column of evaluations.csv: the objective's, for that row.
ROBUSTNESS = "robustness"


def robustness(objective: str, row: dict) -> float:
    """The objective's robustness in a row: NaN where the run has none (``mjtrack.verdict.statuses.value``).

    Theorem 1's checks: the verdict's ``robustness``, the smallest (margin + slack) / min(1, lambda t)
    over t > 0 (``mjtrack.verdict.theorem1.robustness_term``), < 0 exactly where the verdict says the check
    fails. A requirement: its robustness as rtamt gives it."""
    column = f"{objective}.robustness" if objective.startswith("theorem1.") else f"{REQUIREMENT}{objective}"
    return statuses.value(row, column)  # NaN for a run that is not judged: an error is not a violation


class EvaluationStore(Store):
    """evaluations.csv: a campaign table whose rows also say their trial, generation and robustness.

    A row's drawn values are the optimizer's, not the campaign's draws: ``--resume`` keeps every row
    whose checksum holds, and the replay (``search``) takes one only where its values are the ones
    asked for."""

    rows_file = EVALUATIONS
    #: The columns that say where in the search a row is, after ``sample``.
    where = ("trial", "generation")

    @classmethod
    def columns(cls, camp) -> list[str]:
        from ..campaign.store import columns

        c = columns(camp)
        c = [c[0], *cls.where, *c[1:]]
        c.insert(c.index("status"), ROBUSTNESS)
        return c

    def _foreign(self, i: int, c: list[str]) -> str | None:
        return None

    def robustness_of(self, sample: int, objective: str) -> float:
        """The objective's robustness in ``sample``'s row, from its status and the verdict's own cells
        (``robustness``), never from the row's ``robustness`` cell: a row read back on ``--resume`` is text
        a user could have written, and an error or a timeout is never a violation whatever it says."""
        return robustness(objective, dict(zip(self.header, self.rows[sample])))


def _bad_table(exc: OSError, out: Path) -> OutputError:
    return OutputError(f"could not write to {out} ({exc.strerror or exc}); the simulations finished before are in "
                       f"{out / EVALUATIONS}: free the space and add --resume")


class _Trial:
    """One trial's bookkeeping: its best row, its first violation, its best-so-far curve."""

    def __init__(self, k: int):
        self.k, self.used, self.first, self.best, self.best_at, self.curve = k, 0, None, math.inf, None, []
        self.samples = []
        self.not_reproduced = None  # why its witness's rerun is not its row (``_write_outputs``), if it is not

    def seen(self, sample: int, r: float) -> None:
        self.used += 1
        self.samples.append(sample)
        if r < self.best:  # strictly: the first of equal robustness is the witness
            self.best, self.best_at = r, sample
        if self.first is None and r < 0:
            self.first = self.used
        self.curve.append(self.best)


def search(f: Falsification, ses: Session, bar: _Bar) -> list[_Trial]:
    """Run every trial to its first violation or its budget; returns each trial's record."""
    store, header = ses.store, ses.store.header
    varied = slice(header.index("seed") + 1, header.index(ROBUSTNESS))
    camp = f.camp
    trials = []
    for k in range(f.trials):
        opt = make(f.optimizer, f.space.dim, f.population, camp.seed, k, nominal=f.nominal)
        trial = _Trial(k)
        gen = 0
        while trial.used < f.budget and trial.first is None:
            xs = opt.ask()
            n = min(len(xs), f.budget - trial.used)
            tasks = [(f.sample(k, trial.used + j), f.space.values(xs[j])) for j in range(n)]
            todo = []
            for i, values in tasks:
                old = store.rows.get(i)
                want = cells({"sample": i, **values}, camp, header)[varied]
                if old is None or old[varied] != want:
                    todo.append((i, values))

            def on_done(out, gen=gen, k=k):
                out.row.update(trial=k, generation=gen)
                out.row[ROBUSTNESS] = robustness(f.objective, out.row)
                with _signals.deferred():  # an interrupt waits until the row is on disk
                    store.append(out)
                    bar.update()

            ses.executor.run(todo, on_done)
            rs = [store.robustness_of(i, f.objective) for i, _ in tasks]
            for (i, _), r in zip(tasks, rs):
                trial.seen(i, r if math.isfinite(r) else math.inf)
            if n == len(xs) and trial.first is None and trial.used < f.budget:
                opt.tell(xs, [r if math.isfinite(r) else NO_ROBUSTNESS for r in rs])
            gen += 1
        trials.append(trial)
    return trials


def _row(ses: Session, sample: int) -> dict:
    return dict(zip(ses.store.header, ses.store.rows[sample]))


def witness_text(f: Falsification, trial: _Trial, ses: Session) -> tuple[str, dict]:
    """The witness scenario of ``trial`` (its first violation, else its smallest robustness) as TOML, and its raw dict."""
    from ...inputs import scenario as scenario_mod
    from ..campaign.sample import scenario_for

    row = _row(ses, trial.best_at)
    raw, _, _ = scenario_for(f.camp, trial.best_at, row_values(f.camp, row))
    raw["name"] = f"{f.camp.name}-trial{trial.k}"
    plant = "" if f.camp.plant == "mujoco" else f" --plant {f.camp.plant}"
    verdict = "violates" if trial.first is not None else "comes nearest to violating"
    head = (f"# Falsification {f.camp.name!r}, trial {trial.k}: the run that {verdict} {f.objective}\n"
            f"# (robustness {row[ROBUSTNESS] or 'none'}, simulation {trial.best_at - trial.k * f.budget + 1} of "
            f"the trial). Rerun it: mjtrack run THIS_FILE --out DIR{plant}\n")
    return head + scenario_mod.dumps(raw), raw


def row_values(camp, row: dict) -> dict:
    """The drawn (or searched) values of a table row, key -> value (a vector key's cells gathered), as the
    scenario takes them: what ``scenario_for`` needs to rebuild the row's run."""
    values = {}
    for key, size in camp.sizes().items():
        parts = [row[key]] if size is None else [row[f"{key}[{j}]"] for j in range(size)]
        parsed = [_parse_cell(p) for p in parts]
        values[key] = parsed[0] if size is None else parsed
    return values


def _parse_cell(text: str):
    import json

    if text == "":
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text  # a string choice


def summarize(f: Falsification, trials: list[_Trial], ses: Session) -> dict:
    """falsify.json: each trial, and ARCH-COMP's numbers over them."""
    per = []
    for t in trials:
        row = _row(ses, t.best_at) if t.best_at is not None else {}
        per.append({"trial": t.k, "falsified": t.first is not None,
                    "simulations": t.first if t.first is not None else t.used, "simulated": t.used,
                    "robustness_min": None if not math.isfinite(t.best) else t.best,
                    "sample": t.best_at, "status": row.get("status"),
                    "values": {k: _parse_cell(row[k]) for k in ses.store.header[ses.store.header.index("seed") + 1:
                                                                   ses.store.header.index(ROBUSTNESS)]} if row else None,
                    "witness": f"{WITNESSES}/trial{t.k}.toml" if t.best_at is not None else None,
                    **({"not_reproduced": t.not_reproduced} if t.not_reproduced else {})})
    wins = [p["simulations"] for p in per if p["falsified"]]
    finite = [p for p in per if p["robustness_min"] is not None]
    worst = min(finite, key=lambda p: p["robustness_min"], default=None)
    counts = ses.store.counts_of(i for t in trials for i in t.samples)  # the rows the trials used, not stale ones
    return {"falsification": f.camp.name, "scenario": f.camp.scenario, "objective": f.objective,
            "optimizer": f.optimizer, "budget": f.budget, "trials": f.trials, "population": f.population,
            "search_dimension": f.space.dim, "plant": f.camp.plant, "seed": f.camp.seed,
            "falsification_rate": len(wins) / f.trials,
            "falsified_trials": len(wins),
            "simulations_mean": statistics.fmean(wins) if wins else None,
            "simulations_median": statistics.median(wins) if wins else None,
            "robustness_min": None if worst is None else worst["robustness_min"],
            "worst_trial": None if worst is None else worst["trial"],
            "simulated": sum(p["simulated"] for p in per), "status_counts": counts,
            "per_trial": per, "provenance": ses.meta.get("provenance")}


def run(f: Falsification, out_arg: str, workers: int | None = None, scheduler: str | None = None,
        resume: bool = False, force: bool = False, quiet: bool = False, figures: bool = True,
        report: bool = True) -> dict:
    """Run (or resume) a falsification into ``out_arg``; returns the record written as falsify.json."""
    result = run_session(f.camp, out_arg, kind="falsify", store_type=EvaluationStore,
                         search=lambda ses, bar: search(f, ses, bar),
                         outputs=lambda ses, trials: _write_outputs(f, trials, ses, figures), result_file=RESULT,
                         workers=workers, scheduler=scheduler, resume=resume, force=force, quiet=quiet)
    if report:
        from ...outputs import report as report_page

        report_page.write(Path(out_arg), "falsify")
    return result


def run_session(camp, out_arg: str, *, kind: str, store_type: type, search, outputs,
                result_file: str, workers: int | None, scheduler: str | None, resume: bool, force: bool,
                quiet: bool) -> dict:
    """A search's directory from start to end: ``search(ses, bar)`` on an open session, then, once it finished,
    ``outputs(ses, found)`` (the record, with the files it writes) inside the session's close, and the record
    written as ``result_file`` with the session's wall time. ``mjtrack falsify`` and ``mjtrack margins`` both
    run here: an interrupt or a full disk leaves the table whole and resumable, and no record."""
    ses = open_session(camp, out_arg, workers=workers, scheduler=scheduler, resume=resume, keep_logs=False,
                       force=force, kind=kind, store_type=store_type)
    bar = _Bar(camp, len(ses.done), ses.store, quiet)
    finished, found, result = False, None, None
    try:
        t_loop = time.perf_counter()
        found = search(ses, bar)
        ses.meta["loop_wall_time_s"] = time.perf_counter() - t_loop  # the search alone (benchmarks read it)
        finished = True
    except OSError as exc:
        raise _bad_table(exc, ses.out) from None
    finally:
        with _signals.deferred():
            bar.close()

            def then():
                nonlocal result
                result = outputs(ses, found)

            try:
                ses.close(then=then if finished else None)
            except OSError as exc:
                if finished:
                    raise _bad_table(exc, ses.out) from None
    result["wall_time_s"] = ses.meta["wall_time_s"]
    write_summary(ses.out, result_file, result)
    return result


def _write_outputs(f: Falsification, trials: list[_Trial], ses: Session, figures: bool) -> dict:
    from ..campaign.worker import simulate

    result = summarize(f, trials, ses)
    files.makedirs(ses.out, WITNESSES)
    worst = result["worst_trial"]
    for t in trials:
        if t.best_at is None:
            continue
        text, raw = witness_text(f, t, ses)
        files.write(ses.out, f"{WITNESSES}/trial{t.k}.toml", text)
        if t.k == worst:  # rerun here: the figure's trace, and the proof that the witness reproduces
            setup, res, summary = simulate(raw, plant=f.camp.plant)
            again = robustness(f.objective, _flat(summary))
            same = again == t.best or (math.isnan(again) and math.isinf(t.best))
            if not same and t.first is not None:
                # Its row is not what its run gives (a table edited, or another machine's numbers): the trial
                # falsifies nothing on it, and the record's counts are made again without it.
                t.first = None
                t.not_reproduced = (f"its witness, sample {t.best_at}, reran to robustness {again!r}, not its row's "
                                    f"{t.best!r}: not counted as falsified")
                result = summarize(f, trials, ses)
            result["worst_rerun"] = {"trial": t.k, "robustness": None if math.isnan(again) else again,
                                     "bit_identical": same}
            if figures:
                from .figures import draw

                draw(ses.out, f, trials, res, summary)
    return result  # written by run, once the session's wall time (these outputs included) is known


def _flat(summary: dict) -> dict:
    """A run's summary as the row keys ``robustness`` reads."""
    from ...verdict import theorem1

    return {"status": summary["status"], **theorem1.flatten(summary["theorem1"]),
            **{f"{REQUIREMENT}{k}": v for k, v in summary["requirements"].items()}}


def describe(result: dict) -> str:
    """One line: the falsification rate, the simulations it took, the smallest robustness."""
    rate = f"{result['falsified_trials']} of {result['trials']} trials falsified {result['objective']}"
    took = ("" if result["simulations_mean"] is None else
            f" in {result['simulations_mean']:.3g} simulations on average (median {result['simulations_median']:g})")
    rmin = result["robustness_min"]
    worst = ("no run had a robustness (see status_counts)" if rmin is None else
             f"smallest robustness {rmin:.4g} (trial {result['worst_trial']})")
    return f"{result['falsification']} ({result['optimizer']}, budget {result['budget']}): {rate}{took}; {worst}"

