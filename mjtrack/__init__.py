"""mjtrack: the Aguiar-Hespanha (ACC 2003) position-tracking law, checked against MuJoCo physics.

Public API::

    from mjtrack import scenario, runner
    setup = scenario.build(scenario.load("scenarios/hovercraft_unicycle.toml"))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))

The names below load on first use, so ``import mjtrack`` (and the command
line's start-up) stays cheap.
"""

from . import _gl  # noqa: F401  (must precede every import of mujoco)

__version__ = "0.1.0"
__all__ = ["AguiarHespanha", "ConfigError", "Gains", "LawOutput", "MjtrackError", "RankError", "synthesize"]

_LAZY = {"AguiarHespanha": ".control.law", "LawOutput": ".control.law", "Gains": ".control.gains",
         "synthesize": ".control.gains", "ConfigError": ".errors", "MjtrackError": ".errors", "RankError": ".errors"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
