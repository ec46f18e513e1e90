"""Every tally a user reads, against an oracle written here: campaign.json, report.html, falsify.json, margins.json.

Each test builds synthetic rows (every status, certified or not, vacuous or not, each check held,
violated or undecided, requirements satisfied, violated or undecided, robustness exactly 0 and -0.0),
counts what the documented rules say by hand (plain counting; Clopper-Pearson from
``scipy.stats.binomtest``, not from ``mjtrack.verdict.theorem1``), and compares with the narrowest mjtrack
function that builds the number. The rules, from the code's own notes:

- a Theorem 1 check judges a run of the law that is certified, not vacuous and of a judged status
  (``mjtrack.verdict.statuses.JUDGED``) and that the check decided (``campaign/report.py::verdicts``);
- a requirement is violated where its robustness is < 0: -0.0 and 0.0 satisfy it; it is undecided for a
  run that ran (not ``invalid`` nor ``lost``) without a finite value (``requirement_counts``);
- a falsification trial stops at its first robustness < 0 ("< 0 is a violation", docs/falsification.md);
  its witness is the first of its smallest robustness; the worst trial has the smallest of all;
- a margins level is broken by a judged run's robustness < 0, held when every run is ok with a robustness.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import statistics
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose
from scipy.stats import binomtest

from mjtrack.verdict import statuses, theorem1
from mjtrack.studies.campaign import report
from mjtrack.studies.campaign.store import Store, read_rows
from mjtrack.studies.falsify import search as fsearch
from mjtrack.studies.margins import levels, search as msearch
from mjtrack.outputs import report as page

#: Hypothesis, reproducibly: the same tables on every run and machine.
ORACLE = settings(derandomize=True, max_examples=150, deadline=None)
#: scipy's binomtest finds the exact bound by root-finding and mjtrack by the Beta quantile: they agree to
#: about 1e-13 (0.6066242161055765 against ...54123 for 3 of 10), so 1e-9 is round-off, far below any
#: count's step (one violation more of 10 000 moves the bound by 1e-4 relative).
CP_RTOL = 1e-9
TF = ("true", "false", "")  # a check's cell in runs.csv: held, violated, undecided (None)
#: A requirement's cell: satisfied, violated, exactly 0 (satisfied), -0.0 (satisfied), undecided, non-finite.
REQ_CELLS = ("0.25", "1.5", "-0.5", "-2.0", "0.0", "-0.0", "", "inf", "nan")


def cp_upper(k: int, n: int):
    """The one-sided 95 % Clopper-Pearson upper bound on a violation probability, k of n: scipy's exact test."""
    return None if n == 0 else binomtest(k, n, alternative="less").proportion_ci(0.95, method="exact").high


def assert_bound(got, k: int, n: int):
    want = cp_upper(k, n)
    if want is None:
        assert got is None
    else:
        assert_allclose(got, want, rtol=CP_RTOL)


def number(cell: str) -> float | None:
    """A cell read as the oracle reads it: a finite number or None."""
    try:
        x = float(cell)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def test_a_cell_reads_as_a_number_only_where_its_run_is_judged_and_it_is_finite():
    # statuses.value, which every tally below reads through: a True (a check's held, in a row built from a
    # summary) is no robustness of 1.0, nor an empty, None or non-finite cell a robustness at all
    for status in statuses.STATUSES:
        for cell, want in (("0.5", 0.5), (-0.25, -0.25), ("-0.0", -0.0), (True, None), (False, None), ("", None),
                           (None, None), ("inf", None), (math.nan, None), ("x", None)):
            got = statuses.value({"status": status, "c": cell}, "c")
            if want is None or status not in ("ok", "diverged"):
                assert math.isnan(got), (status, cell)
            else:
                assert got == want and math.copysign(1, got) == math.copysign(1, want), (status, cell)


# --- campaign.json: Theorem 1's checks, requirements, statuses ------------------------------------------

MARGINS = ("theorem1.error_bound.margin_min", "theorem1.decay.margin_min", "theorem1.decay.lambda_measured_per_s")


def row(i: int, status: str, certified: str, vacuous: str, checks, reqs=("", ""), plant="mujoco",
        controller="aguiar-hespanha") -> dict:
    """One runs.csv row as text: ``certified`` '' for a run without the law (whose theorem1 cells are all empty)."""
    law = certified != ""
    r = {"sample": str(i), "seed": str(100 + i), "controller.type": controller, "plant": plant, "status": status,
         "theorem1.certified": certified, "theorem1.vacuous": vacuous if law else "",
         "theorem1.plant": plant if law else "",
         "theorem1.epsilon_m": repr(0.5 + 0.01 * i) if law else "", "theorem1.lambda_per_s": repr(0.2 + 0.001 * i) if law else "",
         "final_position_error_m": repr(0.1 * (i % 7) + 0.01), "theorem1.time_to_epsilon_s": repr(1.0 + i) if i % 3 else "",
         "max_position_error_m": repr(2.0 + i), "max_abs_u1": repr(3.0 + i), "max_abs_u2": repr(4.0 + i),
         "requirements.settles": reqs[0], "requirements.effort": reqs[1]}
    for col, v in zip(report.CHECK_COLUMNS.values(), checks):
        r[col] = v if law else ""
    for j, col in enumerate(MARGINS):
        r[col] = repr(0.3 - 0.07 * ((i * (j + 3)) % 11)) if law else ""
    return r


#: Every status x law/no law x certified x vacuous x each check's three values (on a rotation, so every value of
#: every check meets every other combination): 6 x (1 + 2 x 2 x 3) = 78 rows, requirements on their own rotation.
ALL = [row(i, status, cert, vac, [TF[(c + k + i) % 3] for k in range(4)],
           (REQ_CELLS[i % len(REQ_CELLS)], REQ_CELLS[(3 * i + 1) % len(REQ_CELLS)]),
           plant=("mujoco", "ode")[i % 2], controller=("aguiar-hespanha", "pid")[(i // 2) % 2])
       for i, (status, (cert, vac), c) in enumerate(itertools.product(
           statuses.STATUSES, [("", "")] + list(itertools.product(("true", "false"), ("true", "false"))), range(3)))]

rows_strategy = st.lists(
    st.builds(lambda i, status, cert, vac, checks, reqs, plant: row(i, status, cert, vac, checks, reqs, plant),
              st.integers(0, 40), st.sampled_from(statuses.STATUSES), st.sampled_from(("", "true", "false")),
              st.sampled_from(("true", "false")), st.tuples(*[st.sampled_from(TF)] * 4),
              st.tuples(*[st.sampled_from(REQ_CELLS)] * 2), st.sampled_from(("mujoco", "ode"))),
    max_size=30).map(lambda rs: [{**r, "sample": str(k)} for k, r in enumerate(rs)])


def oracle_verdicts(rows: list[dict]) -> dict:
    law = [r for r in rows if r["theorem1.certified"] in ("true", "false")]
    pool = [r for r in law if r["theorem1.certified"] == "true" and r["theorem1.vacuous"] == "false"
            and r["status"] in ("ok", "diverged")]
    checks = {}
    for name, col in report.CHECK_COLUMNS.items():
        held = sum(r[col] == "true" for r in pool)
        bad = sum(r[col] == "false" for r in pool)
        checks[name] = (held + bad, held, bad)
    return {"runs_with_law": len(law), "vacuous": sum(r["theorem1.vacuous"] == "true" for r in law),
            "uncertified": sum(r["theorem1.certified"] == "false" for r in law), "judged": len(pool),
            "checks": checks, "pool": pool}


def check_verdicts(rows: list[dict]) -> None:
    got, want = report.verdicts(rows), oracle_verdicts(rows)
    for key in ("runs_with_law", "vacuous", "uncertified", "judged"):
        assert got[key] == want[key], key
    for name, (n, held, bad) in want["checks"].items():
        c = got["checks"][name]
        assert (c["runs"], c["held"], c["violated"]) == (n, held, bad), name
        assert c["fraction_held"] == (held / n if n else None), name
        assert_bound(c["violation_upper_95"], bad, n)
    for col, key in zip(MARGINS, ("error_bound_margin_min", "decay_margin_min", "lambda_measured_per_s")):
        vals = [float(r[col]) for r in want["pool"]]
        assert got[key] == ({"min": min(vals), "median": statistics.median(vals)} if vals else
                            {"min": None, "median": None}), key
    plants = sorted({r["theorem1.plant"] for r in rows if r["theorem1.certified"] != ""})
    assert got["plant"] == (plants[0] if len(plants) == 1 else plants)


def oracle_requirement(rows: list[dict], name: str) -> dict:
    col = f"requirements.{name}"
    decided = [(number(r[col]), int(r["sample"])) for r in rows
               if r["status"] in ("ok", "diverged") and number(r[col]) is not None]
    ran = sum(r["status"] in ("ok", "diverged", "error", "timeout") for r in rows)
    bad = sum(v < 0 for v, _ in decided)  # -0.0 < 0 is False: a robustness of exactly zero satisfies
    low = min((v for v, _ in decided), default=None)
    first = min((i for v, i in decided if v == low), default=None)
    return {"runs": len(decided), "satisfied": len(decided) - bad, "violated": bad, "undecided": ran - len(decided),
            "robustness_min": low, "sample_min": first}


def check_requirements(rows: list[dict]) -> None:
    got = report.requirement_counts(rows)
    assert sorted(got) == (["effort", "settles"] if rows else [])
    for name in got:
        want = oracle_requirement(rows, name)
        bound = got[name].pop("violation_upper_95")
        assert got[name] == want, name
        assert_bound(bound, want["violated"], want["runs"])


def check_outcomes(rows: list[dict]) -> None:
    got = report._outcomes(rows)
    assert got["status_counts"] == {s: sum(r["status"] == s for r in rows) for s in statuses.STATUSES}
    ok = [float(r["final_position_error_m"]) for r in rows if r["status"] == "ok"]
    want = ({"min": min(ok), "median": statistics.median(ok), "p95": float(np.percentile(ok, 95)), "max": max(ok)}
            if ok else dict.fromkeys(("min", "median", "p95", "max")))
    assert got["final_position_error_m"] == want
    tte = [float(r["theorem1.time_to_epsilon_s"]) for r in rows
           if r["status"] == "ok" and r["theorem1.time_to_epsilon_s"] != ""]
    assert got["time_to_epsilon_s"]["max"] == (max(tte) if tte else None)


def test_every_status_certified_vacuous_and_check_value_is_tallied_as_the_rules_say():
    check_verdicts(ALL)
    check_requirements(ALL)
    check_outcomes(ALL)
    # the table does reach every branch: some vacuous, uncertified and non-judged rows say "false" and are not counted
    v = report.verdicts(ALL)
    assert v["vacuous"] == v["uncertified"] == 6 * 3 * 2 and v["judged"] == 2 * 3
    assert v["checks"]["holds"] == {"runs": 4, "held": 2, "violated": 2, "fraction_held": 0.5,
                                    "violation_upper_95": pytest.approx(cp_upper(2, 4), rel=CP_RTOL)}


def test_a_vacuous_or_uncertified_run_is_never_judged_held_or_violated():
    # One judged run that held, and beside it a vacuous one and an uncertified one whose cells say "held" (and
    # "violated"): neither is counted, by any check. The bound is that of 0 of 1, 95 %.
    base = row(0, "ok", "true", "false", ("true",) * 4)
    for cells in (("true",) * 4, ("false",) * 4):
        rows = [base, row(1, "ok", "true", "true", cells), row(2, "diverged", "false", "false", cells),
                row(3, "timeout", "true", "false", ("false", "false", "", "")), row(4, "ok", "", "", cells)]
        v = report.verdicts(rows)
        assert (v["runs_with_law"], v["judged"], v["vacuous"], v["uncertified"]) == (4, 1, 1, 1)
        for name in report.CHECK_COLUMNS:
            assert (v["checks"][name]["runs"], v["checks"][name]["held"]) == (1, 1), name
            assert_allclose(v["checks"][name]["violation_upper_95"], 0.95, rtol=CP_RTOL)  # 1 - 0.05^(1/1)


def test_a_requirements_bound_is_of_its_violations_not_its_satisfactions():
    rows = [row(i, "ok", "", "", ("",) * 4, (cell, "1.0")) for i, cell in enumerate(["-1.0"] + ["0.5"] * 9)]
    got = report.requirement_counts(rows)["settles"]
    assert (got["runs"], got["violated"], got["satisfied"]) == (10, 1, 9)
    assert_allclose(got["violation_upper_95"], cp_upper(1, 10), rtol=CP_RTOL)  # 0.3942, not 1 - ...(9 of 10)
    assert got["violation_upper_95"] < 0.4
    assert (got["robustness_min"], got["sample_min"]) == (-1.0, 0)


def test_a_requirement_at_exactly_zero_or_minus_zero_is_satisfied():
    rows = [row(0, "ok", "", "", ("",) * 4, ("0.0", "-0.0")), row(1, "diverged", "", "", ("",) * 4, ("-0.0", "0.0"))]
    for name in ("settles", "effort"):
        got = report.requirement_counts(rows)[name]
        assert (got["runs"], got["satisfied"], got["violated"], got["undecided"]) == (2, 2, 0, 0)
        assert got["robustness_min"] == 0.0 and got["sample_min"] == 0
        assert_allclose(got["violation_upper_95"], 1 - 0.05 ** 0.5, rtol=CP_RTOL)


def test_a_campaign_of_one_run_is_tallied_and_grouped():
    one = [row(0, "ok", "true", "false", ("true", "true", "false", ""), ("-0.5", "0.25"))]
    agg = report.aggregate(one, META)
    assert agg["completed"] == 1 and agg["status_counts"]["ok"] == 1
    for group, value in (("by_plant", "mujoco"), ("by_controller", "aguiar-hespanha")):
        assert list(agg[group]) == [value] and agg[group][value]["completed"] == 1
    assert agg["theorem1"]["judged"] == 1 and agg["theorem1"]["checks"]["decay"]["violated"] == 1
    assert (agg["requirements"]["settles"]["violated"], agg["requirements"]["effort"]["satisfied"]) == (1, 1)


def test_a_status_this_mjtrack_does_not_know_is_counted_once_a_row():
    # a runs.csv of another mjtrack, with a status not in statuses.STATUSES: counted as it is, once a row
    rows = [row(0, "ok", "", "", ("",) * 4), {**row(1, "ok", "", "", ("",) * 4), "status": "paused"},
            {**row(2, "ok", "", "", ("",) * 4), "status": "paused"}, {**row(3, "ok", "", "", ("",) * 4), "status": "x"}]
    assert report._outcomes(rows)["status_counts"] == {**dict.fromkeys(statuses.STATUSES, 0), "ok": 1, "paused": 2,
                                                       "x": 1}


@ORACLE
@given(rows_strategy)
def test_campaign_tallies_of_any_table_are_the_oracles(rows):
    check_verdicts(rows)
    check_requirements(rows)
    check_outcomes(rows)


META = {"campaign": "c", "scenario": "s", "samples": 99, "wall_time_s": 1.0, "workers": 2, "backend": "local"}


def runs_csv(tmp_path, rows: list[dict]) -> list[dict]:
    """``rows`` written as a runs.csv and read back as ``mjtrack plot`` reads it: each cell a string of its own, not
    the test's literal (a tally comparing cells by identity would count only the literals)."""
    header = list(rows[0])
    with open(tmp_path / "runs.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([header, *([r[c] for c in header] for r in rows)])
    got_header, back = read_rows(tmp_path / "runs.csv")
    assert got_header == header and back == rows
    return back


@pytest.mark.parametrize("read_back", [False, True], ids=["rows", "runs.csv"])
def test_campaign_json_and_its_groups_are_the_oracles_and_the_report_shows_them(tmp_path, read_back):
    table = runs_csv(tmp_path, ALL) if read_back else ALL
    agg = report.aggregate(table, META)
    assert agg["completed"] == len(ALL)
    assert sorted(agg["by_plant"]) == ["mujoco", "ode"] and sorted(agg["by_controller"]) == ["aguiar-hespanha", "pid"]
    for key, group in (("controller.type", "by_controller"), ("plant", "by_plant")):
        for value, part in agg[group].items():
            mine = [r for r in ALL if r[key] == value]
            assert part["completed"] == len(mine)
            assert part["status_counts"] == {s: sum(r["status"] == s for r in mine) for s in statuses.STATUSES}
            want = oracle_verdicts(mine)
            assert part["theorem1"]["judged"] == want["judged"]
            for name, (n, held, bad) in want["checks"].items():
                assert (part["theorem1"]["checks"][name]["runs"], part["theorem1"]["checks"][name]["violated"]) == (n, bad)
    # report.html's numbers are campaign.json's, each with its key
    body = page._campaign(tmp_path, agg, tmp_path)
    shown = {n.key: n.value for n in body["numbers"]}
    want = oracle_verdicts(ALL)
    assert shown["theorem1.judged"] == want["judged"] and shown["theorem1.vacuous"] == want["vacuous"]
    assert shown["theorem1.uncertified"] == want["uncertified"]
    assert all(shown[f"status_counts.{s}"] == sum(r["status"] == s for r in ALL) for s in statuses.STATUSES)
    checks = {c["name"]: {n.key: n.value for n in c["numbers"]} for c in body["checks"][0]["rows"]}
    for name, (n, held, bad) in want["checks"].items():
        c = checks[name]
        assert (c[f"theorem1.checks.{name}.runs"], c[f"theorem1.checks.{name}.held"],
                c[f"theorem1.checks.{name}.violated"]) == (n, held, bad)
        assert_bound(c[f"theorem1.checks.{name}.violation_upper_95"], bad, n)
    n, held, _ = want["checks"]["holds"]
    assert f"held in {held} of {n} judged runs" in theorem1.describe_campaign(agg["theorem1"])


# --- falsify.json ----------------------------------------------------------------------------------------

#: Robustness values a trial sees: violations, satisfactions, exactly 0 and -0.0 (no violation), no robustness
#: (the search tells a run without one as +inf: ``search.search``).
ROBUST = (0.5, 0.1, 0.0, -0.0, -0.25, -1.0, math.inf, 2.0)


def oracle_trial(rs: list[float]) -> dict:
    first = next((k + 1 for k, r in enumerate(rs) if r < 0), None)
    best = min(rs, default=math.inf)
    at = next((k for k, r in enumerate(rs) if r == best), None) if math.isfinite(best) else None
    return {"first": first, "best": best, "best_at": at, "curve": [min(rs[:k + 1]) for k in range(len(rs))]}


@ORACLE
@given(st.lists(st.sampled_from(ROBUST), max_size=12))
def test_a_trial_stops_at_its_first_robustness_below_zero_and_keeps_its_first_smallest(rs):
    t = fsearch._Trial(0)
    for k, r in enumerate(rs):
        t.seen(k, r)
    want = oracle_trial(rs)
    assert (t.first, t.best, t.best_at, t.curve, t.used) == (want["first"], want["best"], want["best_at"],
                                                             want["curve"], len(rs))


def test_a_robustness_of_exactly_zero_or_minus_zero_is_not_a_violation():
    for rs in ([0.0], [-0.0], [0.5, 0.0, -0.0, 0.0]):
        t = fsearch._Trial(0)
        for k, r in enumerate(rs):
            t.seen(k, r)
        assert t.first is None, rs
    t = fsearch._Trial(0)
    for k, r in enumerate([0.0, -1e-300]):
        t.seen(k, r)
    assert t.first == 2 and t.best_at == 1


class _FakeStore:
    """The two things falsify.json reads of a store: its rows by sample, and ``Store.counts_of`` on them."""

    def __init__(self, header, rows):
        self.header, self.rows, self._status = header, rows, header.index("status")

    counts_of = Store.counts_of


NOWHERE = Path("/nonexistent/fz")  # a report's directory with no figures and no falsify.toml
HEADER = ["sample", "trial", "generation", "seed", "initial.yaw", fsearch.ROBUSTNESS, "status", "row_crc32"]


def fake_falsification(trials: list[list[tuple[float, str]]], plant="mujoco", budget=12):
    """(f, trials, ses) for ``summarize``: trial k's j-th run is sample k * budget + j, (robustness, status)."""
    f = types.SimpleNamespace(camp=types.SimpleNamespace(name="fz", scenario="s", plant=plant, seed=3),
                              objective="near", optimizer="tpe", budget=budget, trials=len(trials), population=4,
                              space=types.SimpleNamespace(dim=1))
    rows, out = {}, []
    for k, runs in enumerate(trials):
        t = fsearch._Trial(k)
        for j, (r, status) in enumerate(runs):
            i = k * budget + j
            rows[i] = [str(i), str(k), "0", "7", repr(0.1 * i), "" if math.isinf(r) else repr(r), status, "0"]
            t.seen(i, r)
        out.append(t)
    rows[10_000] = ["10000", "0", "0", "7", "0.0", "-5.0", "error", "0"]  # a stale row no trial used
    ses = types.SimpleNamespace(store=_FakeStore(HEADER, rows), meta={"provenance": None}, out=None)
    return f, out, ses


def trial_runs():
    r = st.sampled_from(ROBUST)
    return st.lists(st.lists(st.tuples(r, st.sampled_from(statuses.STATUSES)), max_size=6), min_size=1, max_size=5)


def check_summary(trials: list[list[tuple[float, str]]]) -> None:
    # a run without a robustness is +inf, as the search tells it; the status is the row's whatever it is
    trials = [[(r, s) if s in statuses.JUDGED else (math.inf, s) for r, s in t] for t in trials]
    f, ts, ses = fake_falsification(trials)
    got = fsearch.summarize(f, ts, ses)
    per = [oracle_trial([r for r, _ in t]) for t in trials]
    wins = [p["first"] for p in per if p["first"] is not None]
    assert got["falsified_trials"] == len(wins) and got["falsification_rate"] == len(wins) / len(trials)
    assert got["simulations_mean"] == (statistics.fmean(wins) if wins else None)
    assert got["simulations_median"] == (statistics.median(wins) if wins else None)
    finite = [(p["best"], k) for k, p in enumerate(per) if math.isfinite(p["best"])]
    low = min((b for b, _ in finite), default=None)
    assert got["robustness_min"] == low
    assert got["worst_trial"] == (None if low is None else min(k for b, k in finite if b == low))
    assert got["simulated"] == sum(len(t) for t in trials)
    assert got["status_counts"] == {s: sum(st_ == s for t in trials for _, st_ in t) for s in statuses.STATUSES}
    for k, (p, t) in enumerate(zip(got["per_trial"], trials)):
        want = per[k]
        assert p["falsified"] == (want["first"] is not None)
        assert p["simulations"] == (want["first"] if want["first"] is not None else len(t))
        assert p["simulated"] == len(t)
        assert p["robustness_min"] == (want["best"] if math.isfinite(want["best"]) else None)
        assert p["sample"] == (None if want["best_at"] is None else k * f.budget + want["best_at"])
    # report.html's falsification numbers are falsify.json's
    body = page._falsify(NOWHERE, got, NOWHERE)
    shown = {n.key: n.value for n in body["numbers"]}
    assert shown["falsified_trials"] == len(wins) and shown["robustness_min"] == low
    assert shown["worst_trial"] == got["worst_trial"]
    assert [t["falsified"] for t in body["trials"]] == [p["first"] is not None for p in per]


def test_falsify_json_on_trials_of_every_kind():
    check_summary([[(0.5, "ok"), (0.0, "ok"), (-0.0, "diverged")],         # no violation: 0 and -0.0 hold
                   [(0.3, "ok"), (-0.25, "ok"), (-1.0, "diverged")],        # falsified at its 2nd simulation
                   [(-9.0, "error"), (0.2, "timeout"), (0.1, "ok")],        # an error's value is no robustness
                   [(2.0, "invalid"), (1.0, "lost")],                       # no robustness at all
                   [(-1.0, "ok")]])                                          # the worst: -1.0, first of two


@ORACLE
@given(trial_runs())
def test_falsify_json_of_any_trials_is_the_oracles(trials):
    check_summary(trials)


def test_the_worst_witness_is_rerun_on_the_falsifications_plant(monkeypatch):
    from mjtrack.studies.campaign import worker

    asked = []

    def simulate(raw, plant="mujoco"):
        asked.append(plant)
        return None, None, {"status": "ok", "theorem1": None, "requirements": {"near": -0.25}}

    monkeypatch.setattr(worker, "simulate", simulate)
    monkeypatch.setattr(fsearch, "witness_text", lambda f, t, ses: ("", {}))
    monkeypatch.setattr(fsearch, "files", types.SimpleNamespace(makedirs=lambda *a: None, write=lambda *a: None))
    for plant in ("ode", "continuous", "mujoco"):
        f, ts, ses = fake_falsification([[(0.5, "ok"), (-0.25, "ok")]], plant=plant)
        out = fsearch._write_outputs(f, ts, ses, figures=False)
        assert asked[-1] == plant
        assert out["worst_rerun"] == {"trial": 0, "robustness": -0.25, "bit_identical": True}


# --- margins.json -----------------------------------------------------------------------------------------

#: (robustness, status) of a margins run: NaN where the run has none.
MRUNS = st.tuples(st.sampled_from((0.5, 0.0, -0.0, -0.2, math.nan, 1.0)), st.sampled_from(statuses.STATUSES))


def oracle_outcome(runs) -> str:
    if any(s in ("ok", "diverged") and r < 0 for r, s in runs):
        return levels.BROKEN
    if runs and all(s == "ok" and not math.isnan(r) for r, s in runs):
        return levels.HELD
    return levels.UNDECIDED


def make_level(budget: int) -> msearch._Level:
    lv = object.__new__(msearch._Level)  # a level of a single run per ask, no optimizer: the bookkeeping alone
    lv.m, lv.opt = types.SimpleNamespace(budget=budget), None
    lv.used, lv.generation, lv.pending, lv.rows, lv.first = 0, 0, None, [], None
    return lv


@ORACLE
@given(st.lists(st.lists(MRUNS, min_size=1, max_size=4), min_size=1, max_size=9))
def test_margins_levels_and_paths_are_the_oracles(levels_runs):
    b = levels.Bracket(1e-3)
    ts = [k / 8 for k in range(len(levels_runs))]
    i = 0
    level_objs = {}
    for t, runs in zip(ts, levels_runs):
        lv = make_level(budget=len(runs))
        lv.pending = ([None] * len(runs), [(i + j, {}) for j in range(len(runs))])
        lv.tell(list(runs))
        i += len(runs)
        level_objs[t] = lv
        want = oracle_outcome(runs)
        assert lv.outcome == want and levels.outcome(runs) == want
        assert lv.used == len(runs)
        finite = [r for r, _ in runs if not math.isnan(r)]
        assert lv.robustness_min() == (min(finite) if finite else None)
        first = next((lv.rows[j][0] for j, (r, _) in enumerate(runs) if r < 0), None)
        assert lv.first == first  # the raw value's sign, whatever the status (the outcome weighs the status)
        low = [j for j, (r, _) in enumerate(runs) if finite and r == min(finite)]
        assert lv.worst == (first if first is not None else lv.rows[low[0]][0] if low else None)
        b.record(t, want)
    outs = [oracle_outcome(r) for r in levels_runs]
    held = [t for t, _ in itertools.takewhile(lambda x: x[1] == levels.HELD, zip(ts, outs))]
    broken = [t for t, o in zip(ts, outs) if o == levels.BROKEN]
    assert b.held_up_to == (held[-1] if held else None)
    assert b.broken_at == (broken[0] if broken else None)
    assert b.monotone == (not broken or not any(o == levels.HELD and t > broken[0] for t, o in zip(ts, outs)))


def test_margins_json_counts_the_runs_its_paths_used(monkeypatch):
    monkeypatch.setattr(msearch, "_value", lambda m, p, s: None if s is None else s)
    monkeypatch.setattr(msearch, "scenario_text", lambda m, ses, sample, title: f"{sample}")
    m = types.SimpleNamespace(camp=types.SimpleNamespace(name="mg", scenario="s", plant="ode", seed=1),
                              objectives=("near",), tolerance=0.01, budget=3, optimizer="tpe", space=None,
                              directions=[types.SimpleNamespace(name="d0")])
    spec = {0.0: [(0.5, "ok"), (0.25, "ok")], 0.5: [(0.0, "ok"), (-0.0, "ok")], 0.75: [(0.1, "error")],
            0.875: [(-0.5, "diverged"), (0.3, "ok")], 1.0: [(0.2, "ok")]}
    p = msearch.Path_("ray0", "ray", np.array([1.0]), levels.Bracket(0.01), "near")
    header = ["sample", "path", "level", "generation", "seed", fsearch.ROBUSTNESS, "status", "row_crc32"]
    rows, i = {}, 0
    for s, runs in spec.items():
        lv = make_level(budget=len(runs))
        lv.pending = ([None] * len(runs), [(i + j, {}) for j in range(len(runs))])
        for j, (r, status) in enumerate(runs):
            rows[i + j] = [str(i + j), "ray0", repr(s), "0", "1", repr(r), status, "0"]
        lv.tell(runs)
        p.levels[s], p.simulations, i = lv, p.simulations + len(runs), i + len(runs)
        p.bracket.record(s, lv.outcome)
    rows[999] = ["999", "ray0", "0.1", "0", "1", "-3.0", "ok", "0"]  # stale: no level used it
    ses = types.SimpleNamespace(store=_FakeStore(header, rows), meta={})
    rec, files = msearch.summarize(m, [p], ses)
    (entry,) = rec["rays"]
    # 0 and 0.5 held (a robustness of 0 and -0.0 keeps it), 0.75 undecided (an error), 0.875 broken, 1.0 held
    assert [lv["outcome"] for lv in entry["levels"]] == ["held", "held", "undecided", "broken", "held"]
    assert [lv["runs"] for lv in entry["levels"]] == [2, 2, 1, 2, 1]
    assert [lv["robustness_min"] for lv in entry["levels"]] == [0.25, 0.0, 0.1, -0.5, 0.2]
    assert (entry["s_held"], entry["s_broken"], entry["undecided_at"], entry["monotone"]) == (0.5, 0.875, 0.75, False)
    assert entry["simulations"] == 8 and rec["simulated"] == 8
    assert rec["status_counts"] == {**dict.fromkeys(statuses.STATUSES, 0), "ok": 6, "error": 1, "diverged": 1}
    # the witnesses: the broken level's first violation (sample 5); the farthest held level's smallest robustness,
    # the first of 0.0 (sample 2) and -0.0 (sample 3), which are equal
    assert files[entry["witness"]] == b"5" and files[entry["held_scenario"]] == b"2"


def _approx(x):
    """``pytest.approx`` of a margins entry's value, a dict of numbers and lists entry by entry (pytest 9.2
    refuses a dict whose values are lists; each value's comparison is the same)."""
    return {k: pytest.approx(v) for k, v in x.items()} if isinstance(x, dict) else pytest.approx(x)


def test_margins_json_says_each_paths_values_where_it_held_and_broke(monkeypatch):
    # the values of margins.json, each computed here from the directions' ends: a scalar key, a vector key, a lattice
    # key, a second direction on the scalar and on the vector key (a ray moves such a key by both directions' steps),
    # and a key of one direction alone
    from mjtrack.studies.margins.spec import Direction

    monkeypatch.setattr(msearch, "scenario_text", lambda m, ses, sample, title: f"{sample}")
    lattice = (1000.0, 500.0, 250.0, 200.0, 125.0)
    ds = [Direction("damp", "controller.model.damping_scale", 1.0, 0.3, 0.01),
          Direction("pos", "initial.position", (0.1, 1.0), (0.7, 0.3), 0.01),
          Direction("rate", "controller.rate", 1000.0, 125.0, None, lattice),
          Direction("damp_up", "controller.model.damping_scale", 1.0, 2.0, 0.01),
          Direction("pos_up", "initial.position", (0.1, 1.0), (0.1, 2.0), 0.01),
          Direction("mass", "controller.model.mass_scale", 1.0, 0.3, 0.01)]
    m = types.SimpleNamespace(camp=types.SimpleNamespace(name="mg", scenario="s", plant="ode", seed=1),
                              objectives=("near",), tolerance=0.01, budget=2, optimizer="tpe", space=None,
                              directions=ds)

    def along(w, s) -> dict:  # every key's value at s on the path of weights w: its nominal, moved by each direction
        v = {"controller.model.damping_scale": 1.0 - 0.7 * s * w[0] + 1.0 * s * w[3],
             "initial.position": [0.1 + 0.6 * s * w[1], 1.0 - 0.7 * s * w[1] + 1.0 * s * w[4]],
             "controller.rate": lattice[round(s * w[2] * 4)], "controller.model.mass_scale": 1.0 - 0.7 * s * w[5]}
        return v

    # per path, its levels' runs: held, then undecided or broken, then held again (not monotone) or nothing past
    plan = {"damp": {0.0: [(0.4, "ok")], 0.25: [(0.2, "ok"), (0.1, "ok")], 0.5: [(-0.1, "ok")],
                     0.75: [(0.3, "ok")]},
            "pos": {0.0: [(0.5, "ok")], 0.5: [(0.2, "timeout")], 1.0: [(0.6, "ok")]},
            "rate": {0.0: [(-0.2, "diverged")], 0.25: [(0.1, "ok")]},
            "damp_up": {0.0: [(0.3, "ok")], 0.5: [(0.2, "ok")], 1.0: [(0.1, "ok")]},
            "pos_up": {0.0: [(0.3, "ok")], 1.0: [(-0.3, "ok")]},
            "mass": {0.0: [(0.3, "ok")], 1.0: [(0.2, "ok")]},
            "ray0": {0.0: [(0.3, "ok")], 0.125: [(0.25, "ok")], 0.25: [(-0.5, "ok"), (0.1, "ok")]},
            "ray1": {0.0: [(0.3, "ok")], 1.0: [(0.2, "ok")]}}
    weights = {"damp": [1, 0, 0, 0, 0, 0], "pos": [0, 1, 0, 0, 0, 0], "rate": [0, 0, 1, 0, 0, 0],
               "damp_up": [0, 0, 0, 1, 0, 0], "pos_up": [0, 0, 0, 0, 1, 0], "mass": [0, 0, 0, 0, 0, 1],
               "ray0": [1.0, 0.5, 0.0, 0.5, 0.25, 0.0], "ray1": [0.0, 1.0, 1.0, 1.0, 1.0, 1.0]}
    header = ["sample", "path", "level", "generation", "seed", fsearch.ROBUSTNESS, "status", "row_crc32"]
    rows, paths, i = {}, [], 0
    start = {}  # (path, level) -> its first sample
    for name, spec in plan.items():
        kind = "ray" if name.startswith("ray") else "direction"
        p = msearch.Path_(name, kind, np.array(weights[name], dtype=float),
                          levels.Bracket(0.01, 5 if name == "rate" else None), "near")
        for s, runs in spec.items():
            lv, start[name, s] = make_level(budget=len(runs)), i
            lv.pending = ([None] * len(runs), [(i + j, {}) for j in range(len(runs))])
            for j, (r, status) in enumerate(runs):
                rows[i + j] = [str(i + j), name, repr(s), "0", "1", repr(r), status, "0"]
            lv.tell(runs)
            p.levels[s], p.simulations, i = lv, p.simulations + len(runs), i + len(runs)
            p.bracket.record(s, lv.outcome)
        paths.append(p)
    ses = types.SimpleNamespace(store=_FakeStore(header, rows), meta={})
    rec, files = msearch.summarize(m, paths, ses)

    got = {e["name"]: e for e in rec["directions"] + rec["rays"]}
    assert [e["name"] for e in rec["directions"]] == ["damp", "pos", "rate", "damp_up", "pos_up", "mass"]
    assert [e["name"] for e in rec["rays"]] == ["ray0", "ray1"]
    assert rec == json.loads(json.dumps(rec))  # what run() returns is margins.json as a reader reads it: no tuples
    assert (rec["margins"], rec["scenario"], rec["plant"], rec["seed"], rec["objectives"]) == ("mg", "s", "ode", 1,
                                                                                             ["near"])
    assert (rec["tolerance"], rec["budget"], rec["optimizer"]) == (0.01, 2, None)  # no [vary] box: no optimizer
    assert rec["held_means"] == msearch.HELD_MEANS
    for name, spec in plan.items():
        e, w, ray = got[name], weights[name], name.startswith("ray")
        outs = {s: oracle_outcome(runs) for s, runs in spec.items()}
        held = [s for s, _ in itertools.takewhile(lambda x: x[1] == levels.HELD, sorted(outs.items()))]
        h, c = (held[-1] if held else None), min((s for s, o in outs.items() if o == levels.BROKEN), default=None)
        u = min((s for s, o in outs.items() if o == levels.UNDECIDED), default=None)
        d = None if ray else ds[w.index(1)]

        def value(s):  # a direction's entry holds its own key's value; a ray's, every key's
            if s is None:
                return None
            return along(w, s) if ray else along(w, s)[d.key]

        assert e["objective"] == "near" and e["s_held"] == h and e["s_broken"] == c, name
        assert e["from"] == _approx(value(0.0)) and e["to"] == _approx(value(1.0)), name
        assert e["held_up_to"] == _approx(value(h)) and e["broken_at"] == _approx(value(c)), name
        assert e["undecided_at"] == _approx(value(u)), name
        assert e["monotone"] == (c is None or not any(o == levels.HELD and s > c for s, o in outs.items())), name
        assert e["simulations"] == sum(len(r) for r in spec.values()), name
        if ray:
            assert e["weights"] == {d.name: float(x) for d, x in zip(ds, w)} and "key" not in e
        else:
            assert (e["key"], e["lattice"]) == (d.key, d.lattice is not None) and "weights" not in e, name
        # the witnesses: the broken level's first violation, the farthest held level's smallest robustness
        if c is None:
            assert e["witness"] is None, name
        else:
            want = start[name, c] + next(j for j, (r, _) in enumerate(spec[c]) if r < 0)
            assert files[e["witness"]] == str(want).encode() and e["witness"].endswith(f"{name}-broken.toml"), name
        if h is None:
            assert e["held_scenario"] is None, name
        else:
            want = start[name, h] + min(range(len(spec[h])), key=lambda j: (spec[h][j][0], j))
            assert files[e["held_scenario"]] == str(want).encode(), name
        assert [lv["s"] for lv in e["levels"]] == sorted(spec), name
        for lv in e["levels"]:
            runs = spec[lv["s"]]
            finite = [r for r, _ in runs if not math.isnan(r)]
            assert lv["value"] == _approx(value(lv["s"])), (name, lv)
            assert (lv["outcome"], lv["runs"]) == (outs[lv["s"]], len(runs)), (name, lv)
            assert lv["robustness_min"] == (min(finite) if finite else None), (name, lv)
    # the ends are the directions' own, exactly (1.0 + (0.3 - 1.0) is not 0.3): a lattice's points, not a float near one
    assert (got["damp"]["from"], got["damp"]["to"], got["rate"]["to"]) == (1.0, 0.3, 125.0)
    assert got["pos"]["to"] == [0.7, 0.3] and got["rate"]["from"] == 1000.0
    to = dict(got["ray1"]["to"])  # a key one direction of the ray moves is that direction's end, exactly
    assert to.pop("initial.position") == pytest.approx([0.7, 1.3])  # moved by two: the sum of their steps
    assert to == {"controller.model.damping_scale": 2.0, "controller.rate": 125.0, "controller.model.mass_scale": 0.3}
    assert rec["simulated"] == i and sum(rec["status_counts"].values()) == i
    assert rec["status_counts"]["ok"] == sum(s == "ok" for runs in plan.values() for sp in runs.values()
                                             for _, s in sp)


def test_a_margin_levels_optimizer_is_told_each_generation_until_the_level_is_done():
    # a level's worst-case search learns from each generation: a robustness, or NO_ROBUSTNESS where a run has none
    told = []
    lv = make_level(budget=6)
    lv.opt = types.SimpleNamespace(tell=lambda xs, rs: told.append((list(xs), list(rs))))
    for gen, runs in enumerate(([(0.5, "ok"), (math.nan, "error")], [(0.25, "ok"), (0.75, "ok")])):
        xs = [[gen, 0.0], [gen, 1.0]]
        lv.pending = (xs, [(2 * gen + j, {}) for j in range(2)])
        lv.tell(runs)
        assert told[-1] == (xs, [r if not math.isnan(r) else msearch.NO_ROBUSTNESS for r, _ in runs])
    assert len(told) == 2 and lv.used == 4 and not lv.done and lv.outcome == levels.UNDECIDED
    assert lv.generation == 2  # evaluations.csv's generation column of the next rows
