"""Shared helpers: paths, scenario building with overrides, and short closed-loop runs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from mjtrack import runner, scenario
from mjtrack.outputs.video import gl_unavailable

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# The probe renders an inline one-geom model in a child process (some backends abort instead of raising).
# CI sets MJTRACK_REQUIRE_GL=1: there a missing GL stack is a failure, never a skip.
if gl_unavailable() is not None and os.environ.get("MJTRACK_REQUIRE_GL") == "1":
    raise RuntimeError(f"MJTRACK_REQUIRE_GL=1 but {gl_unavailable()}")
needs_gl = pytest.mark.skipif(gl_unavailable() is not None, reason=gl_unavailable() or "")


def pytest_sessionstart(session):
    """The whole suite on several workers with a cold cache: fill numba's cache once first.

    Otherwise pytest-xdist's workers start on the same vehicles and each compiles the same law and
    loops side by side, a minute or more apiece. ``mjtrack compile`` compiles every shipped
    (vehicle, controller) pair once, on every core; the tests then load them. Not for a chosen file
    or marker (a developer's run compiles only what it needs), and a failure here is left to the
    tests, which compile again and say what failed.
    """
    import subprocess
    import sys
    import time

    from mjtrack import _jit

    config = session.config
    whole = not config.args or [Path(a).resolve() for a in config.args] == [ROOT / "tests"]
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None) or not whole \
            or config.option.markexpr or config.option.keyword or not _jit.cache_is_cold():
        return
    t0 = time.perf_counter()
    got = subprocess.run([sys.executable, "-m", "mjtrack", "compile", "--quiet"], cwd=ROOT, capture_output=True,
                         text=True)
    tell = config.pluginmanager.get_plugin("terminalreporter")
    line = (f"numba's cache was cold: mjtrack compile filled it in {time.perf_counter() - t0:.0f} s" if got.returncode == 0
            else f"mjtrack compile failed ({got.stderr.strip().splitlines()[-1:]}); the tests compile what they need")
    if tell is not None:
        tell.write_line(line)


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
