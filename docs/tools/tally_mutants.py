"""Issue 40's twelve mutants of the tallies and the verdict, each applied alone: does its oracle test kill it?

    python docs/tools/tally_mutants.py

Each changes a number a user reads in campaign.json, falsify.json, summary.json or report.html, and each
survived the tests of its own module before tests/test_tallies.py and tests/test_verdict_oracle.py. The
theorem1.py and loop.py mutants change compiled code: the copy compiles it cold (a minute or two each).
"""

from __future__ import annotations

from mutate import main

TALLIES, ORACLE = "tests/test_tallies.py", "tests/test_verdict_oracle.py"
REPORT, SEARCH, T1, LOOP = ("mjtrack/studies/campaign/report.py", "mjtrack/studies/falsify/search.py", "mjtrack/verdict/theorem1.py",
                            "mjtrack/sim/loop.py")
POOL = ('    pool = [r for r in law if r["theorem1.vacuous"] != "true" and r["theorem1.certified"] == "true"\n'
        '            and judged(r["status"])]')
MUTANTS = [
    # campaign/report.py: vacuous runs judged (and so held); uncertified runs judged; the bound of the satisfied
    (REPORT, POOL, POOL.replace('r["theorem1.vacuous"] != "true" and ', ""), [TALLIES, "-k", "vacuous"]),
    (REPORT, POOL, POOL.replace(' and r["theorem1.certified"] == "true"', ""), [TALLIES, "-k", "vacuous"]),
    (REPORT, '"violation_upper_95": clopper_pearson_upper(bad, len(decided)),',
     '"violation_upper_95": clopper_pearson_upper(len(decided) - bad, len(decided)),',
     [TALLIES, "-k", "requirements_bound"]),
    # falsify/search.py: a robustness of 0 a violation; the worst trial by max; the witness rerun on MuJoCo
    (SEARCH, "        if self.first is None and r < 0:", "        if self.first is None and r <= 0:",
     [TALLIES, "-k", "exactly_zero_or_minus_zero_is_not"]),
    (SEARCH, '    worst = min(finite, key=lambda p: p["robustness_min"], default=None)',
     '    worst = max(finite, key=lambda p: p["robustness_min"], default=None)', [TALLIES, "-k", "falsify_json"]),
    (SEARCH, "            setup, res, summary = simulate(raw, plant=f.camp.plant)",
     "            setup, res, summary = simulate(raw)", [TALLIES, "-k", "rerun_on"]),
    # theorem1.py: the envelope's minimum as its last value; time_to_epsilon a step early, and for a run that
    # ends outside epsilon; the STL envelope without epsilon squared
    (T1, "    if env < b[ENV_MIN]:\n        b[ENV_MIN] = env\n", "    b[ENV_MIN] = env\n",
     [ORACLE, "-k", "envelopes_minimum or envelope_that_rises"]),
    (T1, "float(b[T_OUT]) + self.dt", "float(b[T_OUT])", [ORACLE, "-k", "time_to_epsilon_is or settles"]),
    (T1, '        settled = status == "ok" and b[INSIDE] > 0', '        settled = status == "ok"',
     [ORACLE, "-k", "time_to_epsilon_is or ends_outside"]),
    (T1, "    return np.sqrt(np.maximum(eps * eps + (2.0 * v0 - eps * eps) * np.exp(-lam * np.asarray(t)), 0.0))",
     "    return np.sqrt(np.maximum(2.0 * v0 * np.exp(-lam * np.asarray(t)), 0.0))", [ORACLE, "-k", "stl_signal"]),
    # loop.py: the damping judged on the measured state under noise; the diverging step not folded
    (LOOP, "decay_update(verdict, t, info_true[v3_at], info_true[damping_at])",
     "decay_update(verdict, t, info_true[v3_at], info[damping_at])", [ORACLE, "-k", "damping_condition"]),
    (LOOP, "        if has_law and si[STATUS] != WARNED and math.isfinite(err):",
     "        if has_law and si[STATUS] == OK and math.isfinite(err):", [ORACLE, "-k", "step_that_diverges"]),
]

if __name__ == "__main__":
    raise SystemExit(main(MUTANTS))
