"""Margins: the bracket along a direction, the file's checks, and a search that brackets what bisection by hand finds."""

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mjtrack.studies.margins import levels
from mjtrack.studies.margins.levels import BROKEN, HELD, UNDECIDED, Bracket
from mjtrack.studies.margins.search import ray_points

from conftest import run_cli
from test_campaign import dask_cluster, interrupt_after


def _drive(b: Bracket, outcome) -> int:
    """Run the bracket's stages against ``outcome(t)``; returns the levels evaluated."""
    n = 0
    while True:
        todo = b.next()
        if not todo:
            return n
        assert len(set(todo)) == len(todo) and all(t not in b.outcomes for t in todo)  # nothing twice
        for t in todo:
            b.record(t, outcome(t))
            n += 1


# --- the bracket ----------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(threshold=st.floats(0.0, 1.0), tol=st.floats(1e-4, 0.3))
def test_a_monotone_direction_is_bracketed_within_its_tolerance(threshold, tol):
    b = Bracket(tol)
    _drive(b, lambda t: BROKEN if t > threshold else HELD)
    h, c = b.held_up_to, b.broken_at
    assert h is not None and h <= threshold  # the nominal (t = 0) holds
    if threshold >= 1.0:
        assert h == 1.0 and c is None  # nothing broke: broken_at is null
    else:
        assert c is not None and threshold < c and c - h <= tol
    assert b.monotone


@settings(max_examples=200, deadline=None)
@given(points=st.integers(2, 5000), k=st.integers(0, 5000))
def test_a_lattice_direction_ends_on_neighbouring_lattice_points(points, k):
    k = min(k, points - 1)  # lattice points 0..k hold, the rest break
    b = Bracket(0.0, points)
    _drive(b, lambda t: HELD if round(t * (points - 1)) <= k else BROKEN)
    assert round(b.held_up_to * (points - 1)) == k
    assert all(abs(t * (points - 1) - round(t * (points - 1))) < 1e-9 for t in b.outcomes)  # lattice points only
    if k == points - 1:
        assert b.broken_at is None
    else:
        assert round(b.broken_at * (points - 1)) == k + 1


@settings(max_examples=200, deadline=None)
@given(a=st.floats(0.05, 0.9), width=st.floats(0.01, 0.5), tol=st.floats(1e-3, 0.05))
def test_a_violation_nearer_than_a_held_level_is_reported_not_hidden(a, width, tol):
    # broken only on (a, a + width): a held level past it makes the direction non-monotone
    b = Bracket(tol)
    _drive(b, lambda t: BROKEN if a < t < a + width else HELD)
    c = b.broken_at
    if c is None:  # the scan's levels and the bisection can step over a pocket narrower than the scan
        assert b.held_up_to == 1.0
        return
    assert a < c < a + width and b.held_up_to < c and c - b.held_up_to <= tol
    past = any(o == HELD and t > c for t, o in b.outcomes.items())
    assert b.monotone is (not past)
    if a + width < 1.0 - 1.0 / levels.SCAN:
        assert past and not b.monotone  # a scan level past the pocket held


def test_the_nominal_level_breaking_ends_the_search_at_once():
    b = Bracket(0.01)
    n = _drive(b, lambda t: BROKEN)
    assert n == levels.SCAN + 1 and b.held_up_to is None and b.broken_at == 0.0 and b.monotone


def test_an_undecided_level_ends_the_held_stretch_but_is_not_broken_at():
    b = Bracket(0.01)
    _drive(b, lambda t: UNDECIDED if 0.3 < t < 0.6 else BROKEN if t >= 0.6 else HELD)
    assert 0.3 - 0.01 <= b.held_up_to <= 0.3 and b.broken_at == 0.625  # the scan's first broken level


def test_a_run_that_did_not_end_ok_never_holds_a_level():
    # A diverged run whose bound was still kept when MuJoCo reset it counted as held, and a shipped
    # scenario's period margin read 200 ms where every run past 52 ms diverged.
    nan = float("nan")
    assert levels.outcome([(0.5, "ok"), (0.2, "ok")]) == HELD
    for bad in ("diverged", "error", "timeout", "invalid", "lost"):
        assert levels.outcome([(0.5, "ok"), (0.4, bad)]) == UNDECIDED, bad
        assert levels.outcome([(nan, bad)]) == UNDECIDED, bad
        # a violation before it ended breaks the level only if the run is judged (mjtrack.verdict.statuses): a
        # diverged run's is the vehicle's; an error's or a timeout's robustness is no data
        assert levels.outcome([(0.5, "ok"), (-0.1, bad)]) == (BROKEN if bad == "diverged" else UNDECIDED), bad
    assert levels.outcome([(-0.0, "ok")]) == HELD  # zero is no violation
    assert levels.outcome([(-1e-300, "ok")]) == BROKEN
    assert levels.outcome([]) == UNDECIDED


def _stages(b: Bracket, outcome) -> int:
    """The stages the bracket's search takes against ``outcome(t)`` (the scan included)."""
    n = 0
    while todo := b.next():
        for t in todo:
            b.record(t, outcome(t))
        n += 1
    return n


@pytest.mark.parametrize("tol", [0.3, 0.2, 0.1, 0.05, 0.02, 0.01, 0.003, 1e-3, 1e-4, 1e-6])
def test_a_continuous_directions_stages_are_the_scan_then_a_quarter_of_the_bracket_a_stage(tol):
    # the plan (margins.search.planned, the budget check's "may make up to") takes this bound; counted here by hand:
    # the scan leaves a bracket 1/8 wide, each later stage a quarter of it, until it is at most the tolerance
    width, want = 1.0 / levels.SCAN, 1
    while width > tol:
        width, want = width / levels.SPLIT, want + 1
    assert Bracket(tol).stages_at_most() == want and isinstance(want, int)
    for threshold in (0.0123, 0.3377, 0.71, 0.9871):  # a threshold on no level: every stage narrows the bracket
        b = Bracket(tol)
        assert _stages(b, lambda t: BROKEN if t > threshold else HELD) == want, threshold
        assert b.broken_at - b.held_up_to <= tol


@functools.cache
def _closing(n: int) -> int:
    """The most stages that close a lattice bracket n intervals wide: each cuts it at SPLIT - 1 evenly spaced lattice
    points, and any of the pieces can be the next bracket (a held level, then a broken one, as a threshold between
    them makes it)."""
    if n <= 1:
        return 0
    ends = [0, *sorted({round(n * k / levels.SPLIT) for k in range(1, levels.SPLIT)} - {0, n}), n]
    return 1 + max(_closing(b - a) for a, b in zip(ends, ends[1:]))


def _lattice_worst(points: int) -> int:
    """The most stages a lattice direction's search can take, from the module's rule alone: the scan, then
    ``_closing`` of the widest-closing interval between two of its levels."""
    scan = sorted({round(j * (points - 1) / levels.SCAN) for j in range(levels.SCAN + 1)})
    return 1 + max(_closing(b - a) for a, b in zip(scan, scan[1:]))


@pytest.mark.parametrize("points", [2, 3, 9, 10, 17, 40, 64, 65, 200, 513])
def test_a_lattice_directions_worst_search_is_the_rules(points):
    # every threshold on the lattice: the search that takes the most stages takes what the rule says, no more
    taken = [_stages(Bracket(0.0, points), lambda t, k=k: HELD if round(t * (points - 1)) <= k else BROKEN)
             for k in range(points)]
    assert max(taken) == _lattice_worst(points)


def test_a_lattice_directions_plan_is_its_worst_search():
    # a search that took more stages than planned (margins.search.planned) would ask for a sample number the plan
    # has no room for: every lattice a margins file may have, up to MAX_LATTICE points
    from mjtrack.studies.margins.spec import MAX_LATTICE

    bound = {p: Bracket(0.0, p).stages_at_most() for p in range(2, MAX_LATTICE + 1)}
    assert all(isinstance(n, int) for n in bound.values())  # a count: the plan's sample numbers are a range of it
    # no fewer stages than the worst search, and no more: the plan is the budget check's "may make up to N runs"
    # (which refuses a file past campaign.spec.MAX_RUNS) and the progress bar's total, so a bound past the worst
    # search would refuse files whose search fits
    wrong = [(p, n, _lattice_worst(p)) for p, n in bound.items() if n != _lattice_worst(p)]
    assert not wrong, wrong[:5]


def test_a_bracket_of_outcomes_read_back_is_the_brackets_of_the_same_outcomes():
    # outcomes equal to the module's, not the same objects: read back from margins.json, as a tool reading it would
    read = json.loads(json.dumps({"0.0": HELD, "0.25": BROKEN, "0.5": HELD}))
    b = Bracket(0.01)
    for t, o in read.items():
        b.record(float(t), o)
    assert (b.held_up_to, b.broken_at, b.monotone) == (0.0, 0.25, False)
    assert b.next() == [0.0625, 0.125, 0.1875]


def test_an_unknown_outcome_is_refused():
    with pytest.raises(ValueError):
        Bracket(0.1).record(0.5, "fine")


@pytest.mark.parametrize("k", [1, 3, 8, 9])
def test_rays_lie_on_the_far_boundary_spread_evenly(k):
    p = ray_points(k, 2)
    assert p.shape == (k, 2) and np.allclose(p.max(axis=1), 1.0) and (p > 0).all()
    arc = [q[1] if q[0] == 1.0 else 2.0 - q[0] for q in p]  # arc length along the boundary
    assert np.allclose(np.diff(arc), 2.0 / k) and np.isclose(arc[0], 1.0 / k)
    p3 = ray_points(k, 3)
    assert p3.shape == (k, 3) and np.allclose(p3.max(axis=1), 1.0) and (p3 >= 0).all()
    assert len({tuple(q) for q in p3}) == k


# --- the file --------------------------------------------------------------------------------------

FILE = """
name = "m"
description = "a short hovercraft run under a drag mismatch"
scenario = "hovercraft_unicycle"
seed = 3
timeout_s = 300.0

[set]
duration = {duration}
{extra}
[margins]
objective = "theorem1.error_bound"
tolerance = {tolerance}
{margins}
[margins.directions]
{directions}
"""
DAMPING = '"controller.model.damping_scale" = { from = 1.0, to = 0.3 }'


def _file(tmp_path, duration=6.0, tolerance=0.02, directions=DAMPING, extra="", margins="", name="m.toml") -> Path:
    p = tmp_path / name
    p.write_text(FILE.format(duration=duration, tolerance=tolerance, directions=directions, extra=extra,
                             margins=margins))
    return p


@pytest.mark.parametrize("directions, margins, extra, message", [
    ('"controller.model.damping_scale" = { from = 1.0 }', "", "",
     'margins.directions."controller.model.damping_scale".to: is required'),
    ('"controller.model.damping_scale" = { from = 1.0, to = 1.0 }', "", "",
     'margins.directions."controller.model.damping_scale".to: equals from'),
    ('"controller.model.damping_scale" = { from = 1.0, to = "low" }', "", "",
     'margins.directions."controller.model.damping_scale".to: expected a finite number'),
    ('"controller.model.damping_scale" = { from = 1.0, to = 0.3, step = 2 }', "", "",
     'margins.directions."controller.model.damping_scale".step: unknown key (accepted: key, from, to, tolerance)'),
    ('"controller.nothing" = { from = 1.0, to = 0.3 }', "", "", 'margins.directions."controller.nothing"'),
    ('"controller.rate" = { from = 1000.0, to = 300.0 }', "", "",
     'margins.directions."controller.rate".to: expected a rate that divides the physics rate 1000 Hz'),
    ('"disturbance.input_delay" = { from = 0.0, to = 0.0105 }', "", "",
     'margins.directions."disturbance.input_delay".to: expected a whole number of physics steps'),
    ('"controller.model.damping_scale" = { from = 1.0, to = -0.5 }', "", "",
     'margins.directions."controller.model.damping_scale".to: -0.5 is not a valid value'),
    (DAMPING, "budget = 4", "", "margins.budget: applies only with a [vary] box"),
    (DAMPING, "rays = 4", "", "margins.rays: needs two directions or more"),
    (DAMPING, 'speed = 1', "", "margins.speed: unknown key (accepted: objective, tolerance, budget, rays, directions)"),
    (DAMPING, "", '"controller.model.damping_scale" = 0.5',
     'margins.directions."controller.model.damping_scale": controller.model.damping_scale is also in [set]'),
    ("", "", "", "margins.directions: expected a table [margins.directions] with at least one direction"),
    # the twelfth pass: a direction named as the search names its rays (or NAME--OBJECTIVE) shared their files
    ('ray0 = { key = "controller.model.damping_scale", from = 1.0, to = 0.3 }', "", "",
     "margins.directions.ray0: a direction's name may not be rayK"),
    ('Ray12 = { key = "controller.model.damping_scale", from = 1.0, to = 0.3 }', "", "",
     "margins.directions.Ray12: a direction's name may not be rayK"),
    ('"d--theorem1.decay" = { key = "controller.model.damping_scale", from = 1.0, to = 0.3 }', "", "",
     "margins.directions.d--theorem1.decay: a direction's name may not be rayK"),
    (DAMPING, "budget = 100000000", '[vary]\n"initial.yaw" = { uniform = [-0.3, 0.3] }',
     "margins.budget: the search may make up to"),
])
def test_a_bad_margins_table_is_one_line_and_writes_nothing(tmp_path, capsys, directions, margins, extra, message):
    f = _file(tmp_path, directions=directions, margins=margins, extra=extra)
    code, out, err = run_cli(["margins", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_a_margins_file_is_refused_by_campaign_and_falsify(tmp_path, capsys):
    f = _file(tmp_path)
    for command in ("campaign", "falsify"):
        code, _, err = run_cli([command, str(f), "--out", str(tmp_path / "o")], capsys)
        assert code == 2 and "this is a margins file: run it with mjtrack margins" in err, err


@pytest.mark.parametrize("objective, message", [
    ('["theorem1.decay", "theorem1.decay"]', "margins.objective: expected distinct objectives"),
    ('["theorem1.decay", "settles"]', "margins.objective: expected one of theorem1.error_bound, theorem1.decay"),
    ("[]", "margins.objective: expected one of"),
])
def test_a_bad_objective_list_is_one_line(tmp_path, capsys, objective, message):
    f = _file(tmp_path)
    f.write_text(f.read_text().replace('objective = "theorem1.error_bound"', f"objective = {objective}"))
    code, _, err = run_cli(["margins", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_a_tolerance_that_is_not_positive_is_refused(tmp_path, capsys):
    code, _, err = run_cli(["margins", str(_file(tmp_path, tolerance=0.0)), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "margins.tolerance: expected a positive number" in err, err


# --- runs ------------------------------------------------------------------------------------------

def _robustness(tmp_path, capsys, damping: float, duration: float) -> float:
    """The error bound's robustness of one ordinary run at this damping scale (what a user would bisect on)."""
    from mjtrack.inputs import scenario as scenario_mod
    from mjtrack.support.shipped import find

    raw = scenario_mod.load(find("hovercraft_unicycle"), [f"duration={duration}",
                                                          f"controller.model.damping_scale={damping!r}"])
    p = tmp_path / f"s{damping!r}.toml"
    p.write_text(scenario_mod.dumps(raw))
    out = tmp_path / f"run{damping!r}"
    code, _, err = run_cli(["run", str(p), "--out", str(out), "--no-figures"], capsys)
    assert code == 0, err
    return json.loads((out / "summary.json").read_text())["theorem1"]["error_bound"]["robustness"]


def _result(d: Path) -> dict:
    r = json.loads((d / "margins.json").read_text())
    r.pop("wall_time_s"), r.pop("provenance")
    return r


@pytest.mark.physics
def test_margins_brackets_the_threshold_a_hand_bisection_finds(tmp_path, capsys):
    # 20 s from the shipped start: the bound breaks once the controller underrates the drag by about 30 %
    f = _file(tmp_path, duration=20.0, tolerance=0.01)
    code, out, err = run_cli(["margins", str(f), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 0, err
    assert "not a proof" in out  # the CLI line says what held means
    r = _result(tmp_path / "o")
    (d,) = r["directions"]
    held, broken = d["held_up_to"], d["broken_at"]
    assert broken is not None and 0 < held - broken <= 0.01 and d["monotone"]
    # bisection by hand, on ordinary runs, from the ends of the direction
    lo, hi = 0.3, 1.0  # broken, held
    assert _robustness(tmp_path, capsys, lo, 20.0) < 0 <= _robustness(tmp_path, capsys, hi, 20.0)
    while hi - lo > 0.002:
        mid = 0.5 * (lo + hi)
        if _robustness(tmp_path, capsys, mid, 20.0) < 0:
            lo = mid
        else:
            hi = mid
    assert broken <= hi and held >= lo  # the same threshold, within the file's tolerance of either end
    # the witness reruns violated, the held scenario held
    for name, sign in ((d["witness"], -1), (d["held_scenario"], 1)):
        out = tmp_path / f"re-{Path(name).stem}"
        assert run_cli(["run", str(tmp_path / "o" / name), "--out", str(out), "--no-figures"], capsys)[0] == 0
        rob = json.loads((out / "summary.json").read_text())["theorem1"]["error_bound"]["robustness"]
        assert math.copysign(1, rob) == sign, (name, rob)
    assert r["held_means"].endswith("not a proof")


@pytest.mark.physics
def test_a_direction_that_never_breaks_reports_broken_at_null(tmp_path, capsys):
    f = _file(tmp_path, duration=3.0, directions='"controller.model.mass_scale" = { from = 1.0, to = 1.2 }')
    code, _, err = run_cli(["margins", str(f), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 0, err
    (d,) = _result(tmp_path / "o")["directions"]
    assert d["broken_at"] is None and d["witness"] is None and d["held_up_to"] == 1.2
    assert d["simulations"] == levels.SCAN + 1 and all(lv["outcome"] == HELD for lv in d["levels"])


TWO = DAMPING + '\n"controller.rate" = { from = 1000.0, to = 50.0 }'
VARY = '[vary]\n"initial.yaw" = { uniform = [-0.3, 0.3] }\n'


@pytest.mark.physics
def test_one_result_for_one_or_two_workers_a_dask_cluster_and_a_resume(tmp_path, capsys):
    f = _file(tmp_path, duration=3.0, tolerance=0.1, directions=TWO, margins="budget = 3\nrays = 2", extra=VARY)
    for w in ("1", "2"):
        code, _, err = run_cli(["margins", str(f), "--out", str(tmp_path / f"w{w}"), "--workers", w, "--quiet"],
                               capsys)
        assert code == 0, err
    whole = _result(tmp_path / "w1")
    assert _result(tmp_path / "w2") == whole
    assert len(whole["rays"]) == 2 and all(x["held_scenario"] for x in whole["rays"])
    assert (tmp_path / "w1" / "figures" / "region.png").stat().st_size > 0
    with dask_cluster(workers=2) as address:
        code, _, err = run_cli(["margins", str(f), "--out", str(tmp_path / "dask"), "--scheduler", address,
                                "--quiet"], capsys)
        assert code == 0, err
    assert _result(tmp_path / "dask") == whole
    part = tmp_path / "part"
    interrupt_after(["margins", str(f), "--out", str(part), "--quiet", "--workers", "2"], part, 6, tmp_path,
                    table="evaluations.csv", wait_s=300)
    assert not (part / "margins.json").exists()
    code, _, err = run_cli(["margins", str(f), "--out", str(part), "--resume", "--quiet"], capsys)
    assert code == 0, err
    assert _result(part) == whole
