"""Mutants of the verdict's figure and of the run line's accounting, each applied alone: does a test kill it?

    python docs/tools/figure_mutants.py

Each would draw a curve a reader trusts from the wrong data, or misstate where a run's time went.
"""

from __future__ import annotations

from mutate import main

FIG, PHASES, TESTS, CLI = ("mjtrack/outputs/figures.py", "mjtrack/support/phases.py", "tests/test_figures.py",
                           "tests/test_cli.py")
MUTANTS = [
    # figures.py: the printed (15) drawn as (14); V3 from the wrong column; the error margin over ||e||;
    # a violation marked on the margins only; a record of the wrong type drawn
    (FIG, '                "printed_15": v0 * decay + vinf,', '                "printed_15": bound,', [TESTS, "-k", "curves"]),
    (FIG, '"V3": log["V3"], "bound_14"', '"V3": log["V3_dot"], "bound_14"', [TESTS, "-k", "curves"]),
    (FIG, '"error_margin": (env - err) / env', '"error_margin": (env - err) / err', [TESTS, "-k", "curves"]),
    (FIG, "            for ax in (a, b, m):\n                ax.axvline", "            for ax in (m,):\n                ax.axvline",
     [TESTS, "-k", "first_violation"]),
    (FIG, '    for key in ("epsilon_m", "lambda_per_s", "V3_0", "V3_limit"):',
     '    for key in ("epsilon_m", "lambda_per_s", "V3_limit"):', [TESTS, "-k", "form"]),
    # campaign/report.py: a robustness of exactly 0 drawn as a violation; the first key's values for every key
    ("mjtrack/studies/campaign/report.py", "                sel = [r for r in have if (_num(r[col]) < 0) is failed]",
     "                sel = [r for r in have if (_num(r[col]) <= 0) is failed]", [TESTS, "-k", "landscape"]),
    ("mjtrack/studies/campaign/report.py", "                ax.scatter(_key_values(ax, rows, sel, key), [_drawable(",
     "                ax.scatter(_key_values(ax, rows, sel, keys[0]), [_drawable(", [TESTS, "-k", "landscape"]),
    # figures.py: a user's text drawn as a formula whatever it holds (pass 12)
    (FIG, "    for text in fig.findobj(Text):\n        s = text.get_text()",
     "    for text in []:\n        s = text.get_text()", [TESTS, "-k", "users_text or broken_one"]),
    # phases.py: a phase's compile counted twice; the compile event not listened to
    (PHASES, '            parts.append(f"{seconds - compiling:.1f} s {name}")',
     '            parts.append(f"{seconds:.1f} s {name}")', [CLI, "-k", "compiling_is_timed"]),
    (PHASES, '    with event.install_listener("numba:compile", listener):',
     '    with event.install_listener("numba:compiler_lock", listener):', [CLI, "-k", "compiles_and_not"]),
    # a phase entered again replacing its first time (the "building" around the estimate)
    (PHASES, "                seconds, compiling, _ = self.spent.get(name, (0.0, 0.0, compiles))",
     "                seconds, compiling = 0.0, 0.0", [CLI, "-k", "entered_twice"]),
]

if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
