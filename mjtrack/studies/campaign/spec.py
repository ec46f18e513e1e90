"""Campaign files: the TOML schema, the distributions, and their validation.

A campaign is a scenario plus a rule for drawing thousands of variations of it::

    name, description, scenario, samples, seed, timeout_s
    plant   "mujoco" (default), "ode" or "continuous", or a list of them: every run on each
    [set]   keys applied to every sample (as ``--set``)
    [vary]  "section.key" = { uniform | normal | loguniform | choice | uniform_rotation = ... }
    [grid]  "section.key" = [values]: every combination, crossed with every random sample
    [requirements]  name = "STL formula": added to the scenario's own (``mjtrack.verdict.requirements``)

Everything is checked before any output exists: an unknown key or distribution, low > high, a
wrong length, samples <= 0, an unknown scenario, a vary key the scenario does not have. Each
failure is a ConfigError naming the key. A drawn value the scenario then rejects (a negative
mass scale) is not a bad file: that sample's row says ``invalid``.
"""

from __future__ import annotations

import copy
import hashlib
import math
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ... import vehicles
from ...inputs import provenance
from ...inputs import scenario as scenario_mod
from ...control import protocol
from ...control.gains import finite
from ...errors import ConfigError
from ...support.paths import is_file
from ...support.validate import whole
from ...vehicles.mjcf import mjcf_files
from ...support.shipped import scenarios_dir
from ...inputs.tomlfile import loads, read_toml

TOP_KEYS = ("name", "description", "scenario", "samples", "seed", "timeout_s", "plant", "set", "vary", "grid",
            "requirements")
#: Where a campaign's runs may live: the sampled loop on MuJoCo (default) or on the paper's ODE, or the
#: continuous-time loop, the setting of Theorem 1 itself (``mjtrack.sim.runner.PLANTS``).
PLANTS = ("mujoco", "ode", "continuous")
#: The row column and grid key of the plant, when a campaign lists several.
PLANT_KEY = "plant"
DISTRIBUTIONS = ("uniform", "normal", "loguniform", "choice", "uniform_rotation")
#: Vector lengths of list-valued keys that are not in the base scenario (dim: the vehicle's n).
_VECTOR_LENGTHS = {"initial.position": "dim", "initial.velocity": "dim", "controller.delta": "dim",
                   "initial.euler": 3, "initial.quaternion": 4, "environment.current": 3}
ROTATION_KEYS = ("initial.euler", "initial.quaternion")
#: Most runs one campaign may plan (samples x grid points).
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class Distribution:
    """One ``[vary]`` entry: how a key is drawn.

    Attributes
    ----------
    kind : str
        One of ``DISTRIBUTIONS``.
    params : tuple
        uniform/loguniform: (low, high); normal: (mean, std); each a float, or a tuple per component.
        choice: the values. uniform_rotation: ().
    size : int or None
        The key's vector length, None for a scalar key. A scalar distribution on a vector key
        draws a magnitude and a uniformly random direction.
    """

    kind: str
    params: tuple
    size: int | None

    @property
    def per_component(self) -> bool:
        return self.kind in ("uniform", "normal", "loguniform") and isinstance(self.params[0], tuple)


def _pair(key: str, kind: str, value, size: int | None) -> tuple:
    names = {"uniform": "[low, high]", "loguniform": "[low, high]", "normal": "[mean, std]"}[kind]
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(key, f"{kind} takes {names}, got {value!r}")
    a, b = value
    if isinstance(a, list) or isinstance(b, list):
        if size is None:
            raise ConfigError(key, f"is a scalar key: {kind} takes {names} as two numbers, got {value!r}")
        if not (isinstance(a, list) and isinstance(b, list)) or len(a) != size or len(b) != size:
            raise ConfigError(key, f"{kind} per component takes two lists of {size} numbers, got {value!r}")
        a, b = tuple(finite(key, x) for x in a), tuple(finite(key, x) for x in b)
        pairs = list(zip(a, b))
    else:
        a, b = finite(key, a), finite(key, b)
        pairs = [(a, b)]
    for lo, hi in pairs:
        if kind in ("uniform", "loguniform") and lo > hi:
            raise ConfigError(key, f"{kind} low {lo!r} > high {hi!r}")
        if kind == "uniform" and not math.isfinite(hi - lo):
            raise ConfigError(key, f"uniform [{lo!r}, {hi!r}] is too wide to draw from (high - low overflows); "
                                   "accepted: finite bounds whose difference is finite")
        if kind == "loguniform" and lo <= 0:
            raise ConfigError(key, f"loguniform needs 0 < low <= high, got low {lo!r}")
        if kind == "normal" and hi < 0:
            raise ConfigError(key, f"normal std must be >= 0, got {hi!r}")
        if kind == "uniform" and size is not None and not isinstance(value[0], list) and lo < 0:
            raise ConfigError(key, f"uniform on a vector key draws a magnitude in [low, high]: low must be >= 0, "
                                   f"got {lo!r} (give [[lows...], [highs...]] for per-component bounds)")
    return a, b


def parse_distribution(key: str, table, size: int | None) -> Distribution:
    """One ``[vary]`` value as a Distribution, or ConfigError naming ``vary."key"``."""
    where = f'vary."{key}"'
    if not isinstance(table, dict) or len(table) != 1:
        raise ConfigError(where, f"expected a table with one distribution ({', '.join(DISTRIBUTIONS)}), "
                                 f"e.g. {{ uniform = [0.0, 1.0] }}; got {table!r}")
    (kind, value), = table.items()
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.{kind}", f"unknown distribution (accepted: {', '.join(DISTRIBUTIONS)})")
    if kind == "choice":
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{where}.choice", f"expected a non-empty list of values, got {value!r}")
        return Distribution(kind, tuple(value), size)
    if kind == "uniform_rotation":
        if value is not True:
            raise ConfigError(f"{where}.uniform_rotation", f"expected true, got {value!r}")
        if key not in ROTATION_KEYS:  # (a planar vehicle's scenario has no such key: _check_key refuses it)
            raise ConfigError(f"{where}.uniform_rotation", f"applies to {' or '.join(ROTATION_KEYS)} only")
        return Distribution(kind, (), size)
    return Distribution(kind, _pair(f"{where}.{kind}", kind, value, size), size)


@dataclass
class Campaign:
    """A validated campaign file.

    Attributes
    ----------
    base : dict
        The scenario's raw dict with ``[set]`` applied (pass 1 checked, vehicle path resolved).
    vary : dict
        key -> Distribution, in file order.
    grid : dict
        key -> list of values, in file order.
    """

    name: str
    description: str
    path: Path
    scenario: str
    samples: int
    seed: int
    timeout_s: float | None
    base: dict
    vary: dict[str, Distribution]
    grid: dict[str, list]
    set: dict[str, Any] = field(default_factory=dict)
    text: str = ""
    dim: int = 2
    """The vehicle's dimension n (2 planar, 3 spatial)."""
    plant: str = "mujoco"
    """The plant of every run; with several, they are the grid key ``plant`` instead."""
    inputs: dict[str, str] = field(default_factory=dict)
    """What else decides the rows, hashed (``mjtrack.inputs.provenance.inputs``): sources, versions, files."""
    falsify: Any = None
    """A falsification file's ``[falsify]`` table as read (``mjtrack.studies.falsify.spec`` checks it)."""
    files: list[Path] = field(default_factory=list)
    """The input files, for the records' provenance: this file, its scenario's, and the vehicle's MJCF."""
    reference_path: list = field(default_factory=list)
    """p_d at 200 times over the base scenario's duration (before [vary]), for the start map."""

    @property
    def grid_size(self) -> int:
        """How many grid points: the product of the grid's lengths, never the points themselves."""
        return math.prod(len(v) for v in self.grid.values())

    def grid_point(self, g: int) -> tuple:
        """The ``g``-th point of the grid (the first key slowest, as ``itertools.product``)."""
        point = []
        for values in reversed(list(self.grid.values())):
            g, j = divmod(g, len(values))
            point.append(values[j])
        return tuple(reversed(point))

    @property
    def total(self) -> int:
        """Runs planned: samples x grid points."""
        return self.samples * self.grid_size

    @property
    def digest(self) -> str:
        """A hash of everything that decides the rows: resume refuses a directory of another campaign."""
        body = json.dumps({"text": self.text, "base": self.base, "inputs": self.inputs}, sort_keys=True, default=str)
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    @property
    def reads(self) -> dict[str, str]:
        """What a replay reads outside the directory (``provenance.record``'s ``reads``): a search's
        witnesses are whole scenarios, and read ``inputs``; a campaign's ``--sample`` reads its
        campaign.toml's scenario file as well."""
        reads = provenance.replayed(self.inputs)
        if self.falsify is not None or not self.base.get("_path"):
            return reads
        path = Path(self.base["_path"]).resolve()
        return {**reads, f"scenario file {path}": provenance.sha(path)}

    def sizes(self) -> dict[str, int | None]:
        """Each varied (and gridded) key's vector length, None for scalars: the row's columns."""
        out = {k: d.size for k, d in self.vary.items()}
        for k, values in self.grid.items():
            lens = {len(v) for v in values if isinstance(v, list)}
            out[k] = max(lens) if lens else None
        return out


def _flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """``[set]`` as dotted leaf keys: ``[set.controller.synthesis]`` and ``"controller.ke" = ...`` alike."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, f"{path}."))
        else:
            out[path] = v
    return out


def _changed(path: Path, raw: dict, overrides: Sequence[str], samples: int | None,
             search: dict | None = None, table: str = "falsify") -> tuple[dict, str]:
    """The file's table with the command line's ``--set`` and ``--samples`` (or a falsification's
    ``--budget`` and ``--trials``, ``search``) applied, and its TOML text."""
    import tomli_w

    if samples is not None:
        raw["samples"] = whole("--samples", samples, 1, what="a whole number of samples > 0")
    given_search = []
    for key, value in (search or {}).items():
        if value is None:
            continue
        if not isinstance(raw.get(table), dict):
            raise ConfigError(table, f"expected a table [{table}]")
        raw[table][key] = whole(f"--{key}", value, 1)
        given_search += [f"--{key}", str(value)]
    if overrides:
        if "set" in raw and not isinstance(raw["set"], dict):
            raise ConfigError("set", "expected a table [set]")
        flat = _flatten(raw.get("set", {}))
        for assignment in overrides:
            key, value = scenario_mod.parse_assignment(assignment)
            flat[key] = value
        raw["set"] = flat
    given = [*(["--samples", str(samples)] if samples is not None else []), *given_search,
             *(a for o in overrides for a in ("--set", o))]
    header = f"# {path.name} with these from the command line: {json.dumps(given)}\n"
    return raw, header + tomli_w.dumps(raw)


def _scenario_path(name: str, base_dir: Path) -> Path:
    p = Path(name)
    if p.suffix == ".toml":
        p = p if p.is_absolute() else base_dir / p
        if not is_file("scenario", p):
            raise ConfigError("scenario", f"no such scenario file: {p}")
        return p
    shipped = scenarios_dir() / f"{name}.toml"
    if not is_file("scenario", shipped):
        names = ", ".join(sorted(q.stem for q in scenarios_dir().glob("*.toml")))
        raise ConfigError("scenario", f"unknown scenario {name!r} (shipped: {names}; or a .toml path relative to "
                                      "the campaign file)")
    return shipped


#: A campaign file's keys that may name a file (relative to the campaign file), with the suffix that makes
#: a value a path: its scenario, and each of the scenario's own path keys in [set], [grid] and [vary] (a choice).
PATH_KEYS = {"scenario": ".toml", **{f"{table}.{k}": suffix for table in ("set", "grid", "vary")
                                     for k, suffix in scenario_mod.PATH_KEYS.items()}}


def portable_text(camp) -> str:
    """The campaign's text as its output directory keeps it, with every relative path (``PATH_KEYS``) made
    absolute: the copy lives elsewhere than the file, and the report's ``--sample`` command reads the copy.
    A text with no relative path is kept as it is, comments and all; else it is written anew by tomli_w
    after the text's leading comment lines (the command line's ``--set``, said by ``_changed``)."""
    import tomli_w

    raw = loads(camp.text, "campaign", str(camp.path))
    moved = scenario_mod.absolute_paths(raw, PATH_KEYS, Path(camp.path).resolve().parent)
    if moved is raw:
        return camp.text
    lines = camp.text.splitlines(keepends=True)
    head = "".join(next((lines[:j] for j, t in enumerate(lines) if not t.startswith("#")), lines))
    return (f"{head}# {Path(camp.path).name} with its relative paths made absolute, as this copy reads them\n"
            + tomli_w.dumps(moved))


def vector_size(base: dict, key: str, dim: int, nw: int) -> int | None:
    """The vector length of ``key`` for this scenario, None for a scalar key."""
    value = scenario_mod.get_path(base, key)
    if isinstance(value, list) and all(not isinstance(x, (list, dict)) for x in value):
        return len(value)
    if key == "initial.angular_velocity":
        return None if nw == 1 else nw
    n = _VECTOR_LENGTHS.get(key)
    return dim if n == "dim" else n


def _check_key(table: str, base: dict, key: str, setup=None) -> None:
    where = f'{table}."{key}"'
    if table in ("vary", "grid") and key.split(".")[0] == "requirements":
        # its column would be the requirement's robustness column (requirements.NAME): the draw was lost, and
        # --resume dropped every row (pass 15)
        raise ConfigError(where, "a requirement is not varied or gridded: give each formula its own name in "
                                 "[requirements], and each is judged on every run")
    try:
        scenario_mod.check_key(base, key, None if setup is None else setup.controller_model)
    except ConfigError as exc:
        raise ConfigError(where, exc.message) from None
    if setup is None:
        return
    # keys the schema has but this vehicle does not: every draw would be invalid, so the file is
    dim = setup.controller_model.dim
    if dim == 2 and key in ROTATION_KEYS:
        raise ConfigError(where, "a planar vehicle's attitude is initial.yaw")
    if dim == 3 and key == "initial.yaw":
        raise ConfigError(where, "a spatial vehicle's attitude is initial.euler or initial.quaternion")
    if key.startswith("environment.") and setup.added_mass is None:
        raise ConfigError(where, f"applies only to vehicles in a fluid; {setup.vehicle.name} has none")


def _check_controller_choice(base: dict, vary: dict[str, Distribution], grid: dict[str, list]) -> None:
    """A varied or gridded ``controller.type`` names the scenario's own controller or shipped baselines
    (``protocol.switched``, as ``mjtrack compare``), each of which must serve this vehicle; and no
    other controller key may vary with it, but the shared ones (rate, model mismatch)."""
    if "controller.type" in vary:
        where, dist = 'vary."controller.type"', vary["controller.type"]
        if dist.kind != "choice":
            raise ConfigError(f"{where}.{dist.kind}", "controller.type takes choice = [names...]")
        names = list(dist.params)
    elif "controller.type" in grid:
        where, names = 'grid."controller.type"', grid["controller.type"]
    else:
        return
    if len(set(map(repr, names))) != len(names):
        raise ConfigError(where, f"expected distinct controller names, got {names!r}")
    for name in names:
        if not isinstance(name, str):
            raise ConfigError(where, f"expected controller names (strings), got {name!r}")
        try:
            scen = copy.deepcopy(base)
            scen["controller"] = protocol.switched(scen["controller"], name)
            if name != base["controller"]["type"]:
                scenario_mod.build(scen)  # the baseline must serve this vehicle (its check(model))
        except ConfigError as exc:
            raise ConfigError(where, f"{name}: {exc}" if exc.key != "controller.type" else exc.message) from None
    for key in (*vary, *grid):
        parts = key.split(".")
        if parts[0] == "controller" and parts[1] not in ("type", *protocol.SHARED_KEYS):
            table = "vary" if key in vary else "grid"
            raise ConfigError(f'{table}."{key}"', "applies to the scenario's own controller only; with controller.type "
                                                  "varied, vary only controller.rate and controller.model.* with it")


def _plants(value) -> str | list[str]:
    """``plant``: one of PLANTS, or a non-empty list of distinct ones."""
    names = value if isinstance(value, list) else [value]
    if not names or len(set(map(repr, names))) != len(names) or any(p not in PLANTS for p in names):
        raise ConfigError("plant", f"expected one of {', '.join(PLANTS)}, or a list of distinct ones; got {value!r}")
    return value


def load(path: str | Path, falsify: bool = False, overrides: Sequence[str] = (), samples: int | None = None,
         search: dict | None = None, search_table: str = "falsify") -> Campaign:
    """Read and check a campaign file in full (the scenario is compiled once to check the keys).

    With ``falsify``, the file is a search's: a falsification's (``mjtrack.studies.falsify``) or, with ``search_table =
    "margins"``, a margins search's (``mjtrack.studies.margins``). It has that table (kept as ``Campaign.falsify``
    for its package to check) and no ``samples`` (its budget decides).
    ``overrides`` (``key.path=value``, as ``--set``) join its ``[set]``, over the file's own values, and
    ``samples`` replaces its ``samples`` (``search``, a falsification's ``{"budget": N, "trials": N}``,
    its ``[falsify]`` values; None leaves one as the file has it); with any, the campaign's text (its
    identity, and the ``campaign.toml`` written beside its results) is the file as changed, so it
    reruns as it ran.

    Raises
    ------
    ConfigError
        Naming the offending key, for every malformed file listed in the module docstring.
    """
    path = Path(path)
    if not is_file("campaign", path):
        raise ConfigError("campaign", f"no such file: {path}")
    raw, text = read_toml(path, "campaign")
    if overrides or samples is not None or any(v is not None for v in (search or {}).values()):
        raw, text = _changed(path, raw, overrides, samples, search, search_table)
    table = search_table
    accepted = (*TOP_KEYS, table) if falsify else TOP_KEYS
    kind = {"falsify": "falsification", "margins": "margins"}[table] if falsify else "campaign"
    for other, command in (("falsify", "mjtrack falsify"), ("margins", "mjtrack margins")):
        if other in raw and (not falsify or other != table):
            raise ConfigError(other, f"this is a {other if other == 'margins' else 'falsification'} file: run it "
                                     f"with {command}")
    if falsify and "samples" in raw:
        decide = "budget and trials decide" if table == "falsify" else "directions and budget decide"
        raise ConfigError("samples", f"does not apply to a {kind} search: [{table}]'s {decide} how many runs it "
                                     "makes")
    unknown = [k for k in raw if k not in accepted]
    if unknown:
        raise ConfigError(unknown[0], f"unknown {kind} key (accepted: {', '.join(accepted)})")
    if falsify:
        if table not in raw:
            what = ("objective, budget, trials and optimizer" if table == "falsify" else
                    "objective, tolerance and [margins.directions]")
            raise ConfigError(table, f"is required in a {kind} file: a table [{table}] with {what}")
        raw["samples"] = 1  # replaced by the search's own count once its table is checked
    for k in ("name", "scenario", "samples"):
        if k not in raw:
            raise ConfigError(k, "is required in a campaign file")
    for k in ("name", "description", "scenario"):
        if k in raw and not isinstance(raw[k], str):
            raise ConfigError(k, f"expected a string, got {raw[k]!r}")
    samples = whole("samples", raw["samples"], 1, MAX_RUNS, "a whole number of samples > 0")
    seed = whole("seed", raw.get("seed", 0), 0)
    timeout = raw.get("timeout_s")
    if timeout is not None:
        timeout = finite("timeout_s", timeout)
        if timeout <= 0:
            raise ConfigError("timeout_s", f"expected a positive number of seconds, got {timeout!r}")
    for k in ("set", "vary", "grid", "requirements"):
        if k in raw and not isinstance(raw[k], dict):
            raise ConfigError(k, f"expected a table [{k}]")

    sc_path = _scenario_path(raw["scenario"], path.resolve().parent)
    base = scenario_mod.load(sc_path)
    settings = _flatten(raw.get("set", {}))
    for key, value in settings.items():
        _check_key("set", base, key)
        scenario_mod.set_path(base, key, copy.deepcopy(value))
    for name, formula in raw.get("requirements", {}).items():
        if name in base.get("requirements", {}):
            raise ConfigError(f"requirements.{name}", f"is also a requirement of {sc_path.name}: give it another name")
        base.setdefault("requirements", {})[name] = formula
    # a path in [set] (and [grid], below) is relative to the campaign file, as its scenario's is to its own
    base = scenario_mod.absolute_paths(base, scenario_mod.PATH_KEYS, path.resolve().parent)
    try:
        scenario_mod.check(base)
        setup = scenario_mod.build(base)  # the base scenario itself must be valid
    except ConfigError as exc:
        if exc.key.startswith("requirements.") and exc.key.split(".", 1)[1] in raw.get("requirements", {}):
            raise  # the campaign file's own formula: its key says where
        raise ConfigError("scenario" if not settings else "set", f"{sc_path.name} with [set] applied: {exc}"
                          if settings else f"{sc_path.name}: {exc}") from None
    model = setup.controller_model
    dim, nw = model.dim, model.nw

    vary: dict[str, Distribution] = {}
    drawn = scenario_mod.absolute_paths(raw.get("vary", {}), scenario_mod.PATH_KEYS, path.resolve().parent)
    for key, table in drawn.items():
        _check_key("vary", base, key, setup)
        if key in settings:
            raise ConfigError(f'vary."{key}"', "is also in [set]: a key is either set or varied")
        vary[key] = parse_distribution(key, table, vector_size(base, key, dim, nw))
    if sum(k in vary for k in ROTATION_KEYS) > 1 or ("initial.yaw" in vary and dim == 3):
        raise ConfigError('vary."initial.quaternion"', "vary one attitude key: initial.euler or initial.quaternion")
    grid: dict[str, list] = {}
    for key, values in raw.get("grid", {}).items():
        _check_key("grid", base, key, setup)
        if key in vary or key in settings:
            raise ConfigError(f'grid."{key}"', "is also in [vary] or [set]: a key is set, varied or gridded")
        if not isinstance(values, list) or not values:
            raise ConfigError(f'grid."{key}"', f"expected a non-empty list of values, got {values!r}")
        grid[key] = values
    grid = scenario_mod.absolute_paths(grid, scenario_mod.PATH_KEYS, path.resolve().parent)
    plant = _plants(raw.get("plant", "mujoco"))
    if isinstance(plant, list):
        grid = {PLANT_KEY: plant, **grid}
        plant = plant[0]
    camp = Campaign(name=raw["name"], description=raw.get("description", ""), path=path, scenario=raw["scenario"],
                    samples=samples, seed=seed, timeout_s=timeout, base=base, vary=vary, grid=grid, set=settings,
                    text=text, dim=dim, plant=plant,
                    falsify=raw.get(search_table) if falsify else None,
                    reference_path=setup.reference.table(np.linspace(0.0, setup.duration, 200))[:, 0].tolist())
    if camp.total > MAX_RUNS:  # the product of the lengths, before any value is looked at
        raise ConfigError("samples", f"samples x grid points = {camp.total} runs, more than the limit of {MAX_RUNS}")
    _check_listed_values(base, grid, vary)
    _check_controller_choice(base, vary, grid)
    # every vehicle and controller a row can run, not the base's alone: an edited MJCF of a [vary] choice, or
    # the module of a gridded controller.target, changes its rows (pass 20: resume mixed two modules' rows)
    def listed(key):
        return [*grid.get(key, ()), *(vary[key].params if key in vary and vary[key].kind == "choice" else ())]

    others = [vehicles.resolve(v) for v in listed("vehicle")]
    targets = [t for t in dict.fromkeys(listed("controller.target")) if isinstance(t, str)]
    camp.inputs.update(provenance.inputs(setup, others, targets))
    camp.files.extend(dict.fromkeys([Path(path).resolve(), *provenance.input_files(setup),
                                     *(f for v in others for f in mjcf_files(v))]))
    return camp


def _check_listed_values(base: dict, grid: dict[str, list], vary: dict[str, Distribution]) -> None:
    """Every grid value, and every value a ``choice`` draws from, has the scenario's type for its key (pass 1 of
    the scenario, one value at a time): a bad value is the file's error, not a column of ``invalid`` rows, nor
    (a TOML date in a choice, pass 14) a traceback after the directory was made."""
    from .sample import draw_value

    listed = {f'grid."{key}"': (key, values) for key, values in grid.items()}
    listed.update({f'vary."{key}".choice': (key, list(d.params)) for key, d in vary.items() if d.kind == "choice"})
    # a numeric distribution's draws are numbers: one of them, type-checked, tells a key that takes text or a
    # boolean (physics.integrator = { uniform = [0, 1] } made every row invalid, pass 15)
    rng = np.random.default_rng(0)
    listed.update({f'vary."{key}".{d.kind}': (key, [draw_value(d, rng)]) for key, d in vary.items()
                   if d.kind not in ("choice", "uniform_rotation")})
    for where, (key, values) in listed.items():
        if key in (PLANT_KEY, "controller.type"):
            continue  # checked by _plants and _check_controller_choice
        for j, value in enumerate(values):
            scen = copy.deepcopy(base)
            scenario_mod.set_path(scen, key, copy.deepcopy(value))
            try:
                scenario_mod.check(scen)
                if key in scenario_mod.PATH_KEYS:  # a file that is not there, or no path, is the file's error too
                    vehicles.resolve(value)
            except ConfigError as exc:
                raise ConfigError(f"{where}[{j}]", exc.message) from None
