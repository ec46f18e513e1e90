"""The optimizers a trial may use, behind one ask/tell interface on the unit cube.

- ``cmaes``: CMA-ES from the ``cma`` package (Hansen's reference implementation), bounded to the
  cube by its own boundary handling, started at a uniform point of the trial's stream with
  sigma0 = ``SIGMA0``;
- ``cmaes-nominal``: the same, started at the box's nominal point (the scenario's own values);
- ``bipop``: CMA-ES restarted, BIPOP's way, whenever ``cma``'s own termination criteria fire or a
  generation brings no improvement (``STALL_GENERATIONS``): large restarts double the population,
  small ones draw a smaller one and a smaller step, each from a new uniform point;
- ``probe-cmaes``: a first generation of the nominal point and the box's corners (all of them
  where they fit in one generation, else a random subset), then CMA-ES from the best;
- ``sobol-cmaes``: a first generation of scrambled Sobol points, then CMA-ES from the best;
- ``nominal-sobol-cmaes``: the nominal point and scrambled Sobol points, then CMA-ES from the best;
- ``tpe``: optuna's Tree-structured Parzen Estimator (multivariate), asked a population at a time;
- ``tpe-nominal``: the same, with the box's nominal point as its first trial;
- ``gp``: optuna's Gaussian-process sampler (Bayesian optimisation for small budgets; needs PyTorch);
- ``random``: uniform points of the cube, the baseline every claim is measured against.

Each is seeded by (seed, trial) only, and told each generation's robustness in ask order, so a
trial is a pure function of its seed and of the simulations' results: the worker count and the
backend cannot change it. ``cma`` draws from numpy's global generator; its state is saved after
every call and restored before the next, so nothing else in the process can move it. Which is the
default, and why, is measured on a suite of problems (``benchmarks/falsification``).
"""

from __future__ import annotations

import math

import numpy as np

OPTIMIZERS = ("cmaes", "cmaes-nominal", "bipop", "probe-cmaes", "sobol-cmaes", "nominal-sobol-cmaes", "tpe",
              "tpe-nominal", "gp", "random")
#: The optimizer of a file that names none (chosen on benchmarks/falsification; docs/falsification-results.md).
DEFAULT = "tpe"
#: CMA-ES's initial step, in the cube's units: a third of the box.
SIGMA0 = 0.3
#: CMA-ES's step when started from the best point of a first design: a local search around it.
SIGMA_AFTER_DESIGN = 0.2
#: Generations without a new best after which ``bipop`` restarts (besides cma's own criteria).
STALL_GENERATIONS = 2
#: What an optimizer is told for a run without robustness (invalid, error, timeout): worse than any run
#: that has one, so the search leaves that corner (rank-based, so its size does not matter).
NO_ROBUSTNESS = 1e12


#: The model-based samplers, which learn only between generations: their generation is kept small.
SEQUENTIAL = ("tpe", "tpe-nominal", "gp")
#: A model-based sampler's generation: CMA-ES's smallest population, whatever the dimension. TPE and the
#: Gaussian process are sequential methods asked a batch at a time only so that the executors have work;
#: at a budget of 40, a generation of 10 (CMA-ES's size at d = 9) leaves them three updates of their
#: model, a generation of 4 nine (the suite: tpe on many_keys 7 -> 9 of 10, docs/falsification-results.md).
SEQUENTIAL_POPULATION = 4


def default_population(dim: int, optimizer: str | None = None) -> int:
    """The runs of a generation when the file gives none: CMA-ES's default population, 4 + floor(3 ln d), for
    every optimizer but the model-based ones (``SEQUENTIAL``), whose generation is ``SEQUENTIAL_POPULATION``."""
    if optimizer in SEQUENTIAL:
        return SEQUENTIAL_POPULATION
    return 4 + int(3 * math.log(max(dim, 1)))


def _stream(seed: int, trial: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, trial, 0x6D6A74]))  # "mjt"


class Random:
    """Uniform points of the cube."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        self.dim, self.population, self.rng = dim, population, _stream(seed, trial)

    def ask(self) -> list[np.ndarray]:
        return list(self.rng.random((self.population, self.dim)))

    def tell(self, xs, fs) -> None:
        pass


class _Strategy:
    """One ``cma.CMAEvolutionStrategy`` on the cube, with numpy's global generator kept apart."""

    def __init__(self, x0, sigma0: float, population: int, seed: int):
        import cma

        saved = np.random.get_state()
        self.es = cma.CMAEvolutionStrategy(
            [float(v) for v in x0], sigma0, {"bounds": [0.0, 1.0], "popsize": population, "verbose": -9,
                                             "verb_log": 0, "verb_disp": 0, "seed": seed})
        self.state = np.random.get_state()
        np.random.set_state(saved)

    def own(self, f):
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            return f()
        finally:
            self.state = np.random.get_state()
            np.random.set_state(saved)

    def ask(self) -> list[np.ndarray]:
        return [np.asarray(x, dtype=float) for x in self.own(self.es.ask)]

    def tell(self, xs, fs) -> None:
        self.own(lambda: self.es.tell(xs, list(fs)))

    def stopped(self) -> bool:
        return bool(self.own(self.es.stop))


class CMAES:
    """CMA-ES on the cube, from a uniform point of the trial's stream (or ``x0``)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None, x0=None,
                 sigma0: float = SIGMA0):
        rng = _stream(seed, trial)
        start = rng.random(dim) if x0 is None else np.asarray(x0, dtype=float)
        self.strategy = _Strategy(start, sigma0, population, int(rng.integers(1, 2**31 - 1)))

    def ask(self) -> list[np.ndarray]:
        return self.strategy.ask()

    def tell(self, xs, fs) -> None:
        self.strategy.tell(xs, fs)


class NominalCMAES(CMAES):
    """CMA-ES from the box's nominal point (its centre where the scenario's value is outside the box)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        super().__init__(dim, population, seed, trial, x0=np.full(dim, 0.5) if nominal is None else nominal)


class BIPOP:
    """CMA-ES with BIPOP restarts (Hansen 2009): a restart when ``cma`` stops or the search stalls.

    The first run and every large restart use population ``lam`` (doubled at each large restart) and
    sigma0; a small restart draws its population lam_s = floor(lam0 (lam_L / lam0)^(U^2 / 2)) and step
    sigma0 10^(-2U) for a uniform U. Whichever regime has spent fewer simulations restarts next, as
    BIPOP alternates them. Every restart starts at a new uniform point of the trial's stream."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        self.dim, self.lam0, self.rng = dim, population, _stream(seed, trial)
        self.lam_large, self.spent = population, {"large": 0, "small": 0}
        self.regime, self.best, self.stall = "large", math.inf, 0
        self._start(population, SIGMA0)

    def _start(self, population: int, sigma0: float) -> None:
        self.strategy = _Strategy(self.rng.random(self.dim), sigma0, population, int(self.rng.integers(1, 2**31 - 1)))
        self.stall = 0

    def _restart(self) -> None:
        if self.spent["large"] <= self.spent["small"]:
            self.regime, self.lam_large = "large", 2 * self.lam_large
            self._start(self.lam_large, SIGMA0)
        else:
            u = float(self.rng.random())
            lam = max(2, int(self.lam0 * (self.lam_large / self.lam0) ** (u * u / 2)))
            self.regime = "small"
            self._start(lam, SIGMA0 * 10 ** (-2 * u))

    def ask(self) -> list[np.ndarray]:
        if self.stall >= STALL_GENERATIONS or self.strategy.stopped():
            self._restart()
        return self.strategy.ask()

    def tell(self, xs, fs) -> None:
        self.strategy.tell(xs, fs)
        self.spent[self.regime] += len(xs)
        gen_best = min(fs)
        self.stall = 0 if gen_best < self.best else self.stall + 1
        self.best = min(self.best, gen_best)


class _Designed:
    """A first generation of chosen points, then CMA-ES from the best of them with ``SIGMA_AFTER_DESIGN``."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, design: list[np.ndarray]):
        self.dim, self.population, self.seed, self.trial = dim, population, seed, trial
        self.design, self.core = [np.clip(np.asarray(x, dtype=float), 0.0, 1.0) for x in design], None

    def ask(self) -> list[np.ndarray]:
        return list(self.design) if self.core is None else self.core.ask()

    def tell(self, xs, fs) -> None:
        if self.core is None:
            best = xs[int(np.argmin(fs))]
            self.core = CMAES(self.dim, self.population, self.seed, self.trial, x0=best, sigma0=SIGMA_AFTER_DESIGN)
        else:
            self.core.tell(xs, fs)


class ProbeCMAES(_Designed):
    """The nominal point and the box's corners first (a random subset where they outnumber the population)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        rng = _stream(seed, trial)
        n = population - 1
        if dim < 31 and 2 ** dim <= n:
            corners = [np.array([(c >> j) & 1 for j in range(dim)], dtype=float) for c in range(2 ** dim)]
        else:
            corners = [rng.integers(0, 2, dim).astype(float) for _ in range(n)]
        centre = np.full(dim, 0.5) if nominal is None else nominal
        super().__init__(dim, population, seed, trial + 1_000_003, [centre, *corners])


class SobolCMAES(_Designed):
    """A scrambled Sobol generation first (scipy's, seeded from the trial's stream)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        from scipy.stats import qmc

        rng = _stream(seed, trial)
        # the first points of a 2^m block: any prefix of Sobol's sequence is spread evenly, and no warning
        design = qmc.Sobol(dim, scramble=True, seed=rng).random_base2(max(0, math.ceil(math.log2(population))))
        design = design[:population]
        super().__init__(dim, population, seed, trial + 1_000_003, list(design))


class NominalSobolCMAES(_Designed):
    """The nominal point and scrambled Sobol points as the first generation, then CMA-ES from the best.

    The two levers the suite found each to help on different shapes, together: a start at the nominal
    point (a failing set near the design, as a start near the reference under a drag mismatch) and a
    space-filling first look (a corner, a pocket far from it)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        from scipy.stats import qmc

        rng = _stream(seed, trial)
        m = max(0, math.ceil(math.log2(max(population - 1, 1))))
        design = qmc.Sobol(dim, scramble=True, seed=rng).random_base2(m)[:max(population - 1, 1)]
        centre = np.full(dim, 0.5) if nominal is None else nominal
        super().__init__(dim, population, seed, trial + 1_000_003, [centre, *design])


class TPE:
    """optuna's TPE sampler, a population of trials asked before any is told."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        seed32 = int(_stream(seed, trial).integers(0, 2**31 - 1))
        self.study = optuna.create_study(sampler=self.sampler(optuna, seed32))
        self.dists = {f"x{j}": optuna.distributions.FloatDistribution(0.0, 1.0) for j in range(dim)}
        self.population, self.pending = population, []

    @staticmethod
    def sampler(optuna, seed: int):
        return optuna.samplers.TPESampler(seed=seed, multivariate=True)

    def ask(self) -> list[np.ndarray]:
        self.pending = [self.study.ask(self.dists) for _ in range(self.population)]
        return [np.array([t.params[f"x{j}"] for j in range(len(self.dists))]) for t in self.pending]

    def tell(self, xs, fs) -> None:
        for t, f in zip(self.pending, fs):
            self.study.tell(t, float(f))
        self.pending = []


class NominalTPE(TPE):
    """optuna's TPE with the box's nominal point as its first trial (``study.enqueue_trial``)."""

    def __init__(self, dim: int, population: int, seed: int, trial: int, nominal=None):
        super().__init__(dim, population, seed, trial)
        centre = np.full(dim, 0.5) if nominal is None else nominal
        self.study.enqueue_trial({f"x{j}": float(v) for j, v in enumerate(centre)})


class GP(TPE):
    """optuna's Gaussian-process sampler (Bayesian optimisation; it needs PyTorch), a population at a time.

    Its first generation is optuna's independent (uniform) sampling, as ``n_startup_trials`` says."""

    @staticmethod
    def sampler(optuna, seed: int):
        try:
            import torch  # noqa: F401
        except ImportError:
            from ...errors import ConfigError

            raise ConfigError("falsify.optimizer", "gp is optuna's GPSampler, which needs PyTorch: pip install torch "
                                                   "(or choose another optimizer)") from None
        return optuna.samplers.GPSampler(seed=seed, n_startup_trials=8, deterministic_objective=True)


_TYPES = {"cmaes": CMAES, "cmaes-nominal": NominalCMAES, "bipop": BIPOP, "probe-cmaes": ProbeCMAES,
          "sobol-cmaes": SobolCMAES, "nominal-sobol-cmaes": NominalSobolCMAES, "tpe": TPE, "tpe-nominal": NominalTPE, "gp": GP,
          "random": Random}


def make(name: str, dim: int, population: int, seed: int, trial: int, nominal=None):
    """The optimizer ``name`` (one of ``OPTIMIZERS``) for trial ``trial``; ``nominal`` is the box's nominal point."""
    return _TYPES[name](dim, population, seed, trial, nominal=nominal)
