"""The sampled loop's one-step map (mjtrack/sim/onestep.py): against closed forms, and on the vehicles."""

from __future__ import annotations

import math
import types
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjtrack.sim import onestep

ROOT = Path(__file__).resolve().parents[1]
USER = ROOT / "tests" / "data" / "onestep"

# One slide joint, a unit-gear motor, no gravity, no damping: x'' = u / m. RK4 integrates a held input
# exactly there (the motion is a quadratic in t), so one control period of T steps of dt under u = -kp x - kd v
# is the zero-order-hold discretisation of the double integrator, in closed form (A below).
SLIDE = """<mujoco><option timestep="{dt}" integrator="RK4" gravity="0 0 0"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0"/><inertial pos="0 0 0" mass="{m}" diaginertia="1 1 1"/></body>
</worldbody><actuator><motor joint="x" gear="1"/></actuator></mujoco>"""
M, KP, KD, DT = 1.0, 200.0, 10.0, 0.01


class _PD(onestep._Map):
    """The map closed by u = -kp x - kd v (+ kink |v| if the setup says so)."""

    def command(self, t, qpos, qvel):
        x, v = float(qpos[0]), float(qvel[0])
        return np.array([-KP * x - KD * v - self.setup.kink * abs(v)])


def _setup(kink=0.0, x0=1.0, v0=0.0):
    model = mujoco.MjModel.from_xml_string(SLIDE.format(dt=DT, m=M))
    return types.SimpleNamespace(
        vehicle=types.SimpleNamespace(mjmodel=model, model=types.SimpleNamespace(dim=2, actuators=None)),
        timestep=DT, integrator="rk4", actuator_limits=False, added_mass=None, delay=None, kink=kink,
        command_limits=lambda: (np.array([-np.inf]), np.array([np.inf]), False), control_every=1,
        qpos0=np.array([x0]), qvel0=np.array([v0]), duration=100.0)


def _zoh(Ts):
    return np.array([[1 - KP * Ts ** 2 / (2 * M), Ts - KD * Ts ** 2 / (2 * M)], [-KP * Ts / M, 1 - KD * Ts / M]])


@pytest.mark.parametrize("T", [1, 3, 9, 14])
def test_the_map_of_a_held_pd_loop_on_a_double_integrator_is_its_zero_order_hold_discretisation(T):
    setup = _setup()
    f = _PD(setup, T)
    jac, kink = onestep.jacobian(f, 0.0, setup.qpos0, setup.qvel0, np.zeros((0, 1)))
    # The map is linear and RK4 exact on it: central differences with h = 1e-6 carry only round-off,
    # about 1e-16 |x| / h = 1e-10 relative; 1e-7 leaves three decades for MuJoCo's own arithmetic.
    np.testing.assert_allclose(jac, _zoh(T * DT), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(jac))), np.sort(np.abs(np.linalg.eigvals(_zoh(T * DT)))),
                               rtol=1e-7)
    assert kink == 0.0  # a linear map has no kink


def _rho(T):
    return float(np.abs(np.linalg.eigvals(_zoh(T * DT))).max())


def _closed_form_verdict_boundary():
    """The longest period, in steps of DT, whose ZOH map grows at no more than EXCESS_LIMIT /s (the reference,
    the loop closed at every step, decays here at every period tried, so the excess is ln(rho) / Ts)."""
    return min(T for T in range(1, 200) if math.log(_rho(T)) / (T * DT) > onestep.EXCESS_LIMIT) - 1


def test_the_verdict_turns_where_the_closed_form_growth_crosses_the_limit():
    setup = _setup()
    b = _closed_form_verdict_boundary()  # 12 steps (0.12 s); rho crosses 1 at 11
    assert math.log(_rho(b + 1)) / ((b + 1) * DT) - onestep.EXCESS_LIMIT > 0.05  # not on a knife edge
    # three early points: the run-ahead to the later ones would see this linear loop's slow growth overflow
    ev = lambda T: onestep.spectral_radius(setup, T, at_periods=(0, 3, 10), map_class=_PD)  # noqa: E731
    held, broke = ev(b), ev(b + 1)
    assert not held.diverges and broke.diverges, (held, broke)
    # the reference (the loop closed 4 or more times a period) decays where the hold grows
    assert broke.reference_radius < 1 < broke.spectral_radius
    # central differences of a linear map: round-off only (as above)
    assert broke.excess_rate_per_s == pytest.approx(math.log(_rho(b + 1)) / ((b + 1) * DT), rel=1e-6)
    got = onestep.largest_period(setup, evaluate=ev)
    assert got["largest_stable_period_s"] == pytest.approx(b * DT)
    assert got["first_unstable_period_s"] == pytest.approx((b + 1) * DT)


def test_a_radius_over_one_is_not_the_verdict_below_the_excess_limit():
    # Just past rho = 1 the hold's mode grows at ln(rho) / Ts /s, under EXCESS_LIMIT: the raw rule "rho > 1"
    # would call it diverging; the verdict holds it, the margin the limit keeps for neutral modes.
    setup = _setup()
    T = min(T for T in range(1, 200) if _rho(T) > 1 + 1e-3)
    assert math.log(_rho(T)) / (T * DT) < 0.5 * onestep.EXCESS_LIMIT
    r = onestep.spectral_radius(setup, T, at_periods=(0, 3, 10), map_class=_PD)
    assert r.spectral_radius > 1 and not r.diverges, r


def test_a_kink_at_rest_is_found_and_moved_past():
    # u = ... - c |v|: at v = 0 the one-sided slopes differ by 2c, whatever the step; a period later v != 0.
    setup = _setup(kink=30.0)
    f = _PD(setup, 1)
    _, at_rest = onestep.jacobian(f, 0.0, setup.qpos0, np.array([0.0]), np.zeros((0, 1)))
    _, moving = onestep.jacobian(f, 0.0, setup.qpos0, np.array([0.5]), np.zeros((0, 1)))
    # the jump in the velocity column is 2 c DT / m = 0.6 against a column of size ~1: far over KINK_TOL
    assert at_rest > 10 * onestep.KINK_TOL and moving == 0.0, (at_rest, moving)
    # (three early points: by 4.8 s the loop has settled to v ~ 0, on the kink again)
    r = onestep.spectral_radius(setup, 1, at_periods=(0, 3, 10), map_class=_PD)
    assert r.skipped_s == [0.0] and r.at_s[0] == pytest.approx(DT), r


def test_curvature_is_not_a_kink():
    # u = -kp x - kd v - c v |v| is smooth off v = 0 and its one-sided differences disagree by h |f''|,
    # which falls with the step: not a kink even where that gap is large. At v = 1e-5 (ten steps h from the
    # kink at 0) with c = 5e6 the gap is h 2c DT / m = 0.1 of a column of size ~1, ten times KINK_TOL.
    class Quad(_PD):
        def command(self, t, qpos, qvel):
            v = float(qvel[0])
            return np.array([-KP * float(qpos[0]) - KD * v - 5e6 * v * abs(v)])

    setup = _setup()
    f = Quad(setup, 1)
    v, none = np.array([1e-5]), np.zeros((0, 1))
    base, h = f(0.0, setup.qpos0, v, none), onestep.STEP  # h: the step jacobian takes for |v| < 1
    mid, up, down = (onestep._flat(f.m, base[0], *f(0.0, setup.qpos0, v + s, none)) for s in (0.0, h, -h))
    assert onestep._gap((up - mid) / h, (mid - down) / h) > 5 * onestep.KINK_TOL  # the tenth step is asked
    _, kink = onestep.jacobian(f, 0.0, setup.qpos0, v, none)
    assert kink == 0.0


def test_a_non_finite_map_is_unavailable_not_a_crash():
    setup = _setup(x0=1e300)
    got = onestep.evaluated(setup, 1, map_class=_PD)
    assert got.unavailable is not None and "not finite" in got.unavailable and got.diverges, got


# --- on the vehicles ---------------------------------------------------------------------------------------------


def _build(path, *sets):
    from mjtrack.inputs import scenario

    return scenario.build(scenario.load(path, list(sets)))


def test_a_shipped_scenario_is_predicted_to_hold_at_its_period_and_to_diverge_past_its_margin():
    from mjtrack.sim.sampling import sampling_estimate

    setup = _build(ROOT / "scenarios" / "hovercraft_unicycle.toml")
    est = sampling_estimate(setup)
    assert est["unavailable"] is None and est["diverges"] is False and est["suggested_period_s"] is None, est
    # docs/sampling.md: its runs end ok up to 50 ms and diverge from 52; the map's radius crosses 1 at 43 ms
    assert onestep.spectral_radius(setup, 52).diverges


def test_the_remus_sized_auv_is_predicted_to_diverge_at_its_half_millisecond_step():
    from mjtrack.sim.sampling import sampling_estimate

    est = sampling_estimate(_build(USER / "remus_helix.toml"))
    # The old estimate: 0.06 at 0.5 ms, under its 0.5 limit. The map sees the hold's mode at t = 0.06 s, when
    # the yaw rate has spun up (spectral radius 1.54 a step against the reference's 1.0004).
    assert est["rate_times_period"] < 0.1 and est["diverges"] is True, est
    assert est["spectral_radius"] > 1.3 and est["excess_rate_per_s"] > 100 * onestep.EXCESS_LIMIT, est
    assert est["suggested_period_s"] is None  # even one physics step: the physics step is what to shorten


@pytest.mark.physics
def test_the_remus_sized_auv_diverges_at_its_step_as_predicted():
    from mjtrack.sim.runner import make_plant, run

    setup = _build(USER / "remus_helix.toml", "duration=1.0")
    assert run(setup, make_plant(setup, "mujoco")).status == "diverged"


def test_a_one_period_input_delay_is_state_and_its_map_is_the_delayed_hold():
    # With a delay of one period the command applied over period k is u_{k-1}: the map acts on (x, v, u_{k-1})
    # as [[A, B], [-K, 0]], A and B the double integrator's ZOH matrices, K = (kp, kd).
    T = 3
    setup = _setup()
    setup.delay = types.SimpleNamespace(steps=T)
    f = _PD(setup, T)
    assert f.queued == 1
    Ts = T * DT
    want = np.array([[1, Ts, Ts ** 2 / (2 * M)], [0, 1, Ts / M], [-KP, -KD, 0]])
    jac, _ = onestep.jacobian(f, 0.0, setup.qpos0, setup.qvel0, np.zeros((1, 1)))
    np.testing.assert_allclose(jac, want, rtol=1e-7, atol=1e-7)  # a linear map: round-off only, as above


def test_the_reference_keeps_a_transient_that_grows_at_every_period_from_being_called_the_hold():
    # ship_circle's map grows 1.17 a period at 20 ms where the loop closed at every step grows 1.17 too: ln(1.17)
    # / 0.02 s = 7.9 /s alone would call it diverging (excess 0.07 /s), and its runs end ok up to 1 s periods
    # (docs/sampling.md).
    r = onestep.spectral_radius(_build(ROOT / "scenarios" / "ship_circle.toml"), 4)
    assert r.spectral_radius > 1.1 and math.log(r.spectral_radius) / r.period_s > 5 * onestep.EXCESS_LIMIT, r
    assert not r.diverges, r


def test_a_period_predicted_to_diverge_gets_the_longest_that_holds_as_its_suggestion():
    from mjtrack.sim.sampling import sampling_estimate

    est = sampling_estimate(_build(ROOT / "scenarios" / "hovercraft_unicycle.toml", f"controller.rate={1 / 0.052!r}"))
    # the map's radius crosses 1 between 42 and 43 ms (docs/sampling.md); the suggestion is a whole step under it
    assert est["diverges"] is True and est["suggested_period_s"] == pytest.approx(0.042), est
