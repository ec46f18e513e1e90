"""Margins files: a campaign file plus a ``[margins]`` table, checked in full before anything runs.

::

    [margins]
    objective = "theorem1.error_bound"   # or "theorem1.decay", a name in [requirements], or a list of them
    tolerance = 0.01                     # stop a direction when its bracket is this narrow (the key's units)
    budget = 24                          # with a [vary] box: the search's runs at each level
    rays = 8                             # with 2+ directions: the region's boundary along this many rays
    [margins.directions]
    "controller.model.damping_scale" = { from = 1.0, to = 0.2 }
    "controller.rate" = { from = 1000.0, to = 20.0 }
    current_x = { key = "environment.current", from = [0.0, 0.0, 0.0], to = [1.0, 0.0, 0.0] }

A direction's name is its scenario key, or any name with ``key`` naming the key (so one key, a
vector, can be followed in several directions). ``tolerance`` may also be given per direction, in
that key's units. Two keys live on lattices: ``controller.rate`` (1/timestep divided by a whole
number) and ``disturbance.input_delay`` (whole physics steps); their ``from`` and ``to`` must be
lattice points, and they are searched on the lattice points between.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..campaign import spec as campaign_spec
from ..campaign.spec import Campaign, Distribution
from ...control.gains import finite
from ...errors import ConfigError
from ...support.validate import whole
from ..falsify.optimizers import DEFAULT, default_population
from ..falsify.space import Space
from ..falsify.spec import search_objective, search_table

KEYS = ("objective", "tolerance", "budget", "rays", "directions")
DIRECTION_KEYS = ("key", "from", "to", "tolerance")
#: Runs of the worst-case search at each level when the file has a [vary] box and no budget.
DEFAULT_BUDGET = 24
#: Lattice keys and how their lattice is made from the physics timestep.
LATTICE_KEYS = ("controller.rate", "disturbance.input_delay")
#: Most lattice points one direction may span.
MAX_LATTICE = 100_000
MAX_RAYS = 1024


@dataclass(frozen=True)
class Direction:
    """One direction: ``key`` from its nominal value ``start`` (t = 0) toward ``stop`` (t = 1).

    ``lattice`` holds the key's lattice points from ``start`` to ``stop`` in that order (t = i / (n - 1)
    is the i-th), None for a continuous key; ``tolerance`` is in the key's units."""

    name: str
    key: str
    start: float | tuple
    stop: float | tuple
    tolerance: float | None
    lattice: tuple | None = None

    @property
    def span(self) -> float:
        return float(np.linalg.norm(np.subtract(self.stop, self.start)))

    @property
    def t_tolerance(self) -> float:
        """The tolerance in t (a fraction of the span); a lattice stops at neighbours instead."""
        return 0.0 if self.lattice is not None else self.tolerance / self.span

    def step(self, t: float):
        """The key's change from ``start`` at t (a continuous key), as a float or a list."""
        d = np.subtract(self.stop, self.start) * t
        return float(d) if np.ndim(d) == 0 else [float(v) for v in d]

    def value(self, t: float):
        """The key's value at level t (the nearest lattice point for a lattice key)."""
        if self.lattice is not None:
            return self.lattice[round(t * (len(self.lattice) - 1))]
        v = np.add(np.multiply(self.start, 1.0 - t), np.multiply(self.stop, t))  # exact at both ends
        return float(v) if np.ndim(v) == 0 else [float(x) for x in v]


@dataclass
class Margins:
    """A checked margins file.

    Attributes
    ----------
    camp : Campaign
        Its campaign: ``vary`` holds the directions' keys first (their columns in evaluations.csv),
        then the file's own ``[vary]``.
    space : Space or None
        The file's ``[vary]`` box as the unit cube, searched at each level; None without one.
    """

    camp: Campaign
    objectives: tuple[str, ...]
    tolerance: float | None
    budget: int
    rays: int
    directions: list[Direction]
    space: Space | None
    nominal: np.ndarray | None
    population: int
    optimizer: str = DEFAULT

    @property
    def objective(self) -> str:
        """The objectives, as one text (a single objective's name)."""
        return ", ".join(self.objectives)


def _end(where: str, value, size: int | None):
    if size is None:
        return finite(where, value)
    if not isinstance(value, list) or len(value) != size:
        raise ConfigError(where, f"expected a list of {size} numbers (the key is a vector), got {value!r}")
    return tuple(finite(f"{where}[{j}]", v) for j, v in enumerate(value))


def _lattice(where: str, key: str, start: float, stop: float, dt: float) -> tuple:
    """The lattice points of ``key`` from ``start`` to ``stop``, in that order."""
    if key == "controller.rate":
        def index(v):  # rate = 1 / (k dt)
            return 1.0 / (v * dt) if v > 0 else math.inf
        point, what = (lambda k: 1.0 / (k * dt)), f"a rate that divides the physics rate {1 / dt:g} Hz (1/(k dt))"
    else:
        def index(v):  # delay = k dt
            return v / dt
        point, what = (lambda k: k * dt), f"a whole number of physics steps ({dt:g} s)"
    ks = []
    for end, v in (("from", start), ("to", stop)):
        k = index(v)
        if not math.isfinite(k) or k < (1 if key == "controller.rate" else 0) or abs(k - round(k)) > 1e-9 * max(1, k):
            raise ConfigError(f"{where}.{end}", f"expected {what}, got {v!r}")
        ks.append(round(k))
    lo, hi = min(ks), max(ks)
    if hi - lo + 1 > MAX_LATTICE:
        raise ConfigError(f"{where}.to", f"spans {hi - lo + 1} lattice points, more than the limit of {MAX_LATTICE}")
    order = range(ks[0], ks[1] + (1 if ks[1] >= ks[0] else -1), 1 if ks[1] >= ks[0] else -1)
    return tuple(float(point(k)) for k in order)


#: A direction's name: it names files (witnesses/NAME-held.toml), so a letter, digit or underscore first, then
#: those, dots, dashes and brackets (a scenario key's own spelling, as "controller.rate" or "x[0]"), no "..".
NAME = re.compile(r"(?!.*\.\.)[A-Za-z0-9_][A-Za-z0-9_.\[\]-]{0,63}")


def _direction(name: str, table, base: dict, camp: Campaign, tolerance) -> Direction:
    from ..campaign.spec import _check_key, vector_size
    from ...inputs import scenario as scenario_mod

    if not NAME.fullmatch(name):
        shown = name if name.isprintable() and len(name) <= 64 else f"{name[:40]!r}... ({len(name)} characters)"
        raise ConfigError(f"margins.directions.{shown}", "a direction's name is 1-64 letters, digits, '_', '.', '-', "
                                                          "'[' or ']', not starting with '.' or '-' and without '..'")
    if re.fullmatch(r"ray[0-9]+", name, re.IGNORECASE) or "--" in name:  # the search's own names (search.paths)
        raise ConfigError(f"margins.directions.{name}", "a direction's name may not be rayK (the search names its "
                                                        "rays ray0, ray1, ...) nor hold '--' (it writes NAME--OBJECTIVE)")
    where = f'margins.directions."{name}"'
    if not isinstance(table, dict):
        raise ConfigError(where, "expected a table { from = ..., to = ... }")
    unknown = [k for k in table if k not in DIRECTION_KEYS]
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}", f"unknown key (accepted: {', '.join(DIRECTION_KEYS)})")
    key = table.get("key", name)
    if not isinstance(key, str):
        raise ConfigError(f"{where}.key", f"expected a scenario key (a string), got {key!r}")
    setup = scenario_mod.build(base)
    _check_key("margins.directions", base, key, setup)
    if key in camp.set or key in camp.vary or key in camp.grid:
        raise ConfigError(where, f"{key} is also in [set] or [vary]: a direction's key takes its values from the "
                                 "direction alone")
    if key in ("controller.type", "vehicle") or key.startswith("reference.type"):
        raise ConfigError(where, f"{key} is not a number: a direction follows a number or a vector of numbers")
    for end in ("from", "to"):
        if end not in table:
            raise ConfigError(f"{where}.{end}", "is required")
    model = setup.controller_model
    size = vector_size(base, key, model.dim, model.nw)
    start, stop = _end(f"{where}.from", table["from"], size), _end(f"{where}.to", table["to"], size)
    if start == stop:
        raise ConfigError(f"{where}.to", f"equals from ({stop!r}): a direction needs two ends")
    tol = table.get("tolerance", tolerance)
    lattice = None
    if key in LATTICE_KEYS:
        lattice = _lattice(where, key, start, stop, setup.timestep)
    else:
        if tol is None:
            raise ConfigError("margins.tolerance", f"is required (or give {where}.tolerance), in the key's units")
        tol = finite(f"{where}.tolerance" if "tolerance" in table else "margins.tolerance", tol)
        if tol <= 0:
            raise ConfigError(f"{where}.tolerance" if "tolerance" in table else "margins.tolerance",
                              f"expected a positive number, got {tol!r}")
    d = Direction(name, key, start, stop, None if lattice is not None else tol, lattice)
    for end, t in (("from", 0.0), ("to", 1.0)):  # both ends must be scenarios: else every level might be invalid
        raw = copy.deepcopy(base)
        scenario_mod.set_path(raw, key, d.value(t))
        try:
            scenario_mod.check(raw)
            scenario_mod.build(raw)
        except ConfigError as exc:
            raise ConfigError(f"{where}.{end}", f"{d.value(t)!r} is not a valid value of {key} ({exc.message})") from None
    return d


def load(path: str | Path, overrides: Sequence[str] = (), budget: int | None = None) -> Margins:
    """Read and check a margins file; ``overrides`` (``--set``) join its ``[set]``, ``budget`` (``--budget``)
    replaces ``[margins]``'s budget, both in the search's identity (its ``margins.toml``).

    Raises
    ------
    ConfigError
        Naming the key, for any fault of the campaign part or of ``[margins]``.
    """
    camp = campaign_spec.load(path, falsify=True, overrides=overrides, search={"budget": budget},
                                search_table="margins")
    table = search_table(camp, "margins", KEYS, "a margins search follows its directions over [vary]'s box: give "
                                               "one plant, and put a gridded key in [set] (one search per value), "
                                               "in [vary] or in a direction")
    if "objective" not in table:
        raise ConfigError("margins.objective", "is required")
    given = table["objective"]
    names = given if isinstance(given, list) and given else [given]
    objectives = tuple(search_objective(camp, "margins.objective", o) for o in names)
    if len(set(objectives)) != len(objectives):
        raise ConfigError("margins.objective", f"expected distinct objectives, got {given!r}")
    tolerance = table.get("tolerance")
    if tolerance is not None:
        tolerance = finite("margins.tolerance", tolerance)
        if tolerance <= 0:
            raise ConfigError("margins.tolerance", f"expected a positive number, got {tolerance!r}")
    dirs = table.get("directions")
    if not isinstance(dirs, dict) or not dirs:
        raise ConfigError("margins.directions", "expected a table [margins.directions] with at least one direction")
    directions = [_direction(name, t, camp.base, camp, tolerance) for name, t in dirs.items()]
    for a in directions:
        for b in directions:
            if a is not b and a.key == b.key and a.start != b.start:
                raise ConfigError(f'margins.directions."{b.name}".from', f"differs from {a.name}'s from, on the same "
                                                                         f"key {a.key}: one key has one nominal value")
    if camp.vary:
        space = Space.of(camp.vary)
        run_budget = whole("margins.budget", table.get("budget", DEFAULT_BUDGET), 1)
    else:
        if "budget" in table:
            raise ConfigError("margins.budget", "applies only with a [vary] box: without one each level is one run")
        space, run_budget = None, 1
    rays = whole("margins.rays", table.get("rays", 0), 0)
    if rays and len(directions) < 2:
        raise ConfigError("margins.rays", "needs two directions or more: one direction is its own ray")
    if rays > MAX_RAYS:
        raise ConfigError("margins.rays", f"expected at most {MAX_RAYS}, got {rays}")
    own_vary = dict(camp.vary)
    columns = {}
    for d in directions:  # the directions' keys as columns, before [vary]'s; their values come from the levels
        if d.key not in columns:
            lo, hi = np.minimum(d.start, d.stop), np.maximum(d.start, d.stop)
            params = (float(lo), float(hi)) if np.ndim(lo) == 0 else (tuple(map(float, lo)), tuple(map(float, hi)))
            columns[d.key] = Distribution("uniform", params, None if np.ndim(lo) == 0 else len(lo))
    camp.vary = {**columns, **own_vary}
    nominal = None if space is None else space.nominal(camp.base)
    population = default_population(space.dim, DEFAULT) if space is not None else 1
    m = Margins(camp, objectives, tolerance, run_budget, rays, directions, space, nominal, population)
    from .search import planned

    most = planned(m)
    if most > campaign_spec.MAX_RUNS:
        raise ConfigError("margins.budget" if space is not None else "margins.directions",
                          f"the search may make up to {most} runs, more than the limit of {campaign_spec.MAX_RUNS}: "
                          "fewer directions, rays or objectives, a coarser tolerance or a smaller budget")
    return m
