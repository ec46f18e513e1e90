"""Shared helpers: paths, scenario building with overrides, and short closed-loop runs."""

from __future__ import annotations

import os
from pathlib import Path

# numba's heap-allocation counters, for the tests that count them (tests/test_law_identities.py): read when
# numba's runtime starts, so before anything imports numba. They are counters in its runtime, not in the
# compiled code, so the cache is the same with them on.
os.environ.setdefault("NUMBA_NRT_STATS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mjtrack.sim import runner
from mjtrack.inputs import scenario  # noqa: E402
from mjtrack.outputs.video import gl_unavailable

from hypothesis import settings  # noqa: E402

# Every property test draws the same examples on every run, so a CI run is reproduced by the next (a random
# draw once found a name no scenario can hold, and failed one run in many). HYPOTHESIS_PROFILE=explore draws
# afresh, with the example database, to look for new failures.
settings.register_profile("mjtrack", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "mjtrack"))

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# The probe renders an inline one-geom model in a child process (some backends abort instead of raising).
# CI sets MJTRACK_REQUIRE_GL=1: there a missing GL stack is a failure, never a skip.
if gl_unavailable() is not None and os.environ.get("MJTRACK_REQUIRE_GL") == "1":
    raise RuntimeError(f"MJTRACK_REQUIRE_GL=1 but {gl_unavailable()}")
needs_gl = pytest.mark.skipif(gl_unavailable() is not None, reason=gl_unavailable() or "")


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``mjtrack ARGS`` run in this process."""
    from mjtrack.cli import main

    code = main(args)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def build(name: str, *overrides: str) -> scenario.Setup:
    """A validated setup for a shipped scenario, with ``key=value`` overrides."""
    return scenario.build(scenario.load(SCENARIOS / f"{name}.toml", list(overrides)))


def simulate(name: str, *overrides: str, plant: str = "mujoco") -> runner.Result:
    setup = build(name, *overrides)
    return runner.run(setup, runner.make_plant(setup, plant))


def summary_of(name: str, result: runner.Result, plant: str = "mujoco") -> dict:
    """The summary.json that ``mjtrack run`` writes for ``result``, a full-length run of the shipped ``name``."""
    from mjtrack.outputs.summary import summarize

    setup = build(name)
    return summarize(result, setup.name, setup.vehicle.name, plant, setup.duration, setup.requirements,
                     setup.signals)


def on_each_plant(tmp_path, text: str, plants=("mujoco", "ode")) -> list[runner.Result]:
    """The scenario ``text`` (a whole TOML file) run once on each of ``plants``."""
    f = tmp_path / "scenario.toml"
    f.write_text(text)
    out = []
    for plant in plants:
        setup = scenario.build(scenario.load(f))
        out.append(runner.run(setup, runner.make_plant(setup, plant)))
    return out


def position_error(result: runner.Result) -> np.ndarray:
    return result.position_error()


@pytest.fixture(scope="session")
def paper_case() -> runner.Result:
    """The paper's Example 1 for its full 150 s on MuJoCo (shared by the regression tests)."""
    return simulate("hovercraft_unicycle")


class StubLog:
    """A Result stand-in: the columns a requirement reads, err from e_x and e_y."""

    def __init__(self, t, **cols):
        self.columns = ["t", *cols]
        self.log = np.column_stack([t, *cols.values()])

    def column(self, name):
        return self.log[:, self.columns.index(name)]

    def position_error(self):
        return np.hypot(self.column("e_x"), self.column("e_y"))


def rehash(d: Path, name: str) -> None:
    """The run's manifest vouching for ``name`` as it is now: what a user who edits a file of a directory and
    hands it on can do. A test that damages a file so that a reader refuses it rehashes it, or ``plot`` and
    ``render`` refuse it first as edited (``files.check_sources``)."""
    import hashlib
    import json

    from mjtrack.outputs import files

    mark = json.loads((d / files.RUN_MARK).read_text())
    mark["files"][name] = hashlib.sha256((d / name).read_bytes()).hexdigest()
    (d / files.RUN_MARK).write_text(json.dumps(mark))
