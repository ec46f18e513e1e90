"""Scenario files: the TOML schema, its validation, and ``--set`` overrides.

A scenario is read in two passes, both before anything is written:

1. ``load`` parses the TOML, applies ``--set key.path=value`` overrides and
   checks every key's presence and type against ``SCHEMA``;
2. ``build`` compiles the vehicle and checks what depends on it: vector
   lengths, positive-definite gains, Assumption 2 for delta at the start.

Every failure is a ``ConfigError`` whose message names the key and the
accepted values.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..plants import disturbance
from ..control import references
from ..verdict import requirements
from .. import vehicles
from . import tomlfile
from .tomlfile import read_toml
from ..vehicles.base import SCALE_RANGE, hull_hydrodynamics
from ..control import protocol
from ..control.isolate import ISOLATION
from ..control.certificate import Certificate, certify
from ..control.gains import Gains, positive, spd_matrix, synthesize, vector
from ..control.law import AguiarHespanha
from ..errors import ConfigError, RankError
from ..support.paths import is_file
from ..support.validate import shown, is_number, number
from ..support.logformat import log_columns
from ..support.geometry import euler_to_rot, quat_to_rot
from ..plants.base import layout_for
from ..plants.mujoco import INTEGRATORS

INTEGRATOR_NAMES = {int(v): k for k, v in INTEGRATORS.items()}

# --- pass 1: presence and types ----------------------------------------------------------------

_NUM, _STR, _BOOL, _LIST, _TABLE, _NUM_OR_LIST = "number", "string", "boolean", "list", "table", "number or list"

_TYPES = {
    _NUM: is_number,
    _STR: lambda v: isinstance(v, str),
    _BOOL: lambda v: isinstance(v, bool),
    _LIST: lambda v: isinstance(v, list),
    _TABLE: lambda v: isinstance(v, dict),
    _NUM_OR_LIST: lambda v: isinstance(v, list) or is_number(v),
}

#: section -> key -> type; a section of None is a top-level key. "reference" is checked by its type,
#: "requirements" (name = "STL formula") by ``mjtrack.verdict.requirements`` against the vehicle's signals.
SCHEMA: dict[str | None, dict[str, str]] = {
    None: {"name": _STR, "description": _STR, "vehicle": _STR, "vehicle_type": _STR, "duration": _NUM},
    "physics": {"timestep": _NUM, "integrator": _STR, "actuator_limits": _BOOL, "actuator_limit_scale": _NUM,
                "added_mass": _STR},
    "environment": {"current": _LIST},
    "controller": {"type": _STR, "rate": _NUM, "ke": _NUM, "K_phi": _NUM_OR_LIST, "K_z2": _NUM_OR_LIST,
                   "delta": _LIST, "z2_weight": _NUM, "phi_weight": _NUM, "h_form": _STR, "synthesis": _TABLE,
                   "model": _TABLE, "commands": _LIST, "target": _STR, "params": _TABLE, "isolation": _STR},
    "reference": {},
    "initial": {"position": _LIST, "yaw": _NUM, "euler": _LIST, "quaternion": _LIST, "velocity": _LIST,
                "angular_velocity": _NUM_OR_LIST},
    "output": {"log_rate": _NUM},
    "limits": {"max_position_error": _NUM},
    "disturbance": {"sensor_noise": _TABLE, "input_delay": _NUM},
    "requirements": {},
}
REQUIRED = {None: ("name", "vehicle", "duration"), "controller": ("type",), "reference": ("type",),
            "initial": ("position",)}
CONTROLLERS = ("aguiar-hespanha", "open-loop", "python", *protocol.BUILTIN)


def _check_types(raw: dict) -> None:
    sections = [s for s in SCHEMA if s]
    for key, value in raw.items():
        if key in SCHEMA[None]:
            _check_one(key, value, SCHEMA[None][key])
        elif key in sections:
            if not isinstance(value, dict):
                raise ConfigError(key, f"expected a table [{key}]")
            if key in ("reference", "requirements"):
                continue
            for sub, subval in value.items():
                if sub not in SCHEMA[key]:
                    raise ConfigError(f"{key}.{sub}", f"unknown key (accepted: {', '.join(SCHEMA[key])})")
                _check_one(f"{key}.{sub}", subval, SCHEMA[key][sub])
        else:
            accepted = ", ".join([*SCHEMA[None], *(f"[{s}]" for s in sections)])
            raise ConfigError(key, f"unknown key (accepted: {accepted})")
    for section, keys in REQUIRED.items():
        table = raw if section is None else raw.get(section)
        for k in keys:
            if table is None or k not in table:
                raise ConfigError(k if section is None else f"{section}.{k}", "is required")


def _check_one(key: str, value: Any, kind: str) -> None:
    if not _TYPES[kind](value):
        raise ConfigError(key, f"expected a {kind}, got {shown(value)}")
    if kind in (_NUM, _NUM_OR_LIST) and not isinstance(value, list):
        number(key, value)


def parse_assignment(assignment: str) -> tuple[str, Any]:
    """``key.path=value`` as (``key.path``, value): the value parsed as TOML, bare words as strings."""
    path, sep, text = assignment.partition("=")
    if not sep or not all(path.strip().split(".")):
        raise ConfigError("--set", f"expected key.path=value, got {assignment!r}")
    try:
        value = tomlfile.loads(f"v = {text}", "--set", f"the value of {path.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    return path.strip(), value


def apply_override(raw: dict, assignment: str) -> None:
    """Apply one ``key.path=value`` (``parse_assignment``)."""
    set_path(raw, *parse_assignment(assignment))


def set_path(raw: dict, path: str, value: Any) -> None:
    """Set the dotted ``path`` (``controller.model.mass_scale``) to ``value``, making tables on the way.

    A path of more than ``MAX_DEPTH`` keys is refused: the tables it would make nest deeper than a TOML file
    may (each later walk of the scenario would reach Python's recursion limit)."""
    keys = path.split(".")
    if len(keys) > tomlfile.MAX_DEPTH:
        raise ConfigError(path[:60] + ("..." if len(path) > 60 else ""),
                          f"a key path of {len(keys)} keys; mjtrack reads at most {tomlfile.MAX_DEPTH} levels")
    table = raw
    for k in keys[:-1]:
        table = table.setdefault(k, {})
        if not isinstance(table, dict):
            raise ConfigError(path, "cannot set a key inside a non-table value")
    table[keys[-1]] = value


def get_path(raw: dict, path: str, default: Any = None) -> Any:
    """The value at the dotted ``path``, or ``default``."""
    table = raw
    for k in path.split("."):
        if not isinstance(table, dict) or k not in table:
            return default
        table = table[k]
    return table


def check_key(raw: dict, path: str, model=None) -> None:
    """Raise ConfigError unless the dotted ``path`` is a key the schema has, for this scenario.

    ``controller.model.*`` keys are checked against ``model`` (the vehicle model) when given,
    ``reference.*`` against the scenario's reference type.
    """
    keys = path.split(".")
    sections = [s for s in SCHEMA if s]
    if len(keys) == 1:
        if keys[0] not in SCHEMA[None]:
            raise ConfigError(path, f"not a scenario key (accepted: {', '.join(SCHEMA[None])}, or section.key)")
        return
    section, sub, rest = keys[0], keys[1], keys[2:]
    if section not in sections:
        raise ConfigError(path, f"no section [{section}] in a scenario (accepted: {', '.join(sections)})")
    if section == "reference":
        kind = get_path(raw, "reference.type")
        accepted = {"type"} | (set().union(*references.REFERENCES[kind][1:]) if kind in references.REFERENCES else set())
        if sub not in accepted or rest:
            raise ConfigError(path, f"not a key of a {kind} reference (accepted: {', '.join(sorted(accepted))})")
        return
    if section == "requirements":
        if rest:
            raise ConfigError(path, "name one requirement, e.g. requirements.settles")
        return
    if sub not in SCHEMA[section]:
        raise ConfigError(path, f"not a key of [{section}] (accepted: {', '.join(SCHEMA[section])})")
    nested = {("controller", "synthesis"): ("epsilon", "rate"),
              ("disturbance", "sensor_noise"): (*disturbance.NOISE_SIGNALS, "seed")}
    if (section, sub) == ("controller", "params"):  # the controller's own keyword arguments
        if len(rest) != 1:
            raise ConfigError(path, "name one key of controller.params, e.g. controller.params.b")
        return
    if (section, sub) == ("controller", "model"):
        if model is None:  # its keys are the vehicle's: build checks them (scaled, _controller_model)
            if len(rest) != 1:
                raise ConfigError(path, "name one key of controller.model, e.g. controller.model.mass_scale")
            return
        nested[section, sub] = (*model.SCALES, *(("hydrodynamics",) if vehicles.hydrodynamics(model) else ()))
    if rest:
        accepted = nested.get((section, sub))
        if accepted is None or len(rest) > 1 or rest[0] not in accepted:
            what = f"(accepted: {', '.join(accepted)})" if accepted else f"({section}.{sub} has no sub-keys)"
            raise ConfigError(path, f"not a key of {section}.{sub} {what}")
    elif SCHEMA[section][sub] == _TABLE:
        raise ConfigError(path, f"{section}.{sub} is a table: name one of its keys")


#: The scenario's keys whose value may name a file, each with the suffix that makes it a path (a vehicle
#: without ``.xml`` is a shipped name). Every such value is made absolute against the directory of the file
#: that names it (``absolute_paths``), so a copy of that file elsewhere (a run's scenario.toml, a campaign's
#: campaign.toml) still names the same file, from any directory.
PATH_KEYS = {"vehicle": ".xml"}


def absolute_paths(table: dict, keys: dict[str, str], base: Path) -> dict:
    """A copy of ``table`` in which each relative path under one of the dotted ``keys`` (a string ending in
    the key's suffix, or each such string of a list: a campaign's ``[grid]``, or of a ``{ choice = [...] }``:
    its ``[vary]``) is made absolute against
    ``base``: the one function that makes a file's paths portable. Values of other types are left to the
    type checks.

    Parameters
    ----------
    table : dict
        A scenario's or a campaign file's table, as ``tomllib`` reads it; not changed.
    keys : dict
        Dotted key -> the suffix that makes its value a path (``PATH_KEYS``; a campaign's own, ``spec``).
    base : Path
        The directory relative paths are relative to.

    Returns
    -------
    dict
        ``table`` itself when nothing changed, else the changed copy.
    """
    def absolute(value, suffix):
        if not isinstance(value, str) or not value.endswith(suffix) or os.path.isabs(value):
            return value
        joined = os.path.join(base, value)
        try:  # realpath, not Path.resolve: a loop of links raises there; the look-up (path_stat) says so
            return os.path.realpath(joined)
        except ValueError:  # a NUL byte: refused, naming its key, where the file is looked up
            return joined

    def each(value, suffix):  # a value, a list of them ([grid]), or a campaign's [vary] draw { choice = [...] }
        if isinstance(value, list):
            return [absolute(v, suffix) for v in value]
        if isinstance(value, dict) and isinstance(value.get("choice"), list):
            return {**value, "choice": each(value["choice"], suffix)}
        return absolute(value, suffix)

    out = table
    for key, suffix in keys.items():
        value = get_path(table, key)
        moved = each(value, suffix)
        if moved != value:
            out = copy.deepcopy(out) if out is table else out
            set_path(out, key, moved)
    return out


def check(raw: dict) -> None:
    """Pass 1 on a scenario held as a dict (keys and types), as ``load`` does for a file."""
    _check_types({k: v for k, v in raw.items() if not k.startswith("_")})  # "_path" is load's note


def load(path: str | Path, overrides: list[str] = ()) -> dict:
    """Read a scenario file, apply overrides, and check keys and types (pass 1).

    Returns
    -------
    dict
        The raw scenario, with the file path under ``"_path"``.
    """
    path = Path(path)
    if not is_file("scenario", path):
        raise ConfigError("scenario", f"no such file: {path}")
    raw, _ = read_toml(path, "scenario")
    # A path is relative to what names it (the scenario file, or the command line's working directory for
    # --set), so a run can be replayed from anywhere.
    raw = absolute_paths(raw, PATH_KEYS, Path(os.path.realpath(path)).parent)
    for assignment in overrides:
        apply_override(raw, assignment)
    raw = absolute_paths(raw, PATH_KEYS, Path.cwd())
    _check_types(raw)
    raw["_path"] = str(path)
    return raw


def dumps(raw: dict) -> str:
    """The scenario as run (overrides applied, vehicle path resolved) as TOML text that ``load`` reads
    back to the same values."""
    import tomli_w

    body = {k: v for k, v in raw.items() if not k.startswith("_")}
    source = json.dumps(str(raw.get("_path", "?")))  # quoted: a path may hold any character
    return f"# The scenario as run: {source} with its --set overrides applied.\n" + tomli_w.dumps(body)


# --- pass 2: what depends on the vehicle -------------------------------------------------------


@dataclass
class Setup:
    """Everything a run needs, validated and built from a scenario."""

    raw: dict
    name: str
    description: str
    vehicle: vehicles.LoadedVehicle
    controller_model: Any
    reference: references.Reference
    duration: float
    timestep: float
    integrator: str
    actuator_limits: bool
    control_every: int
    log_every: int
    qpos0: np.ndarray
    qvel0: np.ndarray
    max_position_error: float
    gains: Gains | None
    commands: np.ndarray | None
    law: AguiarHespanha | None
    added_mass: str | None
    """"complete" or "native" for a vehicle in a fluid, None otherwise."""
    certificate: Certificate | None = None
    """Theorem 1's (epsilon, lambda) for the law's gains on the controller's nominal model."""
    noise: disturbance.SensorNoise | None = None
    delay: disturbance.InputDelay | None = None
    controller: Any = None
    """A controller of the protocol (``mjtrack.control.protocol``) when it is neither the law nor open-loop."""
    controller_files: list = field(default_factory=list)
    """A user's controller's closure: the files of every module its import brought in (provenance hashes them)."""
    input_sha256: dict = field(default_factory=dict)
    """path -> SHA-256 of the scenario's and its vehicle's files as this build read them, before a controller's
    code ran (``provenance.record``'s ``known``); empty for the law and open-loop."""
    requirements: dict = field(default_factory=dict)
    """``[requirements]``: name -> ``mjtrack.verdict.requirements.Requirement``, checked against ``signals``."""
    signals: dict = field(default_factory=dict)
    """The signals a requirement may name (``mjtrack.verdict.requirements.signals``)."""

    @property
    def n_steps(self) -> int:
        """Physics steps in the run: the duration on the physics grid, its last step up to half a step past it
        (the one count the runner, the environment and every progress bar use)."""
        return int(round(self.duration / self.timestep))

    def command_limits(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """(lo, hi, clip): each actuator's command range, -inf..inf where the MJCF sets none or
        ``physics.actuator_limits`` is off, and whether any limit applies."""
        mj = self.vehicle.mjmodel
        lo, hi = mj.actuator_ctrlrange[:, 0].copy(), mj.actuator_ctrlrange[:, 1].copy()
        limited = self.actuator_limits & mj.actuator_ctrllimited.astype(bool)
        lo[~limited], hi[~limited] = -np.inf, np.inf
        return lo, hi, bool(limited.any())


def _every(key: str, rate: float | None, dt: float) -> int:
    """Steps between events at ``rate`` Hz; the rate must divide 1/dt to keep the grid exact."""
    if rate is None:
        return 1
    rate = positive(key, rate)
    steps = 1.0 / (rate * dt)
    if not math.isfinite(steps) or steps > MAX_STEPS:
        raise ConfigError(key, f"{rate} Hz is too low: one event every {steps:.3g} steps of {dt} s")
    k = round(steps)
    if k < 1 or abs(k * rate * dt - 1.0) > 1e-9:
        raise ConfigError(key, f"must be 1/timestep divided by a whole number (timestep {dt} s), got {rate}")
    return k


def _controller_model(veh, table: dict):
    """The controller's copy of the vehicle: its hydrodynamics choice, then any mismatch scaling."""
    model = veh.model
    hydro = table.pop("hydrodynamics", None)
    if hydro is not None:
        choices = vehicles.hydrodynamics(model)
        if not choices:
            raise ConfigError("controller.model.hydrodynamics", f"applies only to vehicles in a fluid; {veh.name} has none")
        if hydro not in choices:
            raise ConfigError("controller.model.hydrodynamics", f"expected one of {', '.join(choices)}, got {hydro!r}")
        model = vehicles.with_hydrodynamics(model, hydro, veh.mjmodel)
    return model.perturbed(**table)


#: The magnitudes a gain, a weight or a synthesis target may take. Products of two gains (k_e^2 in h, K_phi M^-1,
#: lambda gamma in the certificate) must stay finite and non-zero in double precision; every physical gain lies
#: many decades inside.
GAIN_RANGE = (1e-100, 1e100)


def _gain_range(key: str, values) -> None:
    lo, hi = GAIN_RANGE
    for x in np.atleast_1d(values):
        if x != 0 and not lo <= abs(x) <= hi:
            raise ConfigError(key, f"{x:g} is outside the accepted magnitudes [{lo:g}, {hi:g}] (products of "
                                   "two such gains would overflow or vanish in double precision)")


def _gains(ctl: dict, veh) -> Gains:
    g = _gains_of(ctl, veh)
    for key, values in (("controller.ke", g.ke), ("controller.K_phi", np.linalg.eigvalsh(g.K_phi)),
                        ("controller.K_z2", np.linalg.eigvalsh(g.K_z2)), ("controller.delta", g.delta),
                        ("controller.z2_weight", g.z2_weight), ("controller.phi_weight", g.phi_weight)):
        _gain_range(key, values)
    return g


def _gains_of(ctl: dict, veh) -> Gains:
    n, m = veh.dim, len(veh.actuated)
    if "delta" not in ctl:
        raise ConfigError("controller.delta", "is required for the aguiar-hespanha controller")
    delta = vector("controller.delta", ctl["delta"], n)
    c = positive("controller.z2_weight", ctl.get("z2_weight", 1.0))
    b = positive("controller.phi_weight", ctl.get("phi_weight", 1.0))
    h_form = ctl.get("h_form", "section3")
    if h_form not in ("section3", "section5"):
        raise ConfigError("controller.h_form", f'expected "section3" or "section5", got {h_form!r}')
    if "synthesis" in ctl:
        clash = [k for k in ("ke", "K_phi", "K_z2") if k in ctl]
        if clash:
            raise ConfigError(f"controller.{clash[0]}", "give either [controller.synthesis] or ke, K_phi, K_z2")
        syn = ctl["synthesis"]
        unknown = sorted(set(syn) - {"epsilon", "rate"})
        if unknown:
            raise ConfigError(f"controller.synthesis.{unknown[0]}", "unknown key (accepted: epsilon, rate)")
        for k in ("epsilon", "rate"):
            if k not in syn:
                raise ConfigError(f"controller.synthesis.{k}", "is required")
        Ja = veh.J[np.ix_(veh.actuated, veh.actuated)]
        eps, rate = positive("controller.synthesis.epsilon", syn["epsilon"]), positive("controller.synthesis.rate", syn["rate"])
        _gain_range("controller.synthesis.epsilon", eps)
        _gain_range("controller.synthesis.rate", rate)
        _gain_range("controller.delta", delta)
        g = synthesize(eps, rate, delta, veh.M, Ja, c, b)
        return replace(g, h_form=h_form)
    for k in ("ke", "K_phi", "K_z2"):
        if k not in ctl:
            raise ConfigError(f"controller.{k}", "is required (or give [controller.synthesis])")
    return Gains(ke=positive("controller.ke", ctl["ke"]), K_phi=spd_matrix("controller.K_phi", ctl["K_phi"], n),
                 K_z2=spd_matrix("controller.K_z2", ctl["K_z2"], m), delta=delta, z2_weight=c, h_form=h_form,
                 phi_weight=b)


def _initial(ini: dict, veh) -> tuple[np.ndarray, np.ndarray]:
    n, nw = veh.dim, veh.nw
    pos = vector("initial.position", ini["position"], n)
    vel = vector("initial.velocity", ini.get("velocity", [0.0] * n), n)
    wv = ini.get("angular_velocity", 0.0 if nw == 1 else [0.0] * nw)
    if nw == 1:
        if isinstance(wv, list):
            raise ConfigError("initial.angular_velocity", "expected a number (the yaw rate) for a planar vehicle")
        w = np.array([float(wv)])
    else:
        w = vector("initial.angular_velocity", wv, nw)
    if n == 2:
        for k in ("euler", "quaternion"):
            if k in ini:
                raise ConfigError(f"initial.{k}", "a planar vehicle takes initial.yaw")
        attitude = np.array([float(ini.get("yaw", 0.0))])
    else:
        if "yaw" in ini:
            raise ConfigError("initial.yaw", "a spatial vehicle takes initial.euler or initial.quaternion")
        if "euler" in ini and "quaternion" in ini:
            raise ConfigError("initial.quaternion", "give initial.euler or initial.quaternion, not both")
        if "quaternion" in ini:
            q = vector("initial.quaternion", ini["quaternion"], 4)
            if abs(np.linalg.norm(q) - 1.0) > 1e-6:
                raise ConfigError("initial.quaternion", f"must be a unit quaternion [w, x, y, z], norm is {np.linalg.norm(q):.6g}")
            attitude = quat_to_rot(q)
        else:
            attitude = euler_to_rot(vector("initial.euler", ini.get("euler", [0.0, 0.0, 0.0]), 3))
    return layout_for(n).to_generalized(pos, attitude, vel, w)


def build(raw: dict, with_controller: bool = True) -> Setup:
    """Compile the vehicle and check everything that depends on it (pass 2).

    ``with_controller=False`` neither imports nor builds a user's or a baseline's controller (``Setup.controller``
    is None): ``mjtrack render`` draws a finished run's frames from a directory it was handed, and takes no step.
    """
    raw = copy.deepcopy(raw)
    veh = vehicles.load(raw["vehicle"], raw.get("vehicle_type"))
    duration = positive("duration", raw["duration"])
    phys = raw.get("physics", {})
    dt = positive("physics.timestep", phys.get("timestep", float(veh.mjmodel.opt.timestep)))
    if dt > duration:
        raise ConfigError("physics.timestep", f"must not exceed duration ({duration} s)")
    if "actuator_limit_scale" in phys:  # the plant's limits (a weaker fan, a smaller rotor): the law never sees them
        if not phys.get("actuator_limits", True):
            raise ConfigError("physics.actuator_limit_scale", "scales the MJCF's ctrlrange, which "
                                                              "physics.actuator_limits = false removes")
        scale = positive("physics.actuator_limit_scale", phys["actuator_limit_scale"])
        if not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
            raise ConfigError("physics.actuator_limit_scale", f"expected a number in [{SCALE_RANGE[0]:g}, "
                                                              f"{SCALE_RANGE[1]:g}], got {scale!r}")
        veh.mjmodel.actuator_ctrlrange[:] *= scale  # the vehicle's own copy of the compiled model
    ctl = raw["controller"]
    if ctl["type"] not in CONTROLLERS:
        raise ConfigError("controller.type", f"expected one of {', '.join(CONTROLLERS)}, got {ctl['type']!r}")
    if "isolation" in ctl and ctl["type"] != "python":
        raise ConfigError("controller.isolation", f'applies to type "python" only, not {ctl["type"]!r}')
    model = _controller_model(veh, dict(ctl.get("model", {})))
    gains = commands = controller = None
    controller_files = []
    if ctl["type"] == "aguiar-hespanha":
        extra = sorted(set(ctl) & {"commands", "target", "params"})
        if extra:
            owner = "the open-loop controller" if extra[0] == "commands" else \
                f"type \"python\" and the baselines ({', '.join(protocol.BUILTIN)})"
            raise ConfigError(f"controller.{extra[0]}", f"applies to {owner} only")
        gains = _gains(ctl, model)
    elif ctl["type"] != "open-loop":  # the controller protocol: a user's class or a shipped baseline
        accepted = ("type", "rate", "target", "params", "model") + (("isolation",) if ctl["type"] == "python" else ())
        extra = sorted(set(ctl) - set(accepted))
        if extra:
            raise ConfigError(f"controller.{extra[0]}", f"does not apply to type {ctl['type']!r} "
                                                        f"(accepted: {', '.join(accepted)})")
        if ctl.get("isolation", "process") not in ISOLATION:
            raise ConfigError("controller.isolation", f"expected one of {', '.join(ISOLATION)}, "
                                                      f"got {ctl['isolation']!r}")
        controller = True  # built last: a user's module is imported only once every other key is valid
    else:
        extra = sorted(set(ctl) & (set(SCHEMA["controller"]) - {"type", "rate", "commands"}))  # open-loop
        if extra:
            raise ConfigError(f"controller.{extra[0]}", "applies to the aguiar-hespanha controller only")
        if "commands" not in ctl:
            raise ConfigError("controller.commands", f"required for open-loop: one value per actuator {veh.model.actuators.names}")
        commands = vector("controller.commands", ctl["commands"], veh.mjmodel.nu)
    reference = references.from_config(raw["reference"], veh.model.dim)
    qpos0, qvel0 = _initial(raw["initial"], veh.model)
    n_steps = _check_sizes(raw, duration, dt, veh)
    # The reference on the step grid (or, for very long runs, a uniform grid of MAX_CHECK_POINTS
    # points over it): its overflow check and delta's rank bound read it.
    grid = np.linspace(0.0, n_steps * dt, min(n_steps + 1, MAX_CHECK_POINTS))
    with np.errstate(all="ignore"):  # an overflowing reference is refused just below, in one line
        table = reference.table(grid)
    references.check_table(table, raw["reference"]["type"])
    law = certificate = None
    noise, delay = disturbance.from_config(raw.get("disturbance", {}), dt, duration)
    if ctl["type"] == "open-loop" and (noise or delay):
        raise ConfigError("disturbance", "does not apply to the open-loop controller (it reads nothing)")
    if gains is not None:
        model.check_delta(gains.delta, float(np.linalg.norm(table[:, 1], axis=1).max()))
        law = AguiarHespanha(model, gains)
        with np.errstate(all="ignore"):
            certificate = certify(gains, model.M, model.J[np.ix_(model.actuated, model.actuated)])
        if not (np.isfinite(law.packed[0]).all() and np.isfinite([certificate.epsilon, certificate.rate]).all()
                and certificate.rate > 0):
            raise ConfigError("controller", f"these gains (k_e = {gains.ke:g}) put the law's constants or its "
                                            "certificate out of double precision's range; choose gains nearer the "
                                            "vehicle's own scale")
        start = layout_for(model.dim).from_generalized(0.0, qpos0, qvel0)
        try:
            law.check_assumption2(reference(0.0), start.p, start.R, start.v, start.w)
        except RankError as exc:
            raise ConfigError("controller.delta", f"at the initial state, {exc}") from None
    added_mass = _added_mass(phys, veh)
    _environment(raw.get("environment", {}), veh)
    out = raw.get("output", {})
    limits = raw.get("limits", {})
    integrator = phys.get("integrator", INTEGRATOR_NAMES[int(veh.mjmodel.opt.integrator)])
    if integrator not in INTEGRATORS:
        raise ConfigError("physics.integrator", f"expected one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    control_every = _every("controller.rate", ctl.get("rate"), dt)
    if control_every > max(n_steps, 1):  # one control step at t = 0 and none after: no closed loop to judge
        raise ConfigError("controller.rate", f"one control period ({control_every * dt:g} s) is longer than the run "
                                             f"(duration {duration:g} s); expected a rate of at least {1.0 / duration:g} Hz")
    log_every = _every("output.log_rate", out.get("log_rate", 50.0), dt)
    max_position_error = positive("limits.max_position_error", limits.get("max_position_error", 100.0))
    input_sha256 = {}
    if controller is not None and not with_controller:
        controller = None
    if controller is not None:
        from ..support.digest import hashes
        from . import provenance

        # what the scenario and its vehicle's files hold now, before a user's controller has run in a child:
        # it may write them (in a temporary directory), and the record must name what this build read
        input_sha256 = hashes(provenance.input_files_of(raw))
        controller, controller_files = protocol.from_config(ctl["type"], ctl, model,
                                                            reference.table(np.zeros(1))[0])
    signals = requirements.signals(model.dim, model.actuators.names, len(model.actuated))
    reqs = requirements.parse_table(raw.get("requirements", {}), signals)
    return Setup(
        raw=raw, name=raw["name"], description=raw.get("description", ""), vehicle=veh, controller_model=model,
        reference=reference, duration=duration, timestep=dt, integrator=integrator,
        actuator_limits=phys.get("actuator_limits", True),
        control_every=control_every, log_every=log_every, qpos0=qpos0, qvel0=qvel0,
        max_position_error=max_position_error,
        gains=gains, commands=commands, law=law, added_mass=added_mass, certificate=certificate,
        noise=noise, delay=delay, controller=controller, controller_files=controller_files, requirements=reqs,
        signals=signals, input_sha256=input_sha256,
    )


#: Largest step count a run may have (about 11 h of wall time at 25k steps/s).
MAX_STEPS = 1_000_000_000
#: Largest in-memory log (log.csv rows x columns x 8 bytes).
MAX_LOG_BYTES = 1 << 30
#: Points of the reference checked before a run, at most.
MAX_CHECK_POINTS = 1_000_001


def _check_sizes(raw: dict, duration: float, dt: float, veh) -> int:
    """The step count; refuses runs whose step count or log cannot fit, naming the keys."""
    n_steps = duration / dt
    if n_steps > MAX_STEPS:
        # Memory is not the limit (the log is sized by output.log_rate): time is, ~25k steps/s.
        hours = n_steps / 25e3 / 3600
        raise ConfigError("duration", f"duration / physics.timestep = {n_steps:.3g} steps, more than the limit of "
                                      f"{MAX_STEPS:.0e} (about {hours:.3g} h of simulation at 25k steps/s; the log "
                                      "needs little memory, it is sized by output.log_rate); shorten duration or "
                                      "lengthen physics.timestep")
    n_steps = int(round(n_steps))
    log_rate = raw.get("output", {}).get("log_rate", 50.0)
    if isinstance(log_rate, (int, float)) and log_rate > 0:
        rows = min(n_steps, duration * log_rate) + 2
        ncols = len(log_columns(veh.model.dim, veh.model.actuators.names, veh.mjmodel.nq, len(veh.model.actuated)))
        need = rows * ncols * 8
        if need > MAX_LOG_BYTES:
            raise ConfigError("output.log_rate", f"{rows:.3g} log rows x {ncols} columns need {need / 2**30:.3g} GiB, "
                                                 f"more than the limit of {MAX_LOG_BYTES / 2**30:g} GiB; lower "
                                                 "output.log_rate or shorten duration")
    return n_steps


def _in_fluid(veh) -> bool:
    """True for a body in MuJoCo's ellipsoid fluid model (the AUV)."""
    return bool((veh.mjmodel.geom_fluid[:, 0] > 0).any())


def _added_mass(phys: dict, veh) -> str | None:
    if hull_hydrodynamics(veh.mjmodel) is not None:  # a surface hull: MuJoCo has no model of its water at all
        mode = phys.get("added_mass", "complete")
        if mode != "complete":
            raise ConfigError("physics.added_mass", f'a surface hull accepts only "complete" (its added mass and '
                                                    f'damping exist only in the completion), got {mode!r}')
        return mode
    if not _in_fluid(veh):
        if "added_mass" in phys:
            raise ConfigError("physics.added_mass", f"applies only to vehicles in a fluid; {veh.name} has none")
        return None
    mode = phys.get("added_mass", "complete")
    if mode not in ("complete", "native"):
        raise ConfigError("physics.added_mass", f'expected "complete" or "native", got {mode!r}')
    return mode


def _environment(env: dict, veh) -> None:
    """An ocean current is MuJoCo's opt.wind: the fluid's velocity, unknown to the controller."""
    if "current" in env:
        if not _in_fluid(veh):
            raise ConfigError("environment.current", f"applies only to vehicles in MuJoCo's fluid model (opt.wind); "
                                                     f"{veh.name} has none")
        veh.mjmodel.opt.wind[:] = vector("environment.current", env["current"], 3)
