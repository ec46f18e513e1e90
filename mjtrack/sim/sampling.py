"""The pre-run sampling estimate: whether the control period is too long, from the loop's one-step map.

It joins the sampled loop's own map (``mjtrack.sim.onestep``) to the continuous loop's fastest rate
(``mjtrack.verdict.analysis.continuous_estimate``), which it keeps beside it for ``weights_hint``: here, above
both, so that the verdict's analysis never imports the simulator.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, MjtrackError
from ..verdict.analysis import SAMPLING_LIMIT, continuous_estimate


def sampling_estimate(setup) -> dict | None:
    """Whether the control period is too long, from the sampled loop's own one-step map (``mjtrack.sim.onestep``),
    beside the continuous loop's fastest rate (``continuous_estimate``, the heuristic it replaced as the verdict).

    The one-step map is the loop as it runs on MuJoCo: one control period, the hold, the delay and MuJoCo's
    integrator included, linearised along its first periods. It predicts divergence (``diverges``) where the
    hold adds a mode growing faster than ``onestep.EXCESS_LIMIT`` /s over the loop closed at every (finer)
    step; ``suggested_period_s`` is then the longest whole number of physics steps it predicts to hold (None if
    even one does not: the physics step is too long). docs/sampling.md gives its measured error.

    An estimate is advice, never a reason for a run to fail: what cannot be computed (a Jacobian that is not
    finite, a state that leaves double precision) is ``unavailable``, with why, and the run goes on.

    Returns
    -------
    dict or None
        ``continuous_estimate``'s keys (``fastest_rate_per_s``, ``rate_times_period``, ``limit``, ``at_s``, and
        its ``suggested_period_s`` and ``unavailable`` as ``continuous_suggested_period_s`` and
        ``continuous_unavailable``: the continuous loop's, for reference, computed only where the map
        predicts divergence, None and "not computed" elsewhere), and the map's: ``diverges``, ``suggested_period_s``,
        ``spectral_radius``, ``excess_rate_per_s``, ``excess_limit``, ``one_step`` (its points and reference),
        ``unavailable`` (None, or why the map's verdict is None). None for a controller without a law.
    """
    from . import onestep

    if setup.law is None:
        return None
    period = setup.control_every * setup.timestep
    # the continuous loop's keys, filled only where the map predicts divergence (``weights_hint`` reads them
    # then): computed on every run they cost more than the map itself on the quadrotor (docs/sampling.md)
    est = {"fastest_rate_per_s": None, "control_period_s": period, "rate_times_period": None, "limit": SAMPLING_LIMIT,
           "at_s": None, "continuous_unavailable": "not computed: the one-step map predicts no divergence",
           "continuous_suggested_period_s": None, "unavailable": None, "diverges": None, "suggested_period_s": None,
           "spectral_radius": None, "excess_rate_per_s": None, "excess_limit": onestep.EXCESS_LIMIT, "one_step": None}
    why = None
    with np.errstate(all="ignore"):  # an overflow is found as a Jacobian that is not finite
        try:
            here = onestep.spectral_radius(setup)
            suggested = None
            if here.diverges:  # the longest period below the scenario's that the map predicts to hold
                suggested = onestep.largest_period(setup, max_factor=1, known=here)["largest_stable_period_s"]
        except ConfigError as exc:
            why = f"{exc.message} (the state or the law left double precision's range near the start)"
        except (ArithmeticError, ValueError, MjtrackError) as exc:  # LinAlgError is a ValueError
            why = f"the one-step map could not be linearised near the start: {exc}"
    if why is not None:
        est["unavailable"] = why
        return est
    est.update(diverges=here.diverges, suggested_period_s=suggested, spectral_radius=here.spectral_radius,
               excess_rate_per_s=here.excess_rate_per_s,
               one_step={"control_period_s": here.period_s, "reference_radius": here.reference_radius,
                         "at_s": [float(t) for t in here.at_s], "skipped_s": [float(t) for t in here.skipped_s],
                         "diverged_s": here.diverged_s})
    if here.diverges:
        cont = continuous_estimate(setup)
        est.update({k: cont[k] for k in ("fastest_rate_per_s", "rate_times_period", "at_s")},
                   continuous_unavailable=cont["unavailable"], continuous_suggested_period_s=cont["suggested_period_s"])
    return est
