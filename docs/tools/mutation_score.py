"""The mutation score of the verdict's and the tallies' modules, with cosmic-ray: run on demand, not in CI.

    pip install cosmic-ray
    python docs/tools/mutation_score.py levels           # one module (see MODULES)
    python docs/tools/mutation_score.py levels report    # several; "all" for every one

Each module is mutated by every cosmic-ray operator, one mutant at a time, and the tests that cover it are run
on each (``MODULES``): a mutant is killed when they fail. Where ``MODULES`` says so, only some functions' mutants
are run, or every k-th of them (the same ones on every run). It prints each module's score and its survivors
(``cr-report --show-pending``) and keeps the session (``--keep DIR``) for ``cr-html``. docs/mutation.md
publishes the score and explains every survivor.

Why cosmic-ray and not mutmut: mutmut 3 rewrites each function of a module into a trampoline that picks the
mutant at run time, and it leaves decorated functions out. The functions that fold Theorem 1's verdict
(``theorem1.py``'s ``@njit`` folds, ``loop.py``'s compiled template) are decorated, and numba could not compile
a trampoline anyway. cosmic-ray edits one source file, runs a command and restores the file, as
``docs/tools/mutate.py`` does: the compiled modules take their mutants like any other (each compiles cold).
cosmic-ray edits the files in place, so this runs it in a copy of the checkout, never in the checkout itself: a
run of mjtrack started meanwhile would import the mutant.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PYTEST = "python -m pytest -q -x -p no:cacheprovider"
#: name -> (the module, the tests that cover it, the cosmic-ray timeout per mutant in seconds, the functions
#: mutated (None: all), every k-th of their mutants kept). Each test selection is the narrowest that reaches the
#: logic of the functions mutated, so that a mutant costs one short pytest run (about 10 s on 2 cores, most of it
#: imports); docs/mutation.md says what each measurement leaves out and why.
MODULES = {
    # a margin level's outcome and the bracket along a path: every function, 1 in 4. The tests are the fast tier of
    # the three files that call this module (test_margins.py's config checks read stages_at_most through the budget).
    "levels": ("mjtrack/studies/margins/levels.py",
               "tests/test_tallies.py tests/test_statuses.py tests/test_margins.py -m 'not physics'", 120, None, 4),
    "statuses": ("mjtrack/verdict/statuses.py", "tests/test_tallies.py tests/test_statuses.py", 120, None, 1),
    # campaign.json's tallies: verdicts, requirement_counts, _outcomes, aggregate and the helpers they read. The
    # figures (write_figures: 624 of the module's 919 mutants, colours, sizes and labels of a picture) and the
    # read-back of a directory (_traces, replot, read_meta: their tests simulate a campaign) are left out. The
    # tallies' oracles are test_tallies.py's campaign tests and test_statuses.py's reader test; key_unit's test is
    # the one of test_campaign.py's fast tier that reads this module (the rest is of campaign files and draws).
    "report": ("mjtrack/studies/campaign/report.py", "tests/test_tallies.py "
               "tests/test_statuses.py::test_every_reader_counts_only_the_judged_rows "
               "tests/test_campaign.py::test_a_varied_keys_axis_says_its_unit "
               "-k 'not falsify and not trial and not witness and not margin'", 120,
               ("_num", "_stats", "verdicts", "_outcomes", "requirement_counts", "aggregate", "key_unit"), 2),
    # falsify.json, the search loop, the witnesses and the one line printed: every function but those of a session's
    # life (run, run_session, _bad_table: they open a directory, run its executor and fill a disk, in the physics
    # tier). The tests are those that call this module without a simulation.
    "search": ("mjtrack/studies/falsify/search.py", " ".join((
        "tests/test_tallies.py::test_a_trial_stops_at_its_first_robustness_below_zero_and_keeps_its_first_smallest",
        "tests/test_tallies.py::test_a_robustness_of_exactly_zero_or_minus_zero_is_not_a_violation",
        "tests/test_tallies.py::test_falsify_json_on_trials_of_every_kind",
        "tests/test_tallies.py::test_falsify_json_of_any_trials_is_the_oracles",
        "tests/test_tallies.py::test_the_worst_witness_is_rerun_on_the_falsifications_plant",
        "tests/test_falsify.py::test_theorem1s_robustness_is_the_verdicts",
        "tests/test_falsify.py::test_a_trial_counts_the_simulations_to_its_first_violation",
        "tests/test_falsify.py::test_the_falsify_line_of_a_search_without_a_violation_or_a_robustness",
        "tests/test_falsify.py::test_a_search_runs_each_trial_to_its_first_violation_and_a_resume_reruns_nothing",
        "tests/test_statuses.py::test_every_reader_counts_only_the_judged_rows",
        "tests/test_statuses.py::test_a_falsifications_counts_are_of_the_rows_its_trials_used")), 120,
        ("robustness", "_cell_float", "EvaluationStore", "columns", "_foreign", "__init__", "seen", "search", "_row",
         "witness_text", "row_values", "_parse_cell", "summarize", "_write_outputs", "_flat", "describe"), 8),
    # margins.json: summarize and what it calls of this module (a path's values, a level's outcome, worst run, smallest
    # robustness and runs). Left out: the search loop, the plan, the paths and rays, the witness files' text and the
    # printed line (their tests run a search, in the physics tier). The tests are test_tallies.py's margins tests.
    "margins": ("mjtrack/studies/margins/search.py", "tests/test_tallies.py -k margin", 120,
                ("summarize", "_value", "point_values", "tell", "outcome", "worst", "robustness_min"), 3),
    # the STL requirements: every function, 1 in 4. The tests are those that call this module on a log of their own
    # (a stub's columns, or test_verdict_oracle.py's one short run of every signal, hand-computed from its log) or
    # refuse a formula before a run; the campaign and falsification runs that also read it simulate, and add nothing
    # of this module's logic. test_requirements.py holds the tests written against the measurement's survivors
    # (docs/tools/survivors.py re-runs each).
    "requirements": ("mjtrack/verdict/requirements.py", " ".join((
        "tests/test_requirements.py",
        "tests/test_falsify.py::test_requirements_robustness_against_hand_computation",
        "tests/test_falsify.py::test_a_requirement_on_a_non_finite_log_is_undecided_never_satisfied",
        "tests/test_falsify.py::test_a_bad_formula_is_one_line_naming_its_key",
        "tests/test_hostile_inputs.py::test_a_window_is_undecided_exactly_when_it_reaches_past_the_data",
        "tests/test_hostile_inputs.py::test_an_operator_the_monitor_lacks_is_refused_up_front",
        "tests/test_hostile_inputs.py::test_the_issue_s_formulas_are_refused_before_the_run",
        "tests/test_hostile_inputs.py::test_a_division_only_the_data_makes_zero_is_undecided_not_a_crash",
        "tests/test_hostile_inputs.py::test_log_names_are_unique_for_every_shipped_vehicle",
        "tests/test_verdict_oracle.py::test_every_stl_signal_and_a_requirement_on_each_is_the_logs")), 120, None, 4),
    # summary.json's theorem1 record and what reads it: Verdict's record, flatten (runs.csv's columns), the bound and
    # the printed lines. Left out: the @njit folds (decay_update, error_update, _fold, envelope, robustness_term),
    # measured apart (below), and envelope_of (the STL signal, "envelope" below).
    # the @njit folds of Theorem 1's verdict, each mutant compiled cold: 1 in 10. Their oracles are the tests that
    # call them on exact sequences (test_theorem1.py's fast tier, test_verdict_oracle.py's envelope and time to
    # epsilon), the verdict's record read back with closed-form margins; the physics runs that also fold them add
    # nothing of the folds' logic.
    "folds": ("mjtrack/verdict/theorem1.py", "tests/test_theorem1.py tests/test_verdict_oracle.py -m 'not physics'", 300,
              ("envelope", "_fold", "robustness_term", "decay_update", "error_update"), 10),
    "theorem1": ("mjtrack/verdict/theorem1.py", "tests/test_theorem1.py tests/test_tallies.py -m 'not physics'", 300,
                 ("__init__", "record", "flatten", "_num", "clopper_pearson_upper", "_pct", "describe", "check",
                  "describe_campaign"), 6),
    # the STL signal "envelope" from a run's theorem1 record (requirements.py and the figures read it): every mutant
    # of envelope_of. Its oracle is test_theorem1.py's closed forms of it, on records whose squares are dyadic sums.
    "envelope": ("mjtrack/verdict/theorem1.py", "tests/test_theorem1.py -m 'not physics' -k envelope_signal", 300,
                 ("envelope_of",), 1),
    # the compiled loop's lines that feed the verdict (LINES): which state V3 and the damping are judged on, the
    # error folded at each step, the status that stops the run, V3(0) and its peak, the blow-up's record and the
    # largest error. Each mutant compiles the whole loop cold (a minute on 2 shared cores), so 1 in 8. The tests
    # are test_verdict_oracle.py's physics runs (every physics step logged, the verdict recomputed from the log).
    "loop": ("mjtrack/sim/loop.py", "tests/test_verdict_oracle.py -m physics", 600, ("advance",), 8),
}
#: name -> the line ranges of its functions that are mutated (none here: all their lines), each range given by the
#: text its first and last lines start with (stripped), so that it follows the lines as the file changes.
LINES = {
    "loop": (("if cfg[NOISE] != 0:  # the theorem is about the true state", "s[BLOW_SAT] = 1.0 if saturated"),
             ("if cfg[NOISE] != 0:  # info's error is the measured one", "err = info[error_at]"),
             ("if si[STATUS] == OK:", "error_update(verdict, t, err)"),
             ("if si[STATUS] != WARNED and err > s[MAX_ERR]:", "s[MAX_ERR] = err")),
}

CONFIG = """[cosmic-ray]
module-path = "{module}"
timeout = {timeout}
excluded-modules = []
test-command = "{command}"

[cosmic-ray.distributor]
name = "local"
"""


def lines(module: Path, ranges: tuple[tuple[str, str], ...] | None) -> list[tuple[int, int]] | None:
    """The 1-based (first, last) line numbers of ``ranges`` (``LINES``) in ``module``: each range's first line is the
    one line that starts with its first text, its last the first line after it that starts with its last text."""
    if ranges is None:
        return None
    text = [line.strip() for line in module.read_text().splitlines()]
    out = []
    for first, last in ranges:
        at = [i for i, line in enumerate(text) if line.startswith(first)]
        if len(at) != 1:
            raise SystemExit(f"{module}: {len(at)} lines start with {first!r}, not one")
        end = next((j for j in range(at[0], len(text)) if text[j].startswith(last)), None)
        if end is None:
            raise SystemExit(f"{module}: no line after {first!r} starts with {last!r}")
        out.append((at[0] + 1, end + 1))
    return out


def select(session: Path, only: tuple[str, ...] | None, every: int, rows: list[tuple[int, int]] | None = None) -> int:
    """Keep the mutants of the functions ``only`` (all if None) on the lines ``rows`` (all if None), and of those
    every ``every``-th, in the order of their place in the file (line, column, operator, occurrence): the same
    mutants on every run. Returns how many."""
    import sqlite3

    with sqlite3.connect(session) as db:
        specs = db.execute("SELECT job_id, definition_name, start_pos_row FROM mutation_specs ORDER BY start_pos_row, "
                           "start_pos_col, operator_name, occurrence").fetchall()
        mine = [job for job, where, row in specs if (only is None or where in only)
                and (rows is None or any(a <= row <= b for a, b in rows))]
        kept = set(mine[::every])
        drop = [(job,) for job, *_ in specs if job not in kept]
        db.executemany("DELETE FROM mutation_specs WHERE job_id = ?", drop)
        db.executemany("DELETE FROM work_items WHERE job_id = ?", drop)
    return len(kept)


def score(name: str, keep: Path | None) -> None:
    module, tests, timeout, only, every = MODULES[name]
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "mjtrack-mutation"
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(".git", "runs", "__pycache__", "*.egg-info",
                                                                   ".hypothesis", ".benchmarks"))
        # the copy's mjtrack, not the installed checkout's; numba's caches in the copy (each mutant has its own)
        env = {**os.environ, "PYTHONPATH": str(copy), "XDG_CACHE_HOME": str(copy / ".cache")}
        config, session = copy / "cosmic-ray.toml", copy / f"{name}.sqlite"
        config.write_text(CONFIG.format(module=module, timeout=float(timeout),
                                        command=f"{PYTEST} {tests}".replace('"', '\\"')))

        def cr(*args: str) -> str:
            r = subprocess.run(list(args), cwd=copy, env=env, capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(f"{' '.join(args)} failed:\n{r.stdout}\n{r.stderr}")
            return r.stdout

        cr("cosmic-ray", "init", str(config), str(session))
        rows = lines(copy / module, LINES.get(name))
        n = select(session, only, every, rows)
        print(f"== {name}: {n} mutants ({'all' if every == 1 else f'1 in {every}'} of the mutants of "
              f"{'all functions' if only is None else ', '.join(only)}"
              f"{'' if rows is None else ', lines ' + ', '.join(f'{a}-{b}' for a, b in rows)})", flush=True)
        cr("cosmic-ray", "baseline", str(config))  # the tests pass on the unmutated copy, or nothing is measured
        cr("cosmic-ray", "exec", str(config), str(session))
        print(f"== {name}: {module}\n{cr('cr-report', '--show-pending', str(session))}", flush=True)
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(session, keep / session.name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="+", choices=[*MODULES, "all"])
    ap.add_argument("--keep", type=Path, help="copy each session's database here (for cr-html, cr-report)")
    args = ap.parse_args()
    if shutil.which("cosmic-ray") is None:
        print("cosmic-ray is not installed: pip install cosmic-ray", file=sys.stderr)
        return 2
    for name in (MODULES if "all" in args.modules else args.modules):
        score(name, args.keep)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
