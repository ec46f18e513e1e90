"""Falsification files: a campaign file plus a ``[falsify]`` table, checked in full before anything runs.

::

    [falsify]
    objective = "theorem1.error_bound"   # or "theorem1.decay", or a name in [requirements]
    budget = 300                         # simulations per trial, at most
    trials = 10                          # independent trials, seeded (seed, trial)
    optimizer = "cmaes"                  # or "tpe", or "random" (the baseline)
    population = 8                       # optional: runs per generation (default 4 + floor(3 ln d))

The search space is ``[vary]`` (``mjtrack.studies.falsify.space``); ``[grid]``, a list of plants and
``normal`` are refused, each with its reason, as is an objective naming no requirement, or a
Theorem 1 objective where the paper's law does not run.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Sequence
from pathlib import Path

from ..campaign import spec as campaign_spec
from ..campaign.spec import Campaign
from ...errors import ConfigError
from ...support.validate import whole
from ...verdict.requirements import BUILTIN
from .optimizers import DEFAULT, OPTIMIZERS, default_population
from .space import Space

#: 2 - the golden ratio: a coordinate that no evenly spaced grid of valid values (whole steps, rates) contains.
GOLDEN = 0.3819660112501051
KEYS = ("objective", "budget", "trials", "optimizer", "population")
#: Most simulations one falsification may plan (trials x budget).
MAX_RUNS = 1_000_000


@dataclass
class Falsification:
    """A checked falsification file.

    Attributes
    ----------
    camp : Campaign
        The campaign it is made of; its ``samples`` is trials x budget, and sample
        ``trial * budget + k`` is trial ``trial``'s k-th simulation.
    objective : str
        What each trial minimises: a name of ``mjtrack.verdict.requirements.BUILTIN`` or a requirement's.
    space : Space
        ``[vary]`` as the unit cube.
    nominal : numpy.ndarray
        The cube's point of the scenario's own values (``Space.nominal``), where ``cmaes-nominal``
        and ``probe-cmaes`` start.
    """

    camp: Campaign
    objective: str
    budget: int
    trials: int
    optimizer: str
    population: int
    space: Space
    nominal: object = None

    def sample(self, trial: int, k: int) -> int:
        """The campaign sample of trial ``trial``'s k-th simulation (it seeds the run's sensor noise)."""
        return trial * self.budget + k


def _check_centre(camp: Campaign, space: Space) -> None:
    """The box's centre and one more point must be valid scenarios: else every trial may spend its budget on ``invalid`` rows
    (a delay off the step grid, a rate that does not divide it), and the file, not a draw, is at fault."""
    from ...inputs import scenario as scenario_mod
    from ..campaign.sample import scenario_for

    for u, what in ((0.5, "centre"), (GOLDEN, "golden-section point")):  # two points no grid of values hits
        raw, values, _ = scenario_for(camp, 0, space.values([u] * space.dim))
        try:
            scenario_mod.check(raw)
            scenario_mod.build(raw)
        except ConfigError as exc:
            key = next((k for k in values if exc.key == k or exc.key.startswith(f"{k}.")), None)
            where = f'vary."{key}"' if key else "vary"
            raise ConfigError(where, f"the box's {what} is not a valid scenario ({exc.message}); every point of the "
                                     "box must be one (choice takes a list of valid values)") from None


def search_table(camp: Campaign, name: str, keys: tuple[str, ...], no_grid: str) -> dict:
    """A search file's own table (``[falsify]``, ``[margins]``): a table of known keys, in a file without a grid."""
    table = camp.falsify
    if not isinstance(table, dict):
        raise ConfigError(name, f"expected a table [{name}]")
    unknown = [k for k in table if k not in keys]
    if unknown:
        raise ConfigError(f"{name}.{unknown[0]}", f"unknown key (accepted: {', '.join(keys)})")
    if camp.grid:
        key = next(iter(camp.grid))
        raise ConfigError("plant" if key == campaign_spec.PLANT_KEY else f'grid."{key}"', no_grid)
    return table


def search_objective(camp: Campaign, where: str, objective) -> str:
    """A search's objective: Theorem 1's checks (where the paper's law runs, unvaried) or a requirement's name."""
    reqs = camp.base.get("requirements", {})
    if not isinstance(objective, str) or (objective not in BUILTIN and objective not in reqs):
        names = [*BUILTIN, *reqs]
        raise ConfigError(where, f"expected one of {', '.join(names)} (a requirement's name, or Theorem 1's checks), "
                                 f"got {objective!r}")
    if objective in BUILTIN and (camp.base["controller"]["type"] != "aguiar-hespanha" or
                                 "controller.type" in camp.vary):
        raise ConfigError(where, f"{objective} is Theorem 1's check of the paper's law: the scenario must run "
                                 "controller.type = \"aguiar-hespanha\" (and not vary it)")
    return objective


def load(path: str | Path, optimizer: str | None = None, overrides: Sequence[str] = (), budget: int | None = None,
         trials: int | None = None) -> Falsification:
    """Read and check a falsification file; ``optimizer`` (``--optimizer``) replaces the file's.

    ``overrides`` (``--set key.path=value``) join the file's ``[set]``, and ``budget`` and ``trials``
    (``--budget``, ``--trials``) replace ``[falsify]``'s, in the falsification's identity (its
    ``campaign.toml``) as in a campaign's, so a shortened search reruns as it ran.

    Raises
    ------
    ConfigError
        Naming the key, for any fault of the campaign part or of ``[falsify]``.
    """
    camp = campaign_spec.load(path, falsify=True, overrides=overrides, search={"budget": budget, "trials": trials})
    table = search_table(camp, "falsify", KEYS, "a falsification searches [vary]'s box alone: give one plant, and "
                                             "put a gridded key in [set] (one falsification per value) or in [vary]")
    for k in ("objective", "budget", "trials"):
        if k not in table:
            raise ConfigError(f"falsify.{k}", "is required")
    objective = search_objective(camp, "falsify.objective", table["objective"])
    budget = whole("falsify.budget", table["budget"], 1)
    trials = whole("falsify.trials", table["trials"], 1)
    if budget * trials > MAX_RUNS:
        raise ConfigError("falsify.budget", f"budget x trials = {budget * trials} runs, more than the limit of "
                                            f"{MAX_RUNS}")
    name = optimizer if optimizer is not None else table.get("optimizer", DEFAULT)
    if name not in OPTIMIZERS:
        raise ConfigError("--optimizer" if optimizer is not None else "falsify.optimizer",
                          f"expected one of {', '.join(OPTIMIZERS)}, got {name!r}")
    space = Space.of(camp.vary)
    # bounded before anything is drawn: a generation is allocated whole (10**30 ran out of memory mid-search)
    population = whole("falsify.population", table.get("population", default_population(space.dim, name)), 2, MAX_RUNS)
    _check_centre(camp, space)
    camp.samples = budget * trials
    camp.inputs = {**camp.inputs, "falsify.optimizer": name}  # resume refuses a directory another optimizer wrote
    return Falsification(camp, objective, budget, trials, name, population, space, space.nominal(camp.base))
