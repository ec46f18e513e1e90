"""The search space: ``[vary]``'s bounded distributions as the unit cube [0, 1]^d.

Each distribution maps its share of the cube's coordinates onto its values so that a uniform point
of the cube is a draw of the distribution itself: the ``random`` optimizer samples exactly what a
campaign would. Per key, in file order:

- ``uniform`` / ``loguniform`` on a scalar, or per component: one coordinate each (the inverse CDF);
- ``uniform`` / ``loguniform`` magnitude on a vector key: the magnitude, then its direction, uniform
  on the circle (one angle) or on the sphere (z in [-1, 1] and an angle: Archimedes' map);
- ``uniform_rotation``: three coordinates, Shoemake's map to a uniform unit quaternion;
- ``choice``: one coordinate cut into equal parts, one per value.

``normal`` is unbounded and so refused: a box has no place for it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..campaign.spec import Distribution
from ...errors import ConfigError
from ...support.geometry import quat_to_rot, rot_to_euler


def _coords(key: str, dist: Distribution) -> int:
    where = f'vary."{key}"'
    if dist.kind == "normal":
        raise ConfigError(f"{where}.normal", "is unbounded: a falsification searches a bounded box (accepted: "
                                            "uniform, loguniform, uniform_rotation, choice)")
    if dist.kind in ("choice",):
        return 1
    if dist.kind == "uniform_rotation":
        return 3
    if dist.per_component:
        return dist.size
    if dist.size is None:
        return 1
    if dist.size not in (2, 3):
        raise ConfigError(f"{where}.{dist.kind}", f"a magnitude on a vector of {dist.size} components has no "
                                                  "direction map here; give per-component bounds [[lows], [highs]]")
    return 1 + (dist.size - 1)


def _scalar(kind: str, lo: float, hi: float, u: float) -> float:
    if kind == "uniform":
        return float(lo + u * (hi - lo))
    return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))


@dataclass(frozen=True)
class Space:
    """The cube's coordinates, key by key (``keys[k]`` owns ``slices[k]``)."""

    keys: tuple[str, ...]
    dists: tuple[Distribution, ...]
    slices: tuple[slice, ...]

    @property
    def dim(self) -> int:
        return self.slices[-1].stop if self.slices else 0

    @classmethod
    def of(cls, vary: dict[str, Distribution]) -> "Space":
        keys, dists, slices, at = [], [], [], 0
        for key, dist in vary.items():
            n = _coords(key, dist)
            keys.append(key)
            dists.append(dist)
            slices.append(slice(at, at + n))
            at += n
        if not keys:
            raise ConfigError("vary", "a falsification searches [vary]'s box: vary at least one key")
        return cls(tuple(keys), tuple(dists), tuple(slices))

    def values(self, x) -> dict:
        """The scenario values at the cube's point ``x`` (clipped into [0, 1]), key -> value."""
        x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
        out = {}
        for key, dist, sl in zip(self.keys, self.dists, self.slices):
            u = x[sl]
            if dist.kind == "choice":
                k = min(int(u[0] * len(dist.params)), len(dist.params) - 1)
                out[key] = copy.deepcopy(dist.params[k])
            elif dist.kind == "uniform_rotation":
                a, b, c = float(u[0]), 2 * math.pi * float(u[1]), 2 * math.pi * float(u[2])
                q = np.array([math.sqrt(1 - a) * math.sin(b), math.sqrt(1 - a) * math.cos(b),
                              math.sqrt(a) * math.sin(c), math.sqrt(a) * math.cos(c)])
                q = q if q[0] >= 0 else -q
                out[key] = [float(v) for v in q] if dist.size == 4 else [float(v) for v in rot_to_euler(quat_to_rot(q))]
            elif dist.per_component:
                lo, hi = dist.params
                out[key] = [_scalar(dist.kind, a, b, float(v)) for a, b, v in zip(lo, hi, u)]
            else:
                lo, hi = dist.params
                r = _scalar(dist.kind, lo, hi, float(u[0]))
                if dist.size is None:
                    out[key] = r
                elif dist.size == 2:
                    th = 2 * math.pi * float(u[1])
                    out[key] = [float(r * math.cos(th)), float(r * math.sin(th))]
                else:
                    z, th = 2 * float(u[1]) - 1, 2 * math.pi * float(u[2])
                    s = math.sqrt(max(1 - z * z, 0.0))
                    out[key] = [float(r * s * math.cos(th)), float(r * s * math.sin(th)), float(r * z)]
        return out

    def nominal(self, base: dict) -> np.ndarray:
        """The cube's point of the scenario's own values (``base``, the raw scenario), key by key.

        A coordinate whose value the scenario does not give, or gives outside the box, is the box's
        centre (0.5): so is every direction coordinate of a vector key and of a rotation, whose
        scenario value need not be a point of the map."""
        from ...inputs import scenario as scenario_mod

        x = np.full(self.dim, 0.5)
        for key, dist, sl in zip(self.keys, self.dists, self.slices):
            value = scenario_mod.get_path(base, key)
            if value is None:
                continue
            if dist.kind == "choice":
                if value in dist.params:
                    x[sl.start] = (list(dist.params).index(value) + 0.5) / len(dist.params)
            elif dist.kind == "uniform_rotation":
                continue
            elif dist.per_component:
                lo, hi = dist.params
                for j, (a, b, v) in enumerate(zip(lo, hi, value)):
                    x[sl.start + j] = _inverse(dist.kind, a, b, v)
            elif dist.size is None:
                x[sl.start] = _inverse(dist.kind, *dist.params, value)
            else:
                x[sl.start] = _inverse(dist.kind, *dist.params, float(np.linalg.norm(value)))
        return x


def _inverse(kind: str, lo: float, hi: float, v) -> float:
    """``_scalar``'s inverse: the coordinate of value ``v``, or 0.5 where ``v`` is outside [lo, hi] (or not a number)."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return 0.5
    if not lo <= v <= hi or hi == lo:
        return 0.5
    if kind == "uniform":
        return (v - lo) / (hi - lo)
    return (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
