"""The optimizers a trial may use, behind one ask/tell interface on the unit cube.

- ``cmaes``: CMA-ES from the ``cma`` package (Hansen's reference implementation), bounded to the
  cube by its own boundary handling, started at a uniform point of the trial's stream with
  sigma0 = ``SIGMA0``;
- ``tpe``: optuna's Tree-structured Parzen Estimator (multivariate), asked a population at a time;
- ``random``: uniform points of the cube, the baseline every claim is measured against.

Each is seeded by (seed, trial) only, and told each generation's robustness in ask order, so a
trial is a pure function of its seed and of the simulations' results: the worker count and the
backend cannot change it. ``cma`` draws from numpy's global generator; its state is saved after
every call and restored before the next, so nothing else in the process can move it.
"""

from __future__ import annotations

import math

import numpy as np

OPTIMIZERS = ("cmaes", "tpe", "random")
#: CMA-ES's initial step, in the cube's units: a third of the box.
SIGMA0 = 0.3
#: What an optimizer is told for a run without robustness (invalid, error, timeout): worse than any run
#: that has one, so the search leaves that corner (rank-based, so its size does not matter).
NO_ROBUSTNESS = 1e12


def default_population(dim: int) -> int:
    """CMA-ES's default population, 4 + floor(3 ln d), used by every optimizer so that generations align."""
    return 4 + int(3 * math.log(max(dim, 1)))


def _stream(seed: int, trial: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, trial, 0x6D6A74]))  # "mjt"


class Random:
    """Uniform points of the cube."""

    def __init__(self, dim: int, population: int, seed: int, trial: int):
        self.dim, self.population, self.rng = dim, population, _stream(seed, trial)

    def ask(self) -> list[np.ndarray]:
        return list(self.rng.random((self.population, self.dim)))

    def tell(self, xs, fs) -> None:
        pass


class CMAES:
    """``cma.CMAEvolutionStrategy`` on the cube."""

    def __init__(self, dim: int, population: int, seed: int, trial: int):
        import cma

        rng = _stream(seed, trial)
        x0 = rng.random(dim)
        saved = np.random.get_state()
        self.es = cma.CMAEvolutionStrategy(
            list(x0), SIGMA0, {"bounds": [0.0, 1.0], "popsize": population, "verbose": -9, "verb_log": 0,
                               "verb_disp": 0, "seed": int(rng.integers(1, 2**31 - 1))})
        self.state = np.random.get_state()
        np.random.set_state(saved)

    def _own(self, f):
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            return f()
        finally:
            self.state = np.random.get_state()
            np.random.set_state(saved)

    def ask(self) -> list[np.ndarray]:
        return [np.asarray(x, dtype=float) for x in self._own(self.es.ask)]

    def tell(self, xs, fs) -> None:
        self._own(lambda: self.es.tell(xs, list(fs)))


class TPE:
    """optuna's TPE sampler, a population of trials asked before any is told."""

    def __init__(self, dim: int, population: int, seed: int, trial: int):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        seed32 = int(_stream(seed, trial).integers(0, 2**31 - 1))
        self.study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed32, multivariate=True))
        self.dists = {f"x{j}": optuna.distributions.FloatDistribution(0.0, 1.0) for j in range(dim)}
        self.population, self.pending = population, []

    def ask(self) -> list[np.ndarray]:
        self.pending = [self.study.ask(self.dists) for _ in range(self.population)]
        return [np.array([t.params[f"x{j}"] for j in range(len(self.dists))]) for t in self.pending]

    def tell(self, xs, fs) -> None:
        for t, f in zip(self.pending, fs):
            self.study.tell(t, float(f))
        self.pending = []


def make(name: str, dim: int, population: int, seed: int, trial: int):
    """The optimizer ``name`` (one of ``OPTIMIZERS``) for trial ``trial``."""
    return {"cmaes": CMAES, "tpe": TPE, "random": Random}[name](dim, population, seed, trial)
