"""The quadrotor: the model read from its MJCF, MuJoCo's drag, the actuator layouts, and its scenarios."""

import math

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import vehicles
from mjtrack.errors import ConfigError
from mjtrack.plants.base import SpatialLayout
from mjtrack.plants.mujoco import MujocoPlant
from mjtrack.vehicles.quadrotor import stokes_drag

from conftest import ROOT, build, on_each_plant, position_error, simulate, summary_of
from test_docs import check_results_row

MENAGERIE = ROOT / "tests" / "data" / "cf2_menagerie_layout.xml"


@pytest.fixture(scope="module")
def quad():
    return vehicles.load("quadrotor")


def test_the_model_is_read_from_the_mjcf(quad):
    veh = quad.model
    assert_allclose(veh.params["m"], 0.027, rtol=1e-12)
    assert_allclose(veh.J, np.diag([2.3951e-5, 2.3951e-5, 3.2347e-5]), rtol=1e-9)
    assert_allclose(veh.params["g"], 9.81)
    # The hover drag of gym-pybullet-drones' cf2x (9.1785e-7 N s/m per rad/s of summed rotor speed, at
    # 4 x 14468 rpm), which the MJCF's effective viscosity was chosen to give: 5.56e-3 N s/m.
    hover_rad_s = 4 * 14468 * 2 * math.pi / 60
    assert_allclose(veh.params["d_v"], 9.1785e-7 * hover_rad_s, rtol=2e-3)
    assert veh.g1.tolist() == [0, 0, 1] and veh.actuated == (0, 1, 2) and veh.G2.shape == (3, 3)


def test_the_rotor_mixer_is_the_x_configuration(quad):
    a, k = 0.028, 0.025127  # arm / sqrt(2) and km / kf (models/README.md)
    x = np.array([a, -a, -a, a])
    y = np.array([-a, -a, a, a])
    spin = np.array([-1, 1, -1, 1])
    want = np.vstack([np.ones(4), y, -x, k * spin])  # u1 = sum f; roll y f; pitch -x f; yaw +-k f
    assert_allclose(quad.model.actuators.A, want, atol=1e-12)


def test_stokes_drag_is_mujocos_inertia_box_model(quad):
    # The nominal drag against MuJoCo's qfrc_fluid at random body velocities and attitudes.
    m = quad.mjmodel
    d = mujoco.MjData(m)
    veh = quad.model
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        R = SpatialLayout.rotation(np.r_[0, 0, 0, q])
        v, w = rng.standard_normal(3), rng.standard_normal(3) * 5
        d.qpos[:] = np.r_[0, 0, 1, q]
        d.qvel[:] = np.r_[R @ v, w]
        mujoco.mj_forward(m, d)
        fv1, _ = veh.forces_v(veh.prm, v, R)
        weight = -veh.params["m"] * veh.params["g"] * R[2, :]
        assert_allclose(R @ (fv1 - weight), d.qfrc_fluid[:3], rtol=1e-10, atol=1e-15)
        assert_allclose(veh.forces_w(veh.prm, v, w, R), d.qfrc_fluid[3:], rtol=1e-10, atol=1e-15)


def test_random_rotor_commands_raise_no_mujoco_warning(quad):
    plant = MujocoPlant(quad.mjmodel, SpatialLayout, 0.001, "rk4", actuator_limits=True)
    plant.reset(np.r_[0, 0, 1, 1, 0, 0, 0], np.zeros(6))
    rng = np.random.default_rng(5)
    for _ in range(2000):
        plant.step(rng.uniform(-0.1, 0.3, size=4))  # beyond ctrlrange on purpose: MuJoCo clamps quietly
    assert all(w.number == 0 for w in plant.data.warning) and np.isfinite(plant.data.qpos).all()
    assert plant.data.ncon == 0


def test_delta_without_a_thrust_axis_component_is_refused(tmp_path, capsys):
    from conftest import run_cli

    code, _, err = run_cli(["run", "quadrotor_helix", "--out", str(tmp_path / "o"),
                            "--set", "controller.delta=[0.2, 0.0, 0.0]"], capsys)
    assert code == 2 and "controller.delta" in err and "delta3 != 0" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_menagerie_layout_reads_its_actuators_and_drag():
    veh = vehicles.load(str(MENAGERIE), "quadrotor").model
    # One thrust motor along body z and three moment motors with gear -1: A = diag(1, -1, -1, -1).
    assert_allclose(veh.actuators.A, np.diag([1.0, -1, -1, -1]), atol=1e-15)
    d_v, d_w = stokes_drag(0.027, np.array([2.3951e-5, 2.3951e-5, 3.2347e-5]), 1.8e-5)
    assert_allclose((veh.params["d_v"], veh.params["d_w"]), (d_v, d_w), rtol=1e-12)


@pytest.mark.physics
def test_menagerie_layout_flies_as_well_as_the_four_rotor_model():
    ours = simulate("quadrotor_helix", "duration=20")
    layout = (f'vehicle="{MENAGERIE}"', 'vehicle_type="quadrotor"')
    theirs = simulate("quadrotor_helix", "duration=20", *layout)
    nominal = simulate("quadrotor_helix", "duration=20", *layout, plant="ode")
    assert ours.status == theirs.status == nominal.status == "ok", theirs.message
    assert theirs.theorem1["error_bound"]["holds"]  # inside its certificate, unmodelled drag and all
    e_ours, e_theirs, e_nominal = (position_error(r)[-1] for r in (ours, theirs, nominal))
    assert e_theirs < 0.1  # the certified epsilon
    # Its own nominal model (air's Stokes drag only) settles where ours does: the matched offset
    # barely depends on the linear drag (3.8e-6 m apart at 20 s, the tail of the transient; 1e-4 m allowed).
    assert abs(e_nominal - e_ours) < 1e-4
    # What is left is MuJoCo's quadratic drag at 1.225 kg/m^3, which the nominal model leaves out:
    # an unmodelled force F ~ rho/2 A v^2 shifts the offset by about F / k_e (here 0.026 m, measured 0.025 m).
    # An order-of-magnitude check, hence the factor 2 either way.
    speed = 2 * math.pi * 1.0 / 10.0
    face = 0.0848 * 0.0848  # the largest face of the inertia box (sides sqrt(6 (J_j + J_k - J_i) / m))
    shift = 0.5 * 1.225 * face * speed**2 / build("quadrotor_helix").gains.ke
    assert shift / 2 < e_theirs - e_ours < 2 * shift


@pytest.mark.parametrize("edit, key, message", [
    (lambda s: s.replace('<motor ctrlrange="-0.00001 0.00001" gear="0 0 0 0 0 -1" site="actuation" name="z_moment"/>',
                         ""), "vehicle", "needs 4 actuators"),
    (lambda s: s.replace('gear="0 0 1 0 0 0"', 'gear="1 0 0 0 0 0"'), "vehicle", r"outside span\(g1\)"),
    (lambda s: s.replace("<freejoint/>", '<joint type="slide" axis="1 0 0"/>'), "vehicle", "free joint"),
])
def test_an_mjcf_that_does_not_fit_the_type_says_what_is_missing(tmp_path, edit, key, message):
    f = tmp_path / "bad.xml"
    f.write_text(edit(MENAGERIE.read_text()))
    with pytest.raises(ConfigError, match=message) as exc:
        vehicles.load(str(f), "quadrotor")
    assert exc.value.key == key


def test_an_mjcf_without_a_declared_type_needs_vehicle_type():
    with pytest.raises(ConfigError, match="declares no mjtrack.vehicle") as exc:
        vehicles.load(str(MENAGERIE))
    assert exc.value.key == "vehicle_type"
    with pytest.raises(ConfigError, match="contradicts"):
        vehicles.load("quadrotor", "hovercraft")
    with pytest.raises(ConfigError, match="expected one of auv, hovercraft, quadrotor, ship"):
        vehicles.load(str(MENAGERIE), "zeppelin")


OPEN_LOOP = """
name = "quadrotor_open_loop"
vehicle = "quadrotor"
duration = 3.0
[controller]
type = "open-loop"
commands = [0.068, 0.066, 0.067, 0.0665]   # N per rotor, about hover (0.0662) and unbalanced: it climbs, rolls, yaws
[reference]
type = "setpoint"
position = [0.0, 0.0, 1.0]
[initial]
position = [0.0, 0.0, 1.0]
euler = [0.2, -0.1, 0.5]
velocity = [0.3, 0.0, 0.1]
angular_velocity = [0.5, -0.3, 1.0]
[output]
log_rate = 100.0
"""


@pytest.mark.physics
def test_the_ode_plant_matches_mujoco_open_loop(tmp_path):
    runs = on_each_plant(tmp_path, OPEN_LOOP)
    cols = ("x", "y", "z", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r")
    sa, sb = (np.column_stack([r.column(c) for c in cols]) for r in runs)
    # RK4 at 1 ms on smooth motion with the inputs held, against DOP853 at 1e-10: ~1e-11 expected; 1e-9 allowed.
    assert_allclose(sa, sb, atol=1e-9)
    assert np.ptp(runs[0].column("yaw")) > 0.5 and np.ptp(runs[0].column("z")) > 0.1  # it moved: not vacuous


@pytest.mark.physics
def test_the_ode_plant_matches_mujoco_closed_loop():
    a = simulate("quadrotor_figure8", "duration=10", "output.log_rate=10")
    b = simulate("quadrotor_figure8", "duration=10", "output.log_rate=10", plant="ode")
    cols = ("x", "y", "z", "u", "v", "w", "p", "q", "r")
    sa, sb = (np.column_stack([r.column(c) for c in cols]) for r in (a, b))
    # Same law, same held inputs; RK4 at 1 ms against DOP853 at 1e-10 on a stable loop: ~1e-10 observed.
    assert_allclose(sa, sb, atol=1e-7)
    assert np.ptp(a.column("x")) > 1.0


@pytest.mark.physics
def test_upside_down_start_recovers_upright_and_keeps_the_error_bound():
    r = simulate("quadrotor_setpoint_inverted")
    assert not check_results_row("quadrotor_setpoint_inverted", summary_of("quadrotor_setpoint_inverted", r))
    t1 = r.theorem1
    assert r.status == "ok" and t1["error_bound"]["holds"] and t1["bounded"]
    # The sampled loop breaks (15): the 1 ms hold of a loop this fast (1 /s certified, V3 mostly phi and
    # z2) puts V3 10.1 % over its bound from t = 0.025 s, while ||e|| stays 56 % under its envelope.
    assert t1["decay"]["holds"] is False and -0.103 < t1["decay"]["margin_min"] < -0.099
    roll = r.column("roll")
    assert abs(abs(roll[0]) - math.pi) < 1e-9  # started upside down
    # delta3 < 0 makes the upright hover the attractor (paper-notes Q2): it ends level, thrust up.
    assert abs(roll[-1]) < 1e-3 and abs(r.column("pitch")[-1]) < 1e-3 and r.column("u1")[-1] > 0
    assert position_error(r)[-1] < 0.1  # the certified epsilon


@pytest.mark.physics
def test_the_inverted_equilibrium_with_the_other_delta_sign():
    # delta3 > 0: the law recovers the position but hovers upside down on negative thrust, which the
    # paper's unsaturated class allows; Theorem 1 claims position, not attitude (paper-notes Q2).
    r = simulate("quadrotor_setpoint_inverted", "controller.delta=[0.0, 0.0, 0.2]")
    assert r.status == "ok" and r.theorem1["error_bound"]["holds"]
    assert abs(abs(r.column("roll")[-1]) - math.pi) < 1e-3 and r.column("u1")[-1] < 0


@pytest.mark.physics
def test_real_rotors_track_the_helix_within_their_limits():
    r = simulate("quadrotor_helix_limits")
    assert not check_results_row("quadrotor_helix_limits", summary_of("quadrotor_helix_limits", r))
    assert r.status == "ok" and r.theorem1["holds"]
    ctrl = np.column_stack([r.column(f"ctrl_rotor{i}") for i in range(4)])
    assert ctrl.min() >= 0.0 and ctrl.max() <= 0.14899
    assert position_error(r)[-1] < 0.1


@pytest.mark.physics
def test_real_rotors_cannot_recover_from_upside_down():
    # Clipped to [0, f_max], the law's negative thrust becomes zero thrust and zero torque: it falls.
    r = simulate("quadrotor_setpoint_inverted", "physics.actuator_limits=true")
    assert r.status == "diverged" and "actuators at their limits" in r.message
