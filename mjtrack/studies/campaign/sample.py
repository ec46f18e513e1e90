"""Draws: sample i of a campaign, as a pure function of (seed, i).

With a grid of G points, sample i is random draw r = i // G at grid point g = i % G, so every
grid point sees the same random starts, and the draws of sample i do not depend on how many
samples the campaign has. Each key has its own stream, seeded by (seed, r, crc32(key)): adding
or removing one varied key leaves every other key's draws unchanged.
"""

from __future__ import annotations

import copy
import zlib
from typing import Any

import numpy as np

from ...inputs import scenario as scenario_mod
from ...control import protocol
from ...support.geometry import quat_to_rot, rot_to_euler
from .spec import PLANT_KEY, Campaign, Distribution


def _rng(*words: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(list(words)))


def sample_seed(seed: int, r: int) -> int:
    """The per-sample seed (the row's ``seed``): it seeds the sensor noise unless the campaign sets one."""
    return int(np.random.SeedSequence([seed, r]).generate_state(1, dtype=np.uint32)[0])


def _direction(rng: np.random.Generator, n: int) -> np.ndarray:
    while True:
        x = rng.standard_normal(n)
        norm = float(np.linalg.norm(x))
        if norm > 1e-12:
            return x / norm


def _scalar(rng: np.random.Generator, kind: str, a: float, b: float) -> float:
    if kind == "uniform":
        return float(rng.uniform(a, b))
    if kind == "normal":
        return float(rng.normal(a, b))
    return float(np.exp(rng.uniform(np.log(a), np.log(b))))  # loguniform


def draw_value(dist: Distribution, rng: np.random.Generator) -> Any:
    """One value of ``dist``: a float, a list of floats (vector keys), or a choice's value."""
    if dist.kind == "choice":
        return copy.deepcopy(dist.params[int(rng.integers(len(dist.params)))])
    if dist.kind == "uniform_rotation":
        q = _direction(rng, 4)  # a uniform point on S^3 is a uniformly random rotation
        q = q if q[0] >= 0 else -q
        return [float(x) for x in q] if dist.size == 4 else [float(x) for x in rot_to_euler(quat_to_rot(q))]
    a, b = dist.params
    if dist.per_component:
        return [_scalar(rng, dist.kind, lo, hi) for lo, hi in zip(a, b)]
    x = _scalar(rng, dist.kind, a, b)
    if dist.size is None:
        return x
    return [float(c) for c in x * _direction(rng, dist.size)]


def draws(camp: Campaign, i: int) -> dict[str, Any]:
    """The varied and gridded values of sample ``i``, key -> value, in the row's order."""
    r, g = divmod(i, camp.grid_size)
    out = {key: draw_value(dist, _rng(camp.seed, r, zlib.crc32(key.encode()))) for key, dist in camp.vary.items()}
    out.update(zip(camp.grid, copy.deepcopy(camp.grid_point(g))))
    return out


def plant_for(camp: Campaign, values: dict[str, Any]) -> str:
    """The plant sample ``values`` runs on: its grid point's, or the campaign's one."""
    return values.get(PLANT_KEY, camp.plant)


def scenario_for(camp: Campaign, i: int, values: dict[str, Any] | None = None) -> tuple[dict, dict[str, Any], int]:
    """(raw scenario, drawn values, per-sample seed) of sample ``i``; the raw dict is not yet validated.

    ``values`` replaces the draws when a search chose them (``mjtrack.studies.falsify``): sample ``i`` then
    only seeds the sensor noise."""
    values = draws(camp, i) if values is None else copy.deepcopy(values)
    seed = sample_seed(camp.seed, i // camp.grid_size)
    raw = copy.deepcopy(camp.base)
    for key, value in values.items():
        if key not in ("controller.type", PLANT_KEY):  # a drawn controller replaces the whole table, below
            scenario_mod.set_path(raw, key, value)
    if "controller.type" in values:  # the scenario's own, or a baseline (spec checked the name)
        raw["controller"] = protocol.switched(raw["controller"], values["controller.type"])
    noise = scenario_mod.get_path(raw, "disturbance.sensor_noise")
    fixed = "disturbance.sensor_noise.seed" in camp.set or "disturbance.sensor_noise.seed" in values
    if isinstance(noise, dict) and not fixed:
        noise["seed"] = seed
    raw["name"] = f"{camp.name}[{i}]"
    return raw, values, seed
