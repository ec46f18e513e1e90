"""Desired trajectories p_d(t) with their first three time derivatives.

Theorem 1 asks for a bounded, three-times continuously differentiable p_d: the
law uses p_d, its first two derivatives, and the third through alpha-dot.
Every reference returns ``(p_d, p_d', p_d'', p_d''')`` as one ``(4, n)`` array.

The parameter names of each class are the scenario contract (``[reference]``
in a scenario file); ``from_config`` builds one from that table.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..errors import ConfigError
from ..support.validate import number


class Reference:
    """Base class: a desired position trajectory in ``dim`` dimensions."""

    #: Name used as ``[reference] type``.
    kind: str = ""

    def __init__(self, dim: int):
        self.dim = dim

    def __call__(self, t: float) -> np.ndarray:
        """Return the (4, dim) array [p_d, p_d', p_d'', p_d'''] at time t."""
        return self.table(np.array([float(t)]))[0]

    def table(self, times: np.ndarray) -> np.ndarray:
        """The same at every time, shape (len(times), 4, dim), vectorized.

        The runner evaluates the whole time grid once instead of once per step.
        """
        raise NotImplementedError

    def position(self, t: float) -> np.ndarray:
        return self(t)[0]


class ClosedForm(Reference):
    """A reference whose ``components`` are formulas in t: one call evaluates them on the scalar t.

    ``components(t)`` gives, for each axis, (p, p', p'', p-triple-dot) for an array of times or for
    one time, by the same numpy operations in the same order, so a call and ``table`` agree bit for
    bit (tests/test_references.py) while a call skips the array machinery (the continuous-time plant's
    adaptive integrator calls it hundreds of thousands of times).
    """

    def components(self, t):
        raise NotImplementedError

    def __call__(self, t: float) -> np.ndarray:
        out = np.zeros((4, self.dim))
        for j, axis in enumerate(self.components(np.float64(t))):
            out[:, j] = axis
        return out

    def table(self, times):
        out = np.zeros((len(times), 4, self.dim))
        for j, axis in enumerate(self.components(np.asarray(times, dtype=float))):
            for i, value in enumerate(axis):
                out[:, i, j] = value
        return out


class Unicycle(ClosedForm):
    """The paper's virtual unicycle (Section 5.1).

    x' = u_d cos(theta), y' = u_d sin(theta), theta = theta0 + w_d t, integrated
    in closed form. A spatial vehicle tracks it in the plane z = 0.

    Parameters
    ----------
    speed : float
        u_d, m/s.
    turn_rate : float
        w_d, rad/s.
    pose : sequence of 3 floats
        [x0, y0, theta0] at t = 0.
    """

    kind = "unicycle"

    def __init__(self, dim: int, speed: float, turn_rate: float, pose):
        super().__init__(dim)
        self.speed, self.turn_rate = float(speed), float(turn_rate)
        self.x0, self.y0, self.theta0 = (float(c) for c in pose)

    def heading(self, t: float) -> float:
        return self.theta0 + self.turn_rate * t

    def components(self, t):
        u, w = self.speed, self.turn_rate
        th = self.theta0 + w * t
        c, s = np.cos(th), np.sin(th)
        if w != 0.0:
            x = self.x0 + u / w * (s - math.sin(self.theta0))
            y = self.y0 - u / w * (c - math.cos(self.theta0))
        else:
            x, y = self.x0 + u * c * t, self.y0 + u * s * t
        return [(x, u * c, -u * w * s, -u * w * w * c), (y, u * s, u * w * c, -u * w * w * s)]


class Helix(ClosedForm):
    """p_d(t) = center + [r cos(2 pi t / T), r sin(2 pi t / T), climb_rate t] (Section 5.2).

    A planar vehicle gets the circle (the third component is dropped and
    ``climb_rate`` must be 0).
    """

    kind = "helix"

    def __init__(self, dim: int, radius: float, period: float, climb_rate: float = 0.0, center=None):
        super().__init__(dim)
        self.radius, self.period, self.climb_rate = float(radius), float(period), float(climb_rate)
        self.center = np.zeros(dim) if center is None else np.asarray(center, dtype=float)

    def components(self, t):
        r, w, k = self.radius, 2.0 * math.pi / self.period, self.center
        c, s = np.cos(w * t), np.sin(w * t)
        axes = [(r * c + k[0], -r * w * s, -r * w * w * c, r * w**3 * s),
                (r * s + k[1], r * w * c, -r * w * w * s, -r * w**3 * c)]
        if self.dim == 3:
            axes.append((self.climb_rate * t + k[2], self.climb_rate, 0.0, 0.0))
        return axes


class Setpoint(Reference):
    """p_d(t) = position: the regulation case of Remark 1."""

    kind = "setpoint"

    def __init__(self, dim: int, position):
        super().__init__(dim)
        self._out = np.zeros((4, dim))
        self._out[0] = position

    def table(self, times):
        return np.repeat(self._out[None], len(times), axis=0)


class Lissajous(Reference):
    """p_d,i(t) = center_i + amplitude_i sin(frequency_i t + phase_i), frequency in rad/s."""

    kind = "lissajous"

    def __init__(self, dim: int, amplitude, frequency, phase=None, center=None):
        super().__init__(dim)
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.frequency = np.asarray(frequency, dtype=float)
        self.phase = np.zeros(dim) if phase is None else np.asarray(phase, dtype=float)
        self.center = np.zeros(dim) if center is None else np.asarray(center, dtype=float)

    def table(self, times):
        a, w = self.amplitude, self.frequency
        arg = np.outer(times, w) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return np.stack([self.center + a * s, a * w * c, -a * w * w * s, -a * w**3 * c], axis=1)


class Waypoints(Reference):
    """A quintic spline through ``points`` at ``times``, starting and ending at rest.

    The spline is C^4, so p_d''' is continuous inside [times[0], times[-1]].
    Velocity and acceleration are clamped to zero at both ends; outside the
    interval p_d holds the end point (p_d''' jumps there, which only bounds
    the law's feed-forward, as Theorem 1 needs p_d''' bounded, not zero).
    """

    kind = "waypoints"

    def __init__(self, dim: int, points, times):
        super().__init__(dim)
        self.points = np.asarray(points, dtype=float)
        self.times = np.asarray(times, dtype=float)
        rest = [(1, np.zeros(dim)), (2, np.zeros(dim))]
        from scipy.interpolate import make_interp_spline  # imported where used: 0.2 s of every start-up otherwise

        self._spline = make_interp_spline(self.times, self.points, k=5, bc_type=(rest, rest))
        self._derivs = [self._spline.derivative(k) for k in (1, 2, 3)]

    def table(self, times):
        out = np.zeros((len(times), 4, self.dim))
        out[times <= self.times[0], 0] = self.points[0]
        out[times >= self.times[-1], 0] = self.points[-1]
        inside = (times > self.times[0]) & (times < self.times[-1])
        ti = times[inside]
        out[inside, 0] = self._spline(ti)
        for k, d in enumerate(self._derivs, start=1):
            out[inside, k] = d(ti)
        return out


#: Shortest and longest time span (s) a reference parameter may have: a helix period, a waypoint interval.
SPAN = (1e-3, 1e9)
#: Largest |p_d^(k)| (SI units) a reference may reach; past it the law's feed-forward is meaningless.
MAX_DERIVATIVE = 1e9


def check_table(table: np.ndarray, kind: str) -> None:
    """Refuse a reference whose p_d or derivatives overflow on the run's time grid."""
    peak = np.abs(table).max() if np.isfinite(table).all() else None
    if peak is None or peak > MAX_DERIVATIVE:
        what = "is not finite" if peak is None else f"reaches {peak:.3g}"
        raise ConfigError("reference", f"the {kind} reference's p_d or one of its first three derivatives {what} "
                                       f"on [0, duration]; its parameters must keep each below {MAX_DERIVATIVE:g}")


# --- construction from a scenario table --------------------------------------------------------


def _number(key: str, value: Any, positive: bool = False) -> float:
    value = number(key, value)
    if positive and value <= 0:
        raise ConfigError(key, f"expected a positive number, got {value!r}")
    return float(value)


def _vector(key: str, value: Any, length: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) != length:
        raise ConfigError(key, f"expected a list of {length} numbers, got {value!r}")
    return np.array([_number(key, v) for v in value])


def _unicycle(dim, p):
    return Unicycle(dim, _number("reference.speed", p["speed"]),
                    _number("reference.turn_rate", p["turn_rate"]),
                    _vector("reference.pose", p.get("pose", [0.0, 0.0, 0.0]), 3))


def _helix(dim, p):
    climb = _number("reference.climb_rate", p.get("climb_rate", 0.0))
    if dim == 2 and climb != 0.0:
        raise ConfigError("reference.climb_rate", "a planar vehicle needs climb_rate = 0")
    period = _number("reference.period", p["period"], positive=True)
    if not SPAN[0] <= period <= SPAN[1]:
        raise ConfigError("reference.period", f"expected a period in [{SPAN[0]:g}, {SPAN[1]:g}] s, got {period!r}")
    return Helix(dim, _number("reference.radius", p["radius"], positive=True), period, climb,
                 _vector("reference.center", p.get("center", [0.0] * dim), dim))


def _setpoint(dim, p):
    return Setpoint(dim, _vector("reference.position", p["position"], dim))


def _lissajous(dim, p):
    return Lissajous(dim, _vector("reference.amplitude", p["amplitude"], dim),
                     _vector("reference.frequency", p["frequency"], dim),
                     _vector("reference.phase", p.get("phase", [0.0] * dim), dim),
                     _vector("reference.center", p.get("center", [0.0] * dim), dim))


def _waypoints(dim, p):
    pts, times = p["points"], p["times"]
    if not isinstance(pts, list) or len(pts) < 2:
        raise ConfigError("reference.points", f"expected a list of at least 2 points, got {pts!r}")
    points = np.array([_vector(f"reference.points[{i}]", q, dim) for i, q in enumerate(pts)])
    if not isinstance(times, list) or len(times) != len(pts):
        raise ConfigError("reference.times", f"expected {len(pts)} numbers, one per point")
    tt = np.array([_number("reference.times", v) for v in times])
    if np.any(np.diff(tt) <= 0):
        raise ConfigError("reference.times", f"must strictly increase, got {times!r}")
    gaps = np.diff(tt)
    if gaps.min() < SPAN[0] or tt[-1] - tt[0] > SPAN[1] or np.abs(tt).max() > SPAN[1]:
        raise ConfigError("reference.times", f"each interval must be at least {SPAN[0]:g} s and the times within "
                                             f"+-{SPAN[1]:g} s, got {times!r}")
    try:
        return Waypoints(dim, points, tt)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError("reference.times", f"no quintic spline fits these points and times ({exc})") from None


#: type name -> (builder, required keys, optional keys)
REFERENCES: dict[str, tuple[Callable, set, set]] = {
    "unicycle": (_unicycle, {"speed", "turn_rate"}, {"pose"}),
    "helix": (_helix, {"radius", "period"}, {"climb_rate", "center"}),
    "setpoint": (_setpoint, {"position"}, set()),
    "lissajous": (_lissajous, {"amplitude", "frequency"}, {"phase", "center"}),
    "waypoints": (_waypoints, {"points", "times"}, set()),
}


def from_config(table: dict, dim: int) -> Reference:
    """Build a reference from a scenario's ``[reference]`` table for a ``dim``-D vehicle."""
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in REFERENCES:  # a list or a table is unhashable: no TypeError here
        raise ConfigError("reference.type", f"expected one of {', '.join(REFERENCES)}, got {kind!r}")
    build, required, optional = REFERENCES[kind]
    params = {k: v for k, v in table.items() if k != "type"}
    missing = sorted(required - params.keys())
    if missing:
        raise ConfigError(f"reference.{missing[0]}", f"required for a {kind} reference")
    unknown = sorted(params.keys() - required - optional)
    if unknown:
        accepted = ", ".join(sorted(required | optional))
        raise ConfigError(f"reference.{unknown[0]}", f"unknown key for a {kind} reference (accepted: {accepted})")
    return build(dim, params)
