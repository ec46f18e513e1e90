"""The MuJoCo plant against the paper's equations of motion (the ODE plant)."""

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.sim import runner
from mjtrack.inputs import scenario
from mjtrack import vehicles
from mjtrack.errors import ConfigError
from mjtrack.plants.base import PlanarLayout
from mjtrack.plants.mujoco import MujocoPlant

from conftest import ROOT, build, simulate

pytestmark = pytest.mark.physics

OPEN_LOOP = """
name = "open_loop"
vehicle = "hovercraft"
duration = {duration}
[physics]
integrator = "{integrator}"
timestep = {dt}
actuator_limits = false
[controller]
type = "open-loop"
commands = [1.2, 0.6]       # F_s, F_p: forward thrust with a steady left turn
[reference]
type = "setpoint"
position = [0.0, 0.0]
[initial]
position = [0.3, -0.2]
yaw = 0.4
velocity = [0.1, -0.05]
angular_velocity = 0.2
[output]
log_rate = 10.0
"""


def _open_loop(tmp_path, plant, integrator="rk4", dt=0.001, duration=10.0):
    f = tmp_path / f"ol_{integrator}_{dt}.toml"
    f.write_text(OPEN_LOOP.format(integrator=integrator, dt=dt, duration=duration))
    setup = scenario.build(scenario.load(f))
    return runner.run(setup, runner.make_plant(setup, plant))


def _states(result):
    return np.column_stack([result.column(c) for c in ("x", "y", "yaw", "u", "v", "r")])


def test_random_controls_raise_no_mujoco_warning():
    veh = vehicles.load("hovercraft")
    plant = MujocoPlant(veh.mjmodel, PlanarLayout, 0.001, "rk4", actuator_limits=True)
    plant.reset(np.zeros(3), np.zeros(3))
    rng = np.random.default_rng(3)
    for _ in range(3000):
        plant.step(rng.uniform(-6, 6, size=2))  # beyond ctrlrange on purpose: MuJoCo must clamp quietly
    assert all(w.number == 0 for w in plant.data.warning), [w.number for w in plant.data.warning]
    assert plant.data.ncon == 0  # no contact may lock the slides
    assert np.isfinite(plant.data.qpos).all()


def test_open_loop_mujoco_rk4_matches_the_papers_equations(tmp_path):
    a, b = _open_loop(tmp_path, "mujoco"), _open_loop(tmp_path, "ode")
    # RK4 at 1 ms has global error ~ T dt^4 |x^(5)| ~ 1e-11 over 10 s for these smooth
    # motions (inputs held, so no step discontinuity inside a step); 1e-9 leaves margin.
    assert_allclose(_states(a), _states(b), atol=1e-9)
    assert np.ptp(a.column("yaw")) > 1.0  # the run did turn: the test is not vacuous


def test_euler_is_first_order_against_the_papers_equations(tmp_path):
    # Euler integrates joint damping implicitly, so it differs from the ODE at O(dt).
    truth = _states(_open_loop(tmp_path, "ode", duration=5.0))
    err = [np.abs(_states(_open_loop(tmp_path, "mujoco", "euler", dt, 5.0)) - truth).max() for dt in (0.002, 0.001)]
    assert 1.7 < err[0] / err[1] < 2.3  # halving dt halves the error
    assert err[1] > 1e-6  # and it is visibly larger than RK4's


def test_closed_loop_mujoco_matches_ode_on_the_papers_case():
    setup = build("hovercraft_unicycle", "duration=20", "output.log_rate=10")
    a = runner.run(setup, runner.make_plant(setup, "mujoco"))
    setup = build("hovercraft_unicycle", "duration=20", "output.log_rate=10")
    b = runner.run(setup, runner.make_plant(setup, "ode"))
    # Same law, same held inputs; the plants differ only by RK4's O(dt^4) error, which the
    # stable closed loop does not amplify: 1e-8 m over 20 s (observed ~1e-11).
    assert_allclose(_states(a), _states(b), atol=1e-8)


def test_continuous_time_loop_is_the_limit_of_the_sampled_one():
    # --plant continuous closes the law inside LSODA (no hold). MuJoCo with a hold of dt differs from it by
    # the sampling error, O(dt): halving the step halves the gap (1 ms: 2.6e-4 m, 0.5 ms: 1.3e-4 m).
    cont = simulate("hovercraft_unicycle", "duration=20", plant="continuous")
    assert cont.status == "ok"
    gaps = []
    for dt in (0.001, 0.0005):
        mj = simulate("hovercraft_unicycle", "duration=20", f"physics.timestep={dt}")
        gaps.append(np.abs(_states(mj)[:, :2] - _states(cont)[:, :2]).max())
    assert gaps[0] < 1e-3
    assert 1.8 < gaps[0] / gaps[1] < 2.2


def test_scene_includes_the_vehicle_and_a_trackcom_camera():
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "hovercraft_scene.xml"))
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "track")
    assert cam >= 0 and m.cam_mode[cam] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert m.nmocap == 1 and m.nv == 3
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()


@pytest.mark.physics
@pytest.mark.parametrize("name, current", [("hovercraft", None), ("auv", None), ("auv", [0.2, -0.1, 0.05]),
                                           ("quadrotor", None), ("ship", None), ("ship", [0.1, 0.2, 0.0])])
def test_the_compiled_vector_field_is_the_papers_equations(name, current):
    # The scipy plants integrate mjtrack.plants.flow (compiled); mjtrack.vehicles.dynamics is (1)-(2) as
    # numpy writes it. Both sum the same terms, in orders that may differ by rounding: 1e-12 relative bounds it.
    from mjtrack import vehicles
    from mjtrack.plants.base import layout_for
    from mjtrack.plants.ode import OdePlant
    from mjtrack.vehicles.dynamics import accelerations

    rng = np.random.default_rng(7)
    model = vehicles.load(name).model
    layout = layout_for(model.dim)
    cur = None if current is None else np.array(current)
    plant = OdePlant(model, layout, 0.01, current=cur)
    nq = 3 if model.dim == 2 else 7
    for _ in range(20):
        y = plant._initial(rng.normal(size=nq), rng.normal(size=3 if model.dim == 2 else 6))
        u = rng.normal(size=model.actuators.A.shape[0]) * 10
        qpos, v, w = y[:nq], y[nq:nq + model.dim], y[nq + model.dim:]
        R = layout.rotation(qpos)
        expected = np.concatenate((layout.qpos_dot(qpos, R, v, w), *accelerations(model, v, w, R, u, cur)))
        assert_allclose(plant._dynamics(y, u), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("name", ["hovercraft_unicycle", "auv_helix", "quadrotor_figure8", "ship_circle",
                                  "auv_helix_current"])
def test_the_sampling_estimates_rk4_is_dop853_over_its_periods(name):
    # mjtrack.verdict.analysis._along_the_flow integrates its first control periods by HeldRK4 (64 substeps), which
    # spares every run scipy.integrate's import; it must be the DOP853 plant (rtol 1e-10). Over a 1-5 ms
    # period with the input held both are at round-off: measured at most 8.9e-16 of the state's largest
    # entry (ship_circle), so 1e-14 is 10x that. One stage's slip shows above it: k4 taken at k2's point
    # is 3.6e-14 off, the weights 1, 3, 1, 1 for 1, 2, 2, 1 are 1.8e-10 off.
    from mjtrack.verdict.analysis import FLOW_PERIODS
    from mjtrack.plants.base import layout_for
    from mjtrack.plants.ode import HeldRK4, OdePlant

    setup = build(name)
    veh = setup.vehicle.model
    period = setup.control_every * setup.timestep
    current = np.array(setup.raw.get("environment", {}).get("current", [0.0, 0.0, 0.0]))
    plants = [cls(veh, layout_for(veh.dim), period, current=current) for cls in (HeldRK4, OdePlant)]
    for plant in plants:
        plant.reset(setup.qpos0, setup.qvel0)
    for k in range(FLOW_PERIODS):
        st = plants[0].state()
        u, _ = setup.law.step(setup.reference(k * period), st.p, st.R, st.v, st.w)
        for plant in plants:
            plant.step(veh.actuators.commands(u))
        a, b = (p._y for p in plants)
        assert np.abs(a - b).max() <= 1e-14 * np.abs(b).max(), (k, np.abs(a - b).max() / np.abs(b).max())


def test_a_run_switches_mujocos_stage_timers_off_and_back():
    # The bindings' clock in mjcb_time is read at every stage of mj_step (docs/speed.md); a run needs
    # none of mjData.timer, so plant.stepping() clears the slot and restores it, nested or not.
    import ctypes

    from mjtrack.plants import engine

    slot = ctypes.c_void_p.in_dll(engine.LIB, "mjcb_time")
    before = slot.value
    assert before, "the mujoco bindings no longer install a clock: this guard's premise is gone"
    setup = build("hovercraft_unicycle", "duration=0.05")
    plant = runner.make_plant(setup, "mujoco")
    assert runner.run(setup, plant).status == "ok"
    timer = plant.data.timer[mujoco.mjtTimer.mjTIMER_STEP]
    assert timer.number > 0 and timer.duration == 0.0  # stepped, never timed
    assert slot.value == before
    with engine.stage_timers_off():
        with engine.stage_timers_off():
            assert slot.value is None
        assert slot.value is None
    assert slot.value == before


@pytest.mark.parametrize("name, extra", [("hovercraft_unicycle_saturated", ()), ("auv_helix", ()),
                                         ("auv_helix", ("controller.model.hydrodynamics=diagonal",))])
def test_the_continuous_loops_one_compiled_call_is_the_control_step_then_state_dot(name, extra):
    # ContinuousPlant's right side is one compiled call (sim/closedflow.py: closed_loop_dot); it must give the
    # same bits as the two calls it replaced, hotloop's control step on the state y holds and then (1)-(2)
    # with its u. The law is the nominal model's (the diagonal variant's forces, in the third case), (1)-(2)
    # the true one's. States: the start, and perturbed ones where the commands clip.
    from mjtrack.support import specialise

    setup = build(name, *extra)
    plant = runner.make_plant(setup, "continuous")
    plant.reset(setup.qpos0, setup.qvel0)
    assert (setup.law.vehicle.forces_module != plant.vehicle.forces_module) == bool(extra)
    y0 = plant._y.copy()
    A, Ainv, lo, hi, clip = plant._acts
    step = specialise.control_step(setup.law.vehicle)
    rng = np.random.default_rng(7)
    clipped = 0
    for k in range(4):
        y = y0 + (0.0 if k == 0 else rng.normal(scale=0.5, size=y0.shape))
        t = 0.7 * k
        ctrl_a, ctrl_b = np.zeros_like(plant._ctrl), np.zeros_like(plant._ctrl)
        umax_a, umax_b = np.zeros_like(plant._umax), np.zeros_like(plant._umax)
        qvel = plant._flow.qvel_of(plant.layout.kind, plant._nq, y)
        u, _ = step(plant._C, plant._I, plant.layout.kind, A, Ainv, lo, hi, clip, plant.reference(t), y[:plant._nq],
                    qvel, ctrl_a, umax_a)
        want = plant._dynamics(y, u)
        got = plant._closed(plant._C, plant._I, plant._K, plant._Ki, plant.reference(t), y, ctrl_b, umax_b)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(ctrl_b, ctrl_a)
        np.testing.assert_array_equal(umax_b, umax_a)
        clipped += bool(clip) and bool(np.any((ctrl_a <= lo) | (ctrl_a >= hi)))
    assert clipped or not clip  # the saturated case reaches its limits at some of these states


def test_actuator_limit_scale_scales_the_plants_limits_and_not_the_law():
    from mjtrack.inputs import scenario as scenario_mod
    from mjtrack.support.shipped import find

    def setup(*over):
        return scenario_mod.build(scenario_mod.load(find("hovercraft_unicycle_saturated"), ["duration=1", *over]))

    full, half = setup(), setup("physics.actuator_limit_scale=0.5")
    assert_allclose(half.command_limits()[1], 0.5 * full.command_limits()[1], rtol=0)
    assert_allclose(half.vehicle.mjmodel.actuator_ctrlrange, 0.5 * full.vehicle.mjmodel.actuator_ctrlrange, rtol=0)
    assert half.controller_model.describe() == full.controller_model.describe()  # the law's model is unchanged
    assert_allclose(setup().command_limits()[1], full.command_limits()[1], rtol=0)  # no scale left behind
    for bad, msg in (("-1", "expected a positive number"), ("1e9", "expected a number in"),
                     ("true", "expected a number")):
        with pytest.raises(ConfigError, match=f"physics.actuator_limit_scale: {msg}"):
            scenario_mod.check(scenario_mod.load(find("hovercraft_unicycle_saturated"),
                                                 [f"physics.actuator_limit_scale={bad}"]))
            setup(f"physics.actuator_limit_scale={bad}")
    with pytest.raises(ConfigError, match="physics.actuator_limits = false removes"):
        setup("physics.actuator_limits=false", "physics.actuator_limit_scale=0.5")
