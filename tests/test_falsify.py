"""Falsification and STL requirements: the box, the optimizers, the robustness, and one result for any backend."""

import csv
import json
import math
import statistics
import tomllib
import types
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.verdict import requirements
from mjtrack.studies.campaign.spec import Distribution
from mjtrack.errors import ConfigError
from mjtrack.studies.falsify import optimizers, search
from mjtrack.studies.falsify.space import Space

from conftest import StubLog, run_cli
from test_campaign import dask_cluster, interrupt_after

FILE = """
name = "tiny"
description = "short hovercraft runs under model mismatch"
scenario = "hovercraft_unicycle"
seed = 5

[set]
duration = {duration}

[vary]
"initial.position" = {{ uniform = [[-5.0, -5.0], [5.0, 5.0]] }}
"controller.model.damping_scale" = {{ uniform = [0.2, 1.5] }}

[requirements]
near = "always (err <= 4.5)"
{extra}
[falsify]
objective = "{objective}"
budget = {budget}
trials = 2
population = 3
optimizer = "{optimizer}"
"""


def _file(tmp_path, duration=3.0, objective="near", budget=6, optimizer="cmaes", extra="", name="f.toml") -> Path:
    p = tmp_path / name
    p.write_text(FILE.format(duration=duration, objective=objective, budget=budget, optimizer=optimizer,
                             extra=extra))
    return p


def _result(d: Path) -> dict:
    """falsify.json without its wall time and provenance (the command line and start time): the values
    that are measured or recorded rather than computed."""
    r = json.loads((d / "falsify.json").read_text())
    r.pop("wall_time_s"), r.pop("provenance")
    return r


def _evaluations(d: Path) -> str:
    return "\n".join(line.rsplit(",", 1)[0] for line in (d / "evaluations.csv").read_text().splitlines())


# --- the box ---------------------------------------------------------------------------------------

def test_the_cube_maps_onto_each_distribution_exactly():
    vary = {"a": Distribution("uniform", (-2.0, 6.0), None),
            "b": Distribution("loguniform", (0.01, 100.0), None),
            "c": Distribution("uniform", ((0.0, 10.0), (1.0, 20.0)), 2),
            "d": Distribution("uniform", (2.0, 2.0), 3),
            "e": Distribution("choice", ("x", "y", "z"), None),
            "q": Distribution("uniform_rotation", (), 4)}
    s = Space.of(vary)
    assert s.dim == 1 + 1 + 2 + 3 + 1 + 3
    lo, hi, mid = s.values(np.zeros(s.dim)), s.values(np.ones(s.dim)), s.values(np.full(s.dim, 0.5))
    assert (lo["a"], hi["a"], mid["a"]) == (-2.0, 6.0, 2.0)
    assert_allclose([lo["b"], mid["b"], hi["b"]], [0.01, 1.0, 100.0], rtol=1e-14)  # the geometric mean at 0.5
    assert lo["c"] == [0.0, 10.0] and hi["c"] == [1.0, 20.0]
    assert (lo["e"], mid["e"], hi["e"]) == ("x", "y", "z")  # three equal parts, the top edge in the last
    e = [s.values(np.full(s.dim, u))["e"] for u in (0.2, 0.34, 0.65, 0.7)]
    assert e == ["x", "y", "y", "z"]  # [0, 1/3), [1/3, 2/3), [2/3, 1]
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = s.values(rng.random(s.dim))
        assert_allclose(np.linalg.norm(v["d"]), 2.0, rtol=1e-14)
        assert_allclose(np.linalg.norm(v["q"]), 1.0, rtol=1e-14) and v["q"][0] >= 0


def test_a_uniform_point_of_the_cube_is_a_uniform_direction():
    # Archimedes: z = 2u - 1 is uniform on [-1, 1] for a uniform direction on the sphere, and the mean is 0.
    s = Space.of({"v": Distribution("uniform", (1.0, 1.0), 3)})
    d = np.array([s.values(x)["v"] for x in np.random.default_rng(1).random((4000, 3))])
    assert_allclose(d.mean(axis=0), 0.0, atol=0.05)  # 3 sigma of a mean of 4000 unit components is 0.03
    assert_allclose((d[:, 2] < 0.5).mean(), 0.75, atol=0.03)  # P(z < 1/2) = 3/4 on the sphere


def test_the_nominal_point_is_the_scenarios_values_inside_the_box():
    vary = {"a": Distribution("uniform", (-2.0, 6.0), None),
            "b": Distribution("loguniform", (0.01, 100.0), None),
            "c": Distribution("uniform", ((0.0, 10.0), (1.0, 20.0)), 2),
            "e": Distribution("choice", ("x", "y", "z"), None),
            "out": Distribution("uniform", (5.0, 6.0), None),
            "q": Distribution("uniform_rotation", (), 4)}
    s = Space.of(vary)
    base = {"a": 4.0, "b": 1.0, "c": [0.25, 12.5], "e": "z", "out": 7.0, "q": [1.0, 0.0, 0.0, 0.0]}
    x = s.nominal(base)
    assert_allclose(x, [0.75, 0.5, 0.25, 0.25, 5 / 6, 0.5, 0.5, 0.5, 0.5], rtol=1e-14)
    back = s.values(x)
    assert back["a"] == 4.0 and back["e"] == "z" and back["c"] == [0.25, 12.5]
    assert_allclose(back["b"], 1.0, rtol=1e-14)
    assert back["out"] == 5.5  # outside the box: its centre
    assert_allclose(s.nominal({}), 0.5)  # no value given: the centre


@pytest.mark.parametrize("kind", ["uniform", "loguniform"])
def test_the_nominal_point_maps_back_to_its_value(kind):
    rng = np.random.default_rng(3)
    for _ in range(200):
        lo = float(rng.uniform(0.01, 5.0))
        hi = lo + float(rng.uniform(1e-6, 50.0))
        v = float(rng.uniform(lo, hi))
        s = Space.of({"k": Distribution(kind, (lo, hi), None)})
        x = s.nominal({"k": v})
        assert 0.0 <= x[0] <= 1.0
        assert_allclose(s.values(x)["k"], v, rtol=1e-9)


def test_an_unbounded_distribution_is_refused():
    with pytest.raises(ConfigError, match=r'vary."a".normal: is unbounded'):
        Space.of({"a": Distribution("normal", (0.0, 1.0), None)})


# --- the optimizers --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", optimizers.OPTIMIZERS)
def test_a_trial_is_a_function_of_its_seed_alone(name):
    if name == "gp":
        pytest.importorskip("torch", reason="gp is optuna's GPSampler, which needs PyTorch (not a dependency)")
    # numpy's global generator is moved between asks, as other code in the process might: cma draws from
    # it, and must not see that.
    def asks(disturb):
        opt = optimizers.make(name, 4, 5, seed=7, trial=2)
        out = []
        for g in range(3):
            if disturb:
                np.random.seed(g + 100)
                np.random.random(17)
            xs = opt.ask()
            out.append(np.array(xs))
            opt.tell(xs, [float(np.sum((x - 0.9) ** 2)) for x in xs])
        return out

    a, b = asks(False), asks(True)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert all(((x >= 0) & (x <= 1)).all() for x in a)
    other = optimizers.make(name, 4, 5, seed=7, trial=3).ask()
    assert not np.array_equal(np.array(other), a[0])  # another trial, another stream


def test_a_generation_is_cmaes_population_but_for_the_model_based_samplers():
    assert [optimizers.default_population(d) for d in (1, 2, 3, 9, 100)] == [4, 6, 7, 10, 17]  # 4 + floor(3 ln d)
    for name in optimizers.SEQUENTIAL:
        assert [optimizers.default_population(d, name) for d in (1, 2, 9, 100)] == [4] * 4
    assert optimizers.default_population(9, "random") == optimizers.default_population(9, "cmaes") == 10


def test_cmaes_finds_the_corner_random_sampling_misses():
    # A violation in a corner of 0.05^3 of the cube: CMA-ES reaches it in a few generations, uniform
    # sampling almost never (each point has a 1.25e-4 chance).
    def trial(name, k):
        opt = optimizers.make(name, 3, 8, seed=1, trial=k)
        for n in range(0, 200, 8):
            xs = opt.ask()
            fs = [float(np.max(x - 0.05)) for x in xs]  # < 0 only where every coordinate < 0.05
            if min(fs) < 0:
                return True
            opt.tell(xs, fs)
        return False

    assert sum(trial("cmaes", k) for k in range(10)) >= 8
    assert sum(trial("random", k) for k in range(10)) <= 2


# --- the robustness --------------------------------------------------------------------------------

def test_theorem1s_robustness_is_the_verdicts():
    # its sign against the verdict's: tests/test_theorem1.py
    for status in ("ok", "diverged"):
        r = search.robustness("theorem1.error_bound", {"status": status, "theorem1.error_bound.robustness": -0.25,
                                                       "theorem1.error_bound.margin_min": 0.5})
        assert r == -0.25
        assert math.isnan(search.robustness("theorem1.decay", {"status": status, "theorem1.decay.robustness": None}))
        assert search.robustness("near", {"status": status, "requirements.near": -0.25}) == -0.25
    for status in ("error", "timeout", "invalid", "lost", ""):  # a run cut short is no violation (mjtrack.verdict.statuses)
        assert math.isnan(search.robustness("near", {"status": status, "requirements.near": -0.25}))


def test_a_trial_counts_the_simulations_to_its_first_violation():
    t = search._Trial(0)
    for i, r in enumerate([0.3, 0.2, -0.1, -0.5, 0.4]):
        t.seen(i, r)
    assert t.first == 3 and t.used == 5 and t.best == -0.5 and t.best_at == 3
    assert t.curve == [0.3, 0.2, -0.1, -0.5, -0.5]


class _Executor:
    """The campaign's executors as ``search.search`` sees them: each (sample, values) run, its row handed to
    ``on_done``. A run's status and robustness are the test's functions of its sample and drawn values."""

    def __init__(self, robust, status):
        self.robust, self.status, self.ran = robust, status, []

    def run(self, todo, on_done):
        from mjtrack.studies.campaign.worker import Outcome

        for i, values in todo:
            self.ran.append(i)
            status = self.status(i)
            r = self.robust(values) if status in ("ok", "diverged") else None  # a run cut short has none
            on_done(Outcome(i, {"sample": i, "seed": 0, **values, "status": status, "requirements.near": r}, None))


def _oracle_search(f, robust, status):
    """Each trial as docs/falsification.md says it runs: its optimizer asked a generation at a time, each run whole
    unless the budget cuts it, the trial stopped after the generation of its first robustness < 0, the optimizer
    told each whole generation it asks again after (a run without a robustness told as NO_ROBUSTNESS).
    Returns, a trial each, its runs (sample, generation, robustness or NaN) and its first violation (1-based)."""
    out = []
    for k in range(f.trials):
        opt = optimizers.make(f.optimizer, f.space.dim, f.population, f.camp.seed, k, nominal=f.nominal)
        runs, first, gen = [], None, 0
        while len(runs) < f.budget and first is None:
            xs = opt.ask()
            n = min(len(xs), f.budget - len(runs))
            rs = []
            for x in xs[:n]:
                i = k * f.budget + len(runs)
                r = robust(f.space.values(x)) if status(i) in ("ok", "diverged") else math.nan
                runs.append((i, gen, r))
                rs.append(r)
                if first is None and r < 0:
                    first = len(runs)
            if n == len(xs) and first is None and len(runs) < f.budget:
                opt.tell(xs, [r if math.isfinite(r) else optimizers.NO_ROBUSTNESS for r in rs])
            gen += 1
        out.append((runs, first))
    return out


@pytest.mark.parametrize("optimizer, budget, trials", [("cmaes", 7, 3), ("random", 5, 2)])
def test_a_search_runs_each_trial_to_its_first_violation_and_a_resume_reruns_nothing(tmp_path, optimizer, budget,
                                                                                  trials):
    # search.search on a real evaluations.csv, with runs that are a function of their drawn values (no physics):
    # a violation where x0 < -2.5, a robustness of exactly 0 (no violation) and runs without one among them
    from mjtrack.studies.falsify import spec

    f = spec.load(_file(tmp_path, budget=budget, optimizer=optimizer), trials=trials)

    def robust(values):
        x0 = values["initial.position"][0]
        return 0.0 if x0 > 4.0 else x0 + 2.5

    def status(i):
        return ("ok", "diverged", "error", "ok", "timeout")[i % 5]

    store = search.EvaluationStore(tmp_path / "out", f.camp)
    (tmp_path / "out").mkdir()
    store.start()
    bar = types.SimpleNamespace(n=0)
    bar.update = lambda: setattr(bar, "n", bar.n + 1)
    ex = _Executor(robust, status)
    ses = types.SimpleNamespace(store=store, executor=ex)
    got = search.search(f, ses, bar)

    want = _oracle_search(f, robust, status)
    assert any(first is not None for _, first in want) and any(first is None for _, first in want)  # both kinds
    h = store.header
    assert len(got) == trials and ex.ran == [i for runs, _ in want for i, _, _ in runs] and bar.n == len(ex.ran)
    for k, (t, (runs, first)) in enumerate(zip(got, want)):
        assert (t.k, t.samples, t.used, t.first) == (k, [i for i, _, _ in runs], len(runs), first)
        finite = [(r, i) for i, _, r in runs if math.isfinite(r)]
        low = min((r for r, _ in finite), default=math.inf)
        assert t.best == low and t.best_at == next((i for r, i in finite if r == low), None)
        for i, gen, r in runs:  # evaluations.csv: where in the search each row is, and its robustness
            row = dict(zip(h, store.rows[i]))
            assert (row["trial"], row["generation"], row["status"]) == (str(k), str(gen), status(i))
            assert row[search.ROBUSTNESS] == ("" if math.isnan(r) else repr(r))
    # each trial's witness: its first violation, else its smallest robustness, as a scenario of the row's values
    for k, (t, (runs, first)) in enumerate(zip(got, want)):
        row = dict(zip(h, store.rows[t.best_at]))
        for plant, flag in (("mujoco", ""), ("ode", " --plant ode")):
            f.camp.plant = plant
            text, _ = search.witness_text(f, t, ses)
            head = text.splitlines()[:2]
            assert head[0] == f"# Falsification 'tiny', trial {k}: the run that " + \
                ("violates near" if first is not None else "comes nearest to violating near")
            at = [i for i, _, _ in runs].index(t.best_at) + 1
            assert head[1] == (f"# (robustness {row[search.ROBUSTNESS]}, simulation {at} of the trial). "
                               f"Rerun it: mjtrack run THIS_FILE --out DIR{flag}")
            doc = tomllib.loads(text)
            assert doc["name"] == f"tiny-trial{k}"
            assert doc["initial"]["position"] == [float(row[f"initial.position[{j}]"]) for j in range(2)]
            assert doc["controller"]["model"]["damping_scale"] == float(row["controller.model.damping_scale"])
        f.camp.plant = "mujoco"
    # the one line mjtrack falsify prints
    wins = [first for _, first in want if first is not None]
    low = min(min((r for _, _, r in runs if math.isfinite(r)), default=math.inf) for runs, _ in want)
    worst = [min((r for _, _, r in runs if math.isfinite(r)), default=math.inf) for runs, _ in want].index(low)
    summary = search.summarize(f, got, types.SimpleNamespace(store=store, meta={}))
    for t, p in zip(got, summary["per_trial"]):  # falsify.json's witness values: every key [vary] searched
        row = dict(zip(h, store.rows[t.best_at]))
        assert p["values"] == {k: float(row[k]) for k in ("initial.position[0]", "initial.position[1]",
                                                          "controller.model.damping_scale")}
    line = search.describe(summary)
    assert line == (f"tiny ({optimizer}, budget {budget}): {len(wins)} of {trials} trials falsified near in "
                    f"{statistics.fmean(wins):.3g} simulations on average (median {statistics.median(wins):g}); "
                    f"smallest robustness {low:.4g} (trial {worst})")
    # --resume: every row on disk is taken, none simulated again, and the trials are the same
    again = _Executor(robust, status)
    ses.executor = again
    assert [(t.samples, t.first, t.best, t.best_at) for t in search.search(f, ses, bar)] == \
        [(t.samples, t.first, t.best, t.best_at) for t in got]
    assert again.ran == []
    # a row whose drawn values are not the ones asked for is simulated again, and it alone
    i = got[-1].samples[-1]
    col = h.index("controller.model.damping_scale")
    store.rows[i][col] = repr(float(store.rows[i][col]) + 0.125)
    search.search(f, ses, bar)
    assert again.ran == [i]


def test_the_falsify_line_of_a_search_without_a_violation_or_a_robustness():
    r = {"falsification": "f", "optimizer": "tpe", "budget": 3, "falsified_trials": 0, "trials": 2, "objective": "near",
         "simulations_mean": None, "simulations_median": None, "robustness_min": None, "worst_trial": None}
    assert search.describe(r) == "f (tpe, budget 3): 0 of 2 trials falsified near; no run had a robustness (see " \
                                 "status_counts)"


def test_requirements_robustness_against_hand_computation():
    t = np.linspace(0.0, 10.0, 1001)
    log = StubLog(t, e_x=np.exp(-t), e_y=0 * t, u2_0=np.sin(t))
    known = requirements.signals(2, ("a", "b"), 1)
    reqs = requirements.parse_table({"small": "always (err <= 2)", "settle": "eventually[0:1] (err <= 0.5)",
                                     "late": "always[2:3] (err <= 0.1)", "effort": "always (abs(u2[0]) <= 0.5)"},
                                    known)
    r = requirements.evaluate(reqs, log, None, known)
    assert_allclose(r["small"], 1.0, rtol=1e-12)  # 2 - max err = 2 - e^0
    assert_allclose(r["settle"], 0.5 - math.exp(-1.0), rtol=1e-12)  # the best time in [0, 1] is t = 1
    assert_allclose(r["late"], 0.1 - math.exp(-2.0), rtol=1e-12)  # negative: violated
    assert r["late"] < 0
    assert_allclose(r["effort"], 0.5 - 1.0, atol=1e-4)  # max |sin| on the grid is 1 to 1e-5


def test_a_requirement_on_a_non_finite_log_is_undecided_never_satisfied():
    # rtamt skips NaN samples: on its own it calls this log's "always (err <= 5)" satisfied (2.0).
    t = np.arange(5.0)
    known = requirements.signals(2, (), 0)
    reqs = requirements.parse_table({"a": "always (err <= 5)"}, known)
    for bad in (np.nan, np.inf):
        log = StubLog(t, e_x=np.array([1.0, 2.0, 3.0, bad, bad]), e_y=0 * t)
        assert requirements.evaluate(reqs, log, None, known)["a"] is None
    assert requirements.evaluate(reqs, StubLog(t, e_x=t, e_y=0 * t), None, known)["a"] == 1.0


@pytest.mark.parametrize("formula, message", [
    ("always (foo <= 1)", "unknown signal 'foo'"),
    ("always (u2[1] <= 1)", "unknown signal 'u2[1]'"),
    ("always (roll <= 1)", "unknown signal 'roll'"),
    ("always (err <= ", "is not an STL formula rtamt reads"),
    ("", "expected an STL formula"),
])
def test_a_bad_formula_is_one_line_naming_its_key(tmp_path, capsys, formula, message):
    p = tmp_path / "s.toml"
    scen = (Path(__file__).parents[1] / "scenarios" / "hovercraft_unicycle.toml").read_text()
    p.write_text(scen + f'\n[requirements]\nbad = {json.dumps(formula)}\n')
    code, _, err = run_cli(["run", str(p), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and f"requirements.bad: {message}" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


# --- the file --------------------------------------------------------------------------------------

BAD = [
    ({"objective": "nowhere"}, "falsify.objective: expected one of theorem1.error_bound, theorem1.decay, near"),
    ({"budget": 0}, "falsify.budget: expected a whole number >= 1"),
    ({"optimizer": "annealing"}, f"falsify.optimizer: expected one of {', '.join(optimizers.OPTIMIZERS)}"),
    ({"extra": '[grid]\n"controller.rate" = [1000.0, 100.0]\n'}, "a falsification searches [vary]'s box alone"),
    ({"extra": '[vary2]\n'}, "vary2: unknown falsification key"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_a_bad_falsify_table_is_one_line_and_writes_nothing(tmp_path, capsys, change, message):
    f = _file(tmp_path, **change)
    code, _, err = run_cli(["falsify", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text, message", [
    ('name = "x"\nscenario = "hovercraft_unicycle"\nsamples = 3\n[vary]\n"initial.yaw" = { uniform = [0.0, 1.0] }\n'
     '[falsify]\nobjective = "theorem1.decay"\nbudget = 3\ntrials = 1\n', "samples: does not apply"),
    ('name = "x"\nscenario = "hovercraft_unicycle"\n[vary]\n"initial.yaw" = { normal = [0.0, 1.0] }\n'
     '[falsify]\nobjective = "theorem1.decay"\nbudget = 3\ntrials = 1\n', "is unbounded"),
    ('name = "x"\nscenario = "hovercraft_unicycle"\n[falsify]\nobjective = "theorem1.decay"\nbudget = 3\n'
     'trials = 1\n', "vary: a falsification searches [vary]'s box"),
    ('name = "x"\nscenario = "hovercraft_unicycle"\n[falsify]\nobjective = "theorem1.decay"\nbudget = 3\n'
     'trials = 1\nsteps = 4\n', "falsify.steps: unknown key"),
    ('name = "x"\nscenario = "hovercraft_unicycle_lookahead"\n[vary]\n"initial.yaw" = { uniform = [0.0, 1.0] }\n'
     '[falsify]\nobjective = "theorem1.decay"\nbudget = 3\ntrials = 1\n', "Theorem 1's check of the paper's law"),
    ('name = "x"\nscenario = "hovercraft_unicycle"\nsamples = 3\n[falsify]\nobjective = "theorem1.decay"\n',
     "campaign", ),
    ('name = "x"\nscenario = "hovercraft_unicycle"\n[vary]\n"disturbance.input_delay" = { uniform = [0.0, 0.05] }\n'
     '[falsify]\nobjective = "theorem1.decay"\nbudget = 3\ntrials = 1\n',
     'vary."disturbance.input_delay": the box\'s golden-section point is not a valid scenario'),
])
def test_a_bad_falsification_file_is_one_line(tmp_path, capsys, text, message):
    f = tmp_path / "f.toml"
    f.write_text(text)
    cmd = "campaign" if message == "campaign" else "falsify"
    code, _, err = run_cli([cmd, str(f), "--out", str(tmp_path / "o")], capsys)
    if cmd == "campaign":
        message = "falsify: this is a falsification file: run it with mjtrack falsify"
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


# --- runs ------------------------------------------------------------------------------------------

@pytest.mark.physics
def test_one_result_for_one_or_two_workers_and_a_real_dask_cluster(tmp_path, capsys):
    f = _file(tmp_path)
    for w in ("1", "2"):
        code, out, err = run_cli(["falsify", str(f), "--out", str(tmp_path / f"w{w}"), "--workers", w, "--quiet"],
                                 capsys)
        assert code == 0, err
    assert _result(tmp_path / "w1") == _result(tmp_path / "w2")
    assert _evaluations(tmp_path / "w1") == _evaluations(tmp_path / "w2")
    with dask_cluster(workers=2) as address:
        code, out, err = run_cli(["falsify", str(f), "--out", str(tmp_path / "dask"), "--scheduler", address,
                                  "--quiet"], capsys)
        assert code == 0, err
    assert _result(tmp_path / "dask") == _result(tmp_path / "w1")
    assert _evaluations(tmp_path / "dask") == _evaluations(tmp_path / "w1")
    r = _result(tmp_path / "w1")
    # The box holds starts both inside and outside 4.5 m of the reference: some trial must see both.
    rows = list(csv.DictReader(open(tmp_path / "w1" / "evaluations.csv")))
    rs = [float(x["robustness"]) for x in rows]
    assert min(rs) < 0 < max(rs)
    for t in r["per_trial"]:
        mine = [float(x["robustness"]) for x in rows if x["trial"] == str(t["trial"])]
        assert t["simulated"] == len(mine) and t["robustness_min"] == min(mine)
        if t["falsified"]:  # the first violation in ask order, counted one at a time
            assert mine[t["simulations"] - 1] < 0 and all(x >= 0 for x in mine[:t["simulations"] - 1])
            assert len(mine) < r["budget"] or t["simulations"] == len(mine) or len(mine) % r["population"] == 0
        else:
            assert t["simulations"] == r["budget"] and min(mine) >= 0
    wins = [t["simulations"] for t in r["per_trial"] if t["falsified"]]
    assert r["falsification_rate"] == len(wins) / 2
    assert r["simulations_mean"] == (sum(wins) / len(wins) if wins else None)


@pytest.mark.physics
def test_every_witness_reruns_to_its_robustness_bit_for_bit(tmp_path, capsys):
    f = _file(tmp_path, objective="theorem1.error_bound", budget=3, duration=4.0)
    code, _, err = run_cli(["falsify", str(f), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 0, err
    r = _result(tmp_path / "o")
    assert r["worst_rerun"]["bit_identical"]
    for t in r["per_trial"]:
        out = tmp_path / f"rerun{t['trial']}"
        code, _, err = run_cli(["run", str(tmp_path / "o" / t["witness"]), "--out", str(out), "--no-figures"], capsys)
        summary = json.loads((out / "summary.json").read_text())
        again = summary["theorem1"]["error_bound"]["robustness"]
        assert again == t["robustness_min"], t  # exact: the same floats, read back from repr
        assert summary["requirements"]["near"] is not None


@pytest.mark.physics
def test_an_interrupted_falsification_resumed_equals_an_uninterrupted_one(tmp_path, capsys):
    f = _file(tmp_path, duration=8.0, budget=6, optimizer="tpe")
    code, _, err = run_cli(["falsify", str(f), "--out", str(tmp_path / "whole"), "--quiet"], capsys)
    assert code == 0, err
    part = tmp_path / "part"
    interrupt_after(["falsify", str(f), "--out", str(part), "--quiet", "--workers", "2"], part, 4, tmp_path,
                    table="evaluations.csv", wait_s=300)
    assert not (part / "falsify.json").exists()
    code, _, err = run_cli(["falsify", str(f), "--out", str(part), "--resume", "--quiet"], capsys)
    assert code == 0, err
    assert _result(part) == _result(tmp_path / "whole")
    assert _evaluations(part) == _evaluations(tmp_path / "whole")
    # another optimizer's rows are not this falsification's: resume refuses them
    code, _, err = run_cli(["falsify", str(f), "--out", str(part), "--resume", "--optimizer", "random"], capsys)
    assert code == 2 and "falsify.optimizer changed" in err, err


@pytest.mark.physics
def test_a_campaign_reports_each_requirement(tmp_path, capsys):
    text = ('name = "c"\nscenario = "hovercraft_unicycle"\nsamples = 3\nseed = 2\n[set]\nduration = 2.0\n'
            '[vary]\n"initial.position" = { uniform = [[-5.0, -5.0], [5.0, 5.0]] }\n'
            '[requirements]\nnear = "always (err <= 4.5)"\nenvelope = "always (err <= envelope)"\n')
    (tmp_path / "c.toml").write_text(text)
    code, _, err = run_cli(["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 0, err
    rows = list(csv.DictReader(open(tmp_path / "o" / "runs.csv")))
    agg = json.loads((tmp_path / "o" / "campaign.json").read_text())["requirements"]
    near = [float(r["requirements.near"]) for r in rows]
    assert agg["near"]["robustness_min"] == min(near) and agg["near"]["violated"] == sum(x < 0 for x in near)
    # Theorem 1's envelope bounds ||e|| on the log's rows as the verdict does on every step
    assert all(float(r["requirements.envelope"]) >= 0 for r in rows)
    assert all(r["theorem1.error_bound.holds"] == "true" for r in rows)


@pytest.mark.physics
def test_budget_trials_and_set_on_the_command_line_are_the_file_changed_and_recorded(tmp_path, capsys):
    # A falsification could not be shortened from the command line (the docs' commands run in the tests
    # shortened so); --budget, --trials and --set change the file, and falsify.toml records them.
    f = _file(tmp_path, duration=3.0, budget=6)
    code, _, err = run_cli(["falsify", str(f), "--out", str(tmp_path / "cli"), "--quiet", "--workers", "1",
                            "--budget", "2", "--trials", "1", "--set", "duration=0.4"], capsys)
    assert code == 0, err
    literal = _file(tmp_path, duration=0.4, budget=2, name="lit.toml")
    literal.write_text(literal.read_text().replace("trials = 2", "trials = 1"))
    assert run_cli(["falsify", str(literal), "--out", str(tmp_path / "lit"), "--quiet", "--workers", "1"],
                   capsys)[0] == 0
    assert _evaluations(tmp_path / "cli") == _evaluations(tmp_path / "lit")
    assert _evaluations(tmp_path / "cli").count("\n") == 2  # the header and 1 trial x 2 simulations
    assert '["--budget", "2", "--trials", "1", "--set", "duration=0.4"]' in \
        (tmp_path / "cli" / "falsify.toml").read_text().splitlines()[0]


@pytest.mark.parametrize("extra, key", [(["--budget", "0"], "--budget: expected a whole number >= 1"),
                                        (["--trials", "-1"], "--trials: expected a whole number >= 1"),
                                        (["--set", "controller.nokey=1"], "controller.nokey")])
def test_a_bad_budget_trials_or_set_on_the_command_line_is_one_line(tmp_path, capsys, extra, key):
    code, _, err = run_cli(["falsify", str(_file(tmp_path)), "--out", str(tmp_path / "o"), *extra], capsys)
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
