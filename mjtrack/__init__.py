"""mjtrack: the Aguiar-Hespanha (ACC 2003) position-tracking law, checked against MuJoCo physics.

Public API::

    from mjtrack import scenario, runner
    setup = scenario.build(scenario.load("scenarios/hovercraft_unicycle.toml"))
    result = runner.run(setup, runner.make_plant(setup, "mujoco"))
"""

from . import _gl  # noqa: F401  (must precede every import of mujoco)
from .control.gains import Gains, synthesize
from .control.law import AguiarHespanha, LawOutput
from .errors import ConfigError, MjtrackError, RankError

__version__ = "0.1.0"
__all__ = ["AguiarHespanha", "ConfigError", "Gains", "LawOutput", "MjtrackError", "RankError", "synthesize"]
