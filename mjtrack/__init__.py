"""mjtrack: the Aguiar-Hespanha (ACC 2003) position-tracking law, checked against MuJoCo physics.

Public API (``mjtrack.api``)::

    import mjtrack
    result = mjtrack.run("scenarios/hovercraft_unicycle.toml", set={"controller.ke": 0.8}, plant="mujoco")
    result.summary        # the dict written as summary.json
    result.log            # a pandas DataFrame if pandas is installed, else a numpy record array
    result.save("runs/x") # the same directory the command line writes

``mjtrack.load_scenario`` and ``mjtrack.Scenario`` load and build scenarios in code; a
scenario that does not validate raises ``mjtrack.ConfigError`` naming the key.

The names below load on first use, so ``import mjtrack`` (and the command
line's start-up) stays cheap.
"""

from .support import _gl  # noqa: F401  (must precede every import of mujoco)

__version__ = "0.1.0"
__all__ = ["AguiarHespanha", "ConfigError", "Gains", "LawOutput", "MjtrackError", "RankError", "RunResult", "Scenario",
           "load_scenario", "run", "synthesize"]

_LAZY = {"AguiarHespanha": ".control.law", "LawOutput": ".control.law", "Gains": ".control.gains",
         "synthesize": ".control.gains", "ConfigError": ".errors", "MjtrackError": ".errors", "RankError": ".errors",
         "run": ".api", "load_scenario": ".api", "Scenario": ".api", "RunResult": ".api"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
