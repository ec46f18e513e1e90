"""STL requirements on tiny logs whose robustness is computed by hand: each test holds a rule of mjtrack.requirements
that the wider tests (test_falsify.py, test_hostile_inputs.py, test_verdict_oracle.py) leave free.

Each was written against a mutant of the module that those tests let survive (docs/mutation.md, ``requirements``)."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import requirements
from mjtrack.errors import ConfigError

from conftest import StubLog

KNOWN = requirements.signals(2, ("a", "b"), 1)


def _log(t, e_x, **cols):
    return StubLog(t, e_x=np.asarray(e_x, dtype=float), e_y=0 * t, **cols)


def test_an_endless_window_is_refused_naming_where_it_starts():
    # always[1.5:1e400]: the end overflows a float, the start must still read as 1.5 s (in ns and back)
    for formula in ("always[1.5:1e400] (err <= 1)", "always[1500ms:1e400s] (err <= 1)"):
        with pytest.raises(ConfigError, match=r"^requirements\.r: the window \[1\.5:inf\] of always is not a span"):
            requirements.parse_table({"r": formula}, KNOWN)


def test_a_formula_undefined_on_every_trial_value_but_a_negative_one_is_left_to_the_data():
    # 1 / ((x - 1)(x - 0.25)(x - 3) x) divides by zero at 1, 0.25, 3 and 0; at -2 it is 1 / 67.5. A formula some value
    # makes finite is not refused before the run, and on a log of e[0] = -2 its robustness is 1 - 1 / 67.5
    reqs = requirements.parse_table({"r": "always (1 / ((e[0] - 1) * (e[0] - 0.25) * (e[0] - 3) * e[0]) <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 3)
    assert_allclose(requirements.evaluate(reqs, _log(t, np.full(3, -2.0)), None, KNOWN)["r"], 1 - 1 / 67.5,
                    rtol=1e-14)


def test_a_timed_until_reads_its_window_and_is_the_hand_computed_robustness():
    # (err <= 2) until[0:0.5] (err <= 1) at t = 0, on err = 1.5 - 2t: the best t' in [0, 0.5] is 0.5, where
    # err <= 1 has robustness 0.5 and err <= 2 held on [0, 0.5] with robustness 2 - 1.5 = 0.5 at worst
    reqs = requirements.parse_table({"r": "(err <= 2) until[0:0.5] (err <= 1)"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    assert requirements.reach(reqs["r"].spec(), 1.0) == (0.0, 0.5)
    why = {}
    assert_allclose(requirements.evaluate(reqs, _log(t, 1.5 - 2 * t), None, KNOWN, why)["r"], 0.5, rtol=1e-12)
    assert why == {}
    short = t[:3]  # 0.2 s of data: the window reaches past it
    assert requirements.evaluate(reqs, _log(short, 1.5 - 2 * short), None, KNOWN, why)["r"] is None
    assert why == {"r": "reads [0, 0.5] s, the log spans [0, 0.2] s"}


def test_a_timed_since_under_a_shift_reads_its_past_window_and_is_the_hand_computed_robustness():
    # at t = 1, (err <= 2) since[0:0.5] (err <= 1) on err = 1.5 - t: the best t' in [0.5, 1] is 1, where err <= 1 has
    # robustness 0.5 and err <= 2 holds on [1, 1] by 1.5. It reads [0.5, 1], inside a 1 s log
    reqs = requirements.parse_table({"r": "eventually[1:1] ((err <= 2) since[0:0.5] (err <= 1))"}, KNOWN)
    t = np.linspace(0.0, 1.0, 11)
    assert requirements.reach(reqs["r"].spec(), 1.0) == (0.0, 1.0)
    why = {}
    assert_allclose(requirements.evaluate(reqs, _log(t, 1.5 - t), None, KNOWN, why)["r"], 0.5, rtol=1e-12)
    assert why == {}


def test_a_requirement_is_frozen_a_campaign_shares_it_across_its_runs():
    # parse_table runs once for a campaign, and each run evaluates the same Requirement: none may change it
    req = requirements.parse_table({"r": "always (err <= 1)"}, KNOWN)["r"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        req.text = "always (s_err <= 2)"
    assert {req: 1}[requirements.parse_table({"r": "always (err <= 1)"}, KNOWN)["r"]] == 1  # equal, so one key
