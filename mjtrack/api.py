"""The Python API: scenarios loaded or built in code, run, and saved as ``mjtrack run`` saves them.

::

    import mjtrack
    result = mjtrack.run("scenarios/hovercraft_unicycle.toml", set={"controller.ke": 0.8}, plant="mujoco")
    result.summary        # the dict written as summary.json
    result.log            # the log as a pandas DataFrame if pandas is installed, else a numpy record array
    result.save("runs/x") # the same directory the command line writes

A scenario that does not validate raises ``mjtrack.ConfigError`` naming the key, with the
message the command line prints.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from .inputs import scenario as _scenario
from .errors import ConfigError
from .support.validate import plain, shown


class Scenario:
    """A scenario as its TOML file holds it, checked for keys and types.

    Parameters
    ----------
    table : mapping
        The scenario's tables (``{"name": ..., "vehicle": ..., "reference": {...}, ...}``), as
        ``tomllib`` would read them from a file; it is copied.
    set : mapping, optional
        Overrides by dotted key (``{"controller.ke": 0.8}``), as ``--set`` gives them.

    Raises
    ------
    ConfigError
        On an unknown key or a value of the wrong type; ``setup`` checks the rest.
    """

    def __init__(self, table: Mapping, set: Mapping | None = None):
        if not isinstance(table, Mapping):
            raise ConfigError("scenario", f"expected a table of the scenario's sections, got {type(table).__name__}")
        # numpy's scalars as Python's (np.int64 is no int, np.float32 no float) and every key a string, as a
        # TOML file gives them: the checks and scenario.toml then see what a file would hold
        if set is not None and not isinstance(set, Mapping):  # every door checks it: from_file too
            raise ConfigError("set", f"expected a mapping of dotted keys to values, e.g. {{'controller.ke': 0.8}}; "
                                     f"got {type(set).__name__} {shown(set)}")
        raw = plain(dict(table), "")
        for key, value in (set or {}).items():
            if not isinstance(key, str):
                raise ConfigError("set", f"expected dotted keys as strings, e.g. 'controller.ke'; got "
                                         f"{type(key).__name__} {key!r}")
            _scenario.set_path(raw, key, plain(value, key))
        # a relative vehicle path is the caller's working directory's, as --set takes it: made absolute here, so
        # the scenario.toml a save writes reads back from its own directory (pass 13: the rerun failed)
        raw = _scenario.absolute_paths(raw, _scenario.PATH_KEYS, Path.cwd())
        _scenario.check(raw)
        self.raw = raw

    @classmethod
    def from_file(cls, path: str | Path, set: Mapping | None = None) -> "Scenario":
        """A scenario file (or the name of a shipped one, as ``mjtrack list`` shows), with overrides.

        Raises
        ------
        ConfigError
            Naming ``scenario`` or ``set`` when either is of the wrong type, or the key a file gets wrong.
        """
        from .support.shipped import find

        _check_set(set)
        if not isinstance(path, (str, Path)):  # the one entrance for a file: load_scenario, run and as_scenario
            raise ConfigError("scenario", f"expected a Scenario, a scenario file or a shipped scenario's name; got "
                                          f"{type(path).__name__} {path!r}")
        raw = _scenario.load(find(path))
        return cls(raw, set)

    @property
    def name(self) -> str:
        return self.raw.get("name", "")

    def setup(self):
        """The scenario validated against its vehicle (``mjtrack.inputs.scenario.Setup``)."""
        return _scenario.build(copy.deepcopy(self.raw))

    def to_toml(self) -> str:
        """The scenario as TOML text that ``mjtrack run`` reads back to the same values."""
        return _scenario.dumps(self.raw)

    def __repr__(self) -> str:
        return f"Scenario({self.name!r})"


def load_scenario(path: str | Path, set: Mapping | None = None) -> Scenario:
    """``Scenario.from_file``: a scenario file or a shipped scenario's name, with ``--set``-style overrides."""
    return Scenario.from_file(path, set)


def as_scenario(scenario: Scenario | str | Path, set: Mapping | None = None) -> Scenario:
    """A ``Scenario`` from a Scenario, a scenario file or a shipped scenario's name, with ``set`` applied on top.

    Raises
    ------
    ConfigError
        Naming ``scenario`` or ``set`` when either is of the wrong type.
    """
    if not isinstance(scenario, Scenario):
        return Scenario.from_file(scenario, set)
    _check_set(set)
    return Scenario(scenario.raw, set) if set else scenario


def _check_set(set) -> None:
    if set is not None and not isinstance(set, Mapping):
        raise ConfigError("set", f"expected a mapping of dotted keys to values, e.g. {{'controller.ke': 0.8}}; "
                                 f"got {type(set).__name__} {set!r}")


class RunResult:
    """One finished run: what ``mjtrack run`` prints and writes, held in memory.

    Attributes
    ----------
    summary : dict
        The record written as summary.json (status, errors, inputs, Theorem 1's verdict).
    result : mjtrack.sim.runner.Result
        The runner's own result (``columns``, ``log`` as a 2-D array, ``frames``).
    scenario : Scenario
    """

    def __init__(self, scenario: Scenario, setup, result, summary: dict):
        self.scenario, self.setup, self.result, self.summary = scenario, setup, result, summary

    @property
    def status(self) -> str:
        return self.summary["status"]

    @property
    def log(self):
        """The log: a pandas DataFrame if pandas is installed, else a numpy record array (one field per column)."""
        try:
            import pandas
        except ImportError:
            return np.rec.fromarrays(self.result.log.T, names=self.result.columns)
        return pandas.DataFrame(self.result.log, columns=self.result.columns)

    def save(self, directory: str | Path, force: bool = False, figures: bool = True) -> Path:
        """Write the run directory ``mjtrack run --out DIRECTORY`` writes (log.csv, summary.json, scenario.toml,
        figures), published atomically; ``force`` replaces a run directory mjtrack wrote."""
        from .outputs import rundir
        from .outputs.save import save_run

        path = os.fspath(directory) if isinstance(directory, (str, os.PathLike)) else None
        if not isinstance(path, str):  # str(None) is "None": a directory nobody asked for
            raise ConfigError("directory", f"expected a directory path (str or os.PathLike), got "
                                           f"{type(directory if path is None else path).__name__}")
        from .support.text import utf8

        utf8("directory", path)
        for key, value in (("force", force), ("figures", figures)):
            if not isinstance(value, bool):
                raise ConfigError(key, f"expected True or False, got {type(value).__name__}")
        out = rundir.check_dir_target("directory", path, force)
        rundir.clean_stale(out)
        save_run(out, self.result, self.summary, self.scenario.to_toml(), self.setup.name, force, figures=figures)
        return out

    def __repr__(self) -> str:
        return (f"RunResult({self.scenario.name!r}, status={self.status!r}, "
                f"final_position_error_m={self.summary['final_position_error_m']:.4g})")


def simulate(setup, plant: str = "mujoco", progress: Callable[[int, int], None] | None = None,
             frame_every: int | None = None, sampling: dict | None = None, engine=None):
    """(result, summary) of a validated setup on the plant of kind ``plant`` (``engine``: one already
    made, ``runner.make_plant``): the one path the command line and ``run`` share."""
    from .outputs.summary import summarize
    from .sim.runner import make_plant, run as run_loop

    from .inputs import provenance
    from .sim.diagnose import divergence_cause

    engine = engine if engine is not None else make_plant(setup, plant)
    # The inputs are hashed before the run: a user's controller may write its own files (a scenario in a
    # temporary directory), and the record must name what ran.
    record = provenance.record(provenance.input_files(setup), setup.input_sha256, provenance.inputs(setup))
    result = run_loop(setup, engine, progress=progress, frame_every=frame_every)
    summary = summarize(result, setup.name, setup.vehicle.name, plant, setup.duration,
                        setup.requirements, setup.signals)
    if sampling is not None:
        summary["sampling_estimate"] = sampling
    rerun = divergence_cause(setup, result, plant)  # None unless the law's sampled run diverged
    if rerun is not None:  # the experiment's verdict, which replaces the log's guess at the cause
        result.outcome = result.outcome.with_rerun(rerun)
        result.message = result.outcome.sentence()
        summary["divergence_cause"] = rerun.record()
        summary["outcome"] = result.outcome.record()
        summary["message"] = result.message
    summary["provenance"] = record
    return result, summary


def run(scenario: Scenario | str | Path, set: Mapping | None = None, plant: str = "mujoco",
        progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Simulate a scenario in closed loop, as ``mjtrack run`` does, and return its results.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A ``Scenario``, a scenario file, or a shipped scenario's name.
    set : mapping, optional
        Overrides by dotted key, applied on top (``{"controller.ke": 0.8, "duration": 20}``).
    plant : {"mujoco", "ode", "continuous"}
    progress : callable, optional
        ``progress(steps_done, steps_total)``, called every few thousand steps.

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigError
        For a scenario, an override or a plant that does not validate.
    """
    from .sim.sampling import sampling_estimate
    from .sim.runner import PLANTS

    if plant not in PLANTS:
        raise ConfigError("plant", f"expected one of {', '.join(PLANTS)}, got {plant!r}")
    if progress is not None and not callable(progress):  # else a TypeError thousands of steps into the run
        raise ConfigError("progress", f"expected None or a callable progress(steps_done, steps_total), got "
                                      f"{type(progress).__name__}")
    scenario = as_scenario(scenario, set)
    setup = scenario.setup()
    sampling = None if plant == "continuous" else sampling_estimate(setup)
    result, summary = simulate(setup, plant, progress=progress, sampling=sampling)
    return RunResult(scenario, setup, result, summary)
