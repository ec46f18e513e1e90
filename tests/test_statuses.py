"""One status table (``mjtrack.verdict.statuses``): only a judged run has a robustness, a verdict or a requirement value.

A Hypothesis property builds tables of rows over every status, with robustness, verdict and requirement
cells of every sign (and empty), and holds each reader to the table: the falsification's robustness,
the campaign's requirement and Theorem 1 tallies, and a margin level's outcome, each against plain
counting done here.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from mjtrack.verdict import statuses
from mjtrack.studies.campaign import report
from mjtrack.studies.falsify import search
from mjtrack.studies.margins import levels

CELLS = st.one_of(st.just(""), st.just(None), st.sampled_from([-1.5, -1e-9, 0.0, -0.0, 1e-9, 2.0]),
                  st.floats(allow_nan=True, allow_infinity=True))
ROW = st.fixed_dictionaries({"status": st.sampled_from(statuses.STATUSES), "req": CELLS,
                             "holds": st.sampled_from(["true", "false", ""])})


def _text(cell) -> str:
    """A cell as runs.csv holds it."""
    return "" if cell is None or (isinstance(cell, float) and math.isnan(cell)) else repr(cell)


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(ROW, max_size=12))
def test_every_reader_counts_only_the_judged_rows(rows):
    judged = [r for r in rows if r["status"] in ("ok", "diverged")]

    def number(cell):
        return None if cell in ("", None) or not math.isfinite(cell) else cell

    # the falsification's (and margins') robustness: the objective's value only where the run is judged
    for r in rows:
        got = search.robustness("req", {"status": r["status"], "requirements.req": r["req"]})
        want = number(r["req"]) if r in judged else None
        assert (math.isnan(got) and want is None) or got == want

    # the campaign's requirement tally, from runs.csv's text
    table = [{"sample": str(i), "status": r["status"], "requirements.req": _text(r["req"])} for i, r in enumerate(rows)]
    counts = report.requirement_counts(table)["req"] if table else None
    values = [number(r["req"]) for r in rows if r in judged and number(r["req"]) is not None]
    if table:
        assert counts["runs"] == len(values)
        assert counts["violated"] == sum(v < 0 for v in values)
        assert counts["satisfied"] == sum(v >= 0 for v in values)
        ran = [r for r in rows if r["status"] not in ("invalid", "lost")]
        assert counts["undecided"] == len(ran) - len(values)

    # Theorem 1's tally: a certified, non-vacuous row of the law counts only if judged
    law = [{"sample": str(i), "status": r["status"], "theorem1.certified": "true", "theorem1.vacuous": "false",
            "theorem1.plant": "mujoco", **{c: r["holds"] for c in report.CHECK_COLUMNS.values()},
            **{c: "" for c in ("theorem1.error_bound.margin_min", "theorem1.decay.margin_min",
                               "theorem1.decay.lambda_measured_per_s", "theorem1.epsilon_m", "theorem1.lambda_per_s")}}
           for i, r in enumerate(rows)]
    v = report.verdicts(law)
    decided = [r["holds"] for r in judged if r["holds"] != ""]
    assert v["judged"] == len(judged) and v["runs_with_law"] == len(rows)
    assert v["checks"]["holds"]["runs"] == len(decided)
    assert v["checks"]["holds"]["violated"] == decided.count("false")

    # a margin level: broken by a judged violation only, held only if every run is ok with a robustness
    runs = [(search.robustness("req", {"status": r["status"], "requirements.req": r["req"]}), r["status"])
            for r in rows]
    broken = any(v is not None and v < 0 for v in (number(r["req"]) for r in judged))
    held = bool(rows) and all(r["status"] == "ok" and number(r["req"]) is not None for r in rows)
    assert levels.outcome(runs) == (levels.BROKEN if broken else levels.HELD if held else levels.UNDECIDED)


def test_a_margin_level_is_not_broken_by_an_error_rows_robustness():
    # the mutant "broken if any r < 0, whatever the status" fails here
    assert levels.outcome([(-1.0, "error"), (0.5, "ok")]) == levels.UNDECIDED
    assert levels.outcome([(-1.0, "timeout")]) == levels.UNDECIDED
    assert levels.outcome([(-1.0, "diverged")]) == levels.BROKEN


@pytest.mark.parametrize("status", ["error", "timeout"])
def test_a_summary_cut_short_has_no_requirement_values(status):
    from mjtrack.outputs.summary import summarize
    from mjtrack.verdict.requirements import parse_table, signals
    from mjtrack.sim.runner import Result

    import numpy as np

    sig = signals(2, ["left", "right"], 3)
    cols = ["t", "x", "y", "yaw", "x_d", "y_d", "xdot_d", "ydot_d", "e_x", "e_y", "u", "v", "r", "u1", "u2",
            "V3", "V3_dot", "sigma_min_B", "ctrl[0]", "ctrl[1]", "qpos_0", "qpos_1", "qpos_2"]
    log = np.zeros((3, len(cols)))
    log[:, 0] = [0.0, 0.1, 0.2]
    log[:, cols.index("e_x")] = 5.0
    result = Result(cols, log, status, "cut short", 20, 0.1, 5.0, 0.0, 0.0)
    reqs = parse_table({"near": "always (err <= 1.0)"}, sig)
    s = summarize(result, "s", "hovercraft", "mujoco", 1.0, reqs, sig)
    assert s["requirements"] == {"near": None}
    ok = summarize(Result(cols, log, "ok", "", 20, 0.1, 5.0, 0.0, 0.0), "s", "hovercraft", "mujoco", 0.2, reqs, sig)
    assert ok["requirements"]["near"] == pytest.approx(-4.0)


@pytest.mark.physics
def test_a_controller_that_raises_falsifies_nothing(tmp_path, capsys, monkeypatch):
    # Falsification counted error rows as violations: a controller that raises at 0.5 s "falsified" every trial
    # of a reach requirement, which the cut log had not reached.
    import json

    from conftest import ROOT, run_cli
    from test_isolation import _scenario

    monkeypatch.syspath_prepend(str(ROOT / "tests" / "data"))
    _scenario(tmp_path / "user.toml", "ctl_example:RaisesLater")
    (tmp_path / "f.toml").write_text('name = "f"\nscenario = "user.toml"\nseed = 1\n[set]\nduration = 1.0\n'
                                     '[vary]\n"initial.position" = { uniform = [[-1.0, -1.0], [1.0, 1.0]] }\n'
                                     '[requirements]\nreach = "eventually (err <= 0.001)"\n'
                                     '[falsify]\nobjective = "reach"\nbudget = 2\ntrials = 1\npopulation = 2\n')
    code, out, err = run_cli(["falsify", str(tmp_path / "f.toml"), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 0, err
    r = json.loads((tmp_path / "o" / "falsify.json").read_text())
    assert r["status_counts"]["error"] == 2 and r["falsified_trials"] == 0


def test_a_falsifications_counts_are_of_the_rows_its_trials_used():
    # After a worker was killed, --resume kept two stale rows: status_counts said 24 where 22 ran.
    from types import SimpleNamespace

    from mjtrack.studies.campaign.store import Store

    class _Store:
        header = ["sample", "trial", "generation", "seed", "robustness", "status", "message"]
        _status = 5
        rows = {i: [str(i), "0", "0", "1", "0.5", "ok" if i < 3 else "error", ""] for i in range(6)}
        counts = {"ok": 3, "error": 3}
        counts_of = Store.counts_of

    f = SimpleNamespace(camp=SimpleNamespace(name="f", scenario="s", plant="mujoco", seed=1), objective="near",
                        optimizer="tpe", budget=4, trials=1, population=2, space=SimpleNamespace(dim=1))
    trial = search._Trial(0)
    for i in range(4):  # samples 4 and 5 are on disk from the run before, and no trial asked for them
        trial.seen(i, 0.5)
    r = search.summarize(f, [trial], SimpleNamespace(store=_Store(), meta={}))
    assert r["simulated"] == 4 and sum(r["status_counts"].values()) == 4
    assert r["status_counts"]["ok"] == 3 and r["status_counts"]["error"] == 1


def test_a_witness_replays_on_the_plant_its_search_ran_on(tmp_path):
    # report.html's command for a continuous-plant witness lacked --plant continuous: it replayed on MuJoCo.
    from mjtrack.inputs import provenance
    from mjtrack.outputs import report as page

    inputs = {"provenance": {"inputs": provenance.now(dict.fromkeys(provenance.VERSION_LABELS))}}
    (tmp_path / "witnesses").mkdir()
    for name in ("trial0", "d-broken", "d-held"):  # a command names only a witness that is there
        (tmp_path / "witnesses" / f"{name}.toml").write_text('name = "w"\n')
    for plant, flag in (("continuous", ["--plant", "continuous"]), ("ode", ["--plant", "ode"]), ("mujoco", [])):
        f = page._falsify(tmp_path, {"plant": plant, "per_trial": [{"trial": 0, "witness": "witnesses/trial0.toml"}],
                                     **inputs}, tmp_path)
        m = page._margins(tmp_path, {"plant": plant, "directions": [{"name": "d", "witness": "witnesses/d-broken.toml",
                                                                     "held_scenario": "witnesses/d-held.toml"}],
                                     **inputs}, tmp_path)
        import shlex

        commands = [f["trials"][0]["command"], *(p[w] for p in m["margins"]["paths"] for w in ("witness", "held_scenario"))]
        for c in commands:
            argv = shlex.split(c)
            assert argv[:2] == ["mjtrack", "run"] and (argv[3:5] == flag if flag else "--plant" not in argv), c


@pytest.mark.physics
def test_a_campaigns_sample_command_replays_from_anywhere(tmp_path, capsys, monkeypatch):
    # The report's --sample command named the directory's campaign.toml, whose relative scenario path then
    # resolved against the output directory and failed.
    import shlex

    from conftest import ROOT, run_cli

    (tmp_path / "src").mkdir()
    scen = (ROOT / "scenarios" / "hovercraft_unicycle.toml").read_text()
    (tmp_path / "src" / "mine.toml").write_text(scen)
    (tmp_path / "src" / "c.toml").write_text('name = "c"\nscenario = "mine.toml"\nsamples = 2\nseed = 1\n'
                                             '[set]\nduration = 0.2\n[vary]\n"initial.yaw" = { uniform = [-1.0, 1.0] }\n')
    code, _, err = run_cli(["campaign", str(tmp_path / "src" / "c.toml"), "--out", str(tmp_path / "o"), "--quiet"],
                           capsys)
    assert code == 0, err
    from mjtrack.outputs import report as page
    import json

    agg = json.loads((tmp_path / "o" / "campaign.json").read_text())
    command = page._campaign(tmp_path / "o", agg, tmp_path / "o")["samples"][0]["command"]
    argv = shlex.split(command)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    code, out, err = run_cli(argv[1:], capsys)
    assert code == 0, err
