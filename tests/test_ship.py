"""The surface vessel: CyberShip II read from its MJCF, the planar completion, and its scenarios."""

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import vehicles
from mjtrack.plants.added_mass import PlanarHullCompletion
from mjtrack.plants.base import PlanarLayout
from mjtrack.plants.mujoco import MujocoPlant
from mjtrack.vehicles.base import mass_matrix

from conftest import SCENARIOS, build, on_each_plant, position_error, run_cli, simulate


@pytest.fixture(scope="module")
def ship():
    return vehicles.load("ship")


def test_the_model_is_cybership_ii_read_from_the_mjcf(ship):
    veh = ship.model
    # Skjetne, Smogeli and Fossen (2004): m = 23.8 kg, I_z = 1.76 kg m^2, X_u' = -2, Y_v' = -10, N_r' = -1.
    assert_allclose(np.diag(veh.M), [25.8, 33.8], rtol=1e-12)
    assert_allclose(veh.J, [[2.76]], rtol=1e-12)
    assert_allclose(veh.prm, [0.72253, 0.88965, 1.900, 1.32742, 36.47287, 0.750], rtol=1e-12)
    assert_allclose(veh.actuators.A, np.eye(2), atol=1e-15)  # surge force, yaw moment
    assert veh.M[0, 0] != veh.M[1, 1]  # Gamma != 0: the branch of Section 3 the hovercraft leaves untested


def test_native_mujoco_cannot_give_the_slides_a_body_frame_mass(ship):
    # On world-aligned slides MuJoCo's mass block is m I at every heading: the body-frame diag(m11, m22)
    # exists only through the completion, which makes it R diag(m11, m22) R'.
    m = ship.mjmodel
    d = mujoco.MjData(m)
    comp = PlanarHullCompletion(m, d)
    for psi in (0.0, 0.7, 2.0):
        d.qpos[:] = [0, 0, psi]
        mujoco.mj_forward(m, d)
        native = mass_matrix(m, d)
        assert_allclose(native[:2, :2], 23.8 * np.eye(2), atol=1e-12)
        with comp.installed():
            mujoco.mj_forward(m, d)
        full = mass_matrix(m, d)
        R = PlanarLayout.rotation(np.array([0, 0, psi]))
        assert_allclose(full[:2, :2], R @ ship.model.M @ R.T, atol=1e-12)
        assert_allclose(full[2, 2], 2.76, atol=1e-12)


def _undamped(tmp_path):
    xml = (vehicles.models_dir() / "ship.xml").read_text()
    xml = xml.replace('data="0.72253 0.88965 1.900"', 'data="0 0 0"').replace('data="1.32742 36.47287 0.750"',
                                                                             'data="0 0 0"')
    f = tmp_path / "undamped.xml"
    f.write_text(xml)
    return mujoco.MjModel.from_xml_path(str(f))


def test_the_completed_undamped_hull_conserves_kirchhoffs_invariants(tmp_path, ship):
    # Without damping or inputs, Kirchhoff's equations conserve the energy 1/2 v'Mv + 1/2 J r^2, the world
    # impulse R M v and the angular impulse J r + (p x R M v)_z. RK4 at 1 ms keeps them to ~1e-12 over 10 s
    # of a spinning, drifting hull; 1e-9 relative leaves margin, and a wrong sign anywhere breaks them at 1e-2.
    model = _undamped(tmp_path)
    plant = MujocoPlant(model, PlanarLayout, 0.001, "rk4", actuator_limits=False, added_mass="complete")
    M, J = ship.model.M, ship.model.J[0, 0]

    def invariants():
        st = plant.state()
        P = st.R @ M @ st.v
        return np.array([0.5 * st.v @ M @ st.v + 0.5 * J * st.w[0] ** 2, *P, J * st.w[0] + st.p[0] * P[1] - st.p[1] * P[0]])

    plant.reset(np.array([0.3, -0.2, 0.4]), np.array([0.5, -0.3, 0.8]))
    before = invariants()
    for _ in range(10000):
        plant.step(np.zeros(2))
    after = invariants()
    assert_allclose(after, before, rtol=1e-9, atol=1e-12)
    assert abs(plant.state().qpos[2] - 0.4) > 1.0  # it did turn: the test is not vacuous


def test_random_controls_raise_no_mujoco_warning(ship):
    plant = MujocoPlant(ship.mjmodel, PlanarLayout, 0.01, "rk4", actuator_limits=True, added_mass="complete")
    plant.reset(np.zeros(3), np.zeros(3))
    rng = np.random.default_rng(7)
    for _ in range(3000):
        plant.step(rng.uniform(-3, 3, size=2))  # beyond ctrlrange on purpose: MuJoCo clamps quietly
    assert all(w.number == 0 for w in plant.data.warning) and np.isfinite(plant.data.qpos).all()
    assert plant.data.ncon == 0


OPEN_LOOP = """
name = "ship_open_loop"
vehicle = "ship"
duration = 30.0
[physics]
timestep = 0.01
[controller]
type = "open-loop"
commands = [1.5, 0.4]
[reference]
type = "setpoint"
position = [0.0, 0.0]
[initial]
position = [0.0, 0.0]
yaw = 0.3
velocity = [0.2, 0.1]
angular_velocity = 0.1
[output]
log_rate = 10.0
"""


def _states(result):
    return np.column_stack([result.column(c) for c in ("x", "y", "yaw", "u", "v", "r")])


@pytest.mark.physics
def test_open_loop_mujoco_matches_the_ship_model(tmp_path):
    runs = on_each_plant(tmp_path, OPEN_LOOP)
    # RK4 at 10 ms on smooth motion (inputs held), against DOP853 at 1e-10: ~1e-9 over 30 s; the |u| kinks
    # of the quadratic damping are never crossed here (u, v, r keep their signs). 1e-7 leaves margin.
    assert_allclose(_states(runs[0]), _states(runs[1]), atol=1e-7)
    assert np.ptp(runs[0].column("yaw")) > 1.0 and np.ptp(runs[0].column("v")) > 0.05  # it turned and slipped


@pytest.mark.physics
@pytest.mark.parametrize("name", ["ship_circle", "ship_line", "ship_setpoint"])
def test_closed_loop_mujoco_matches_the_ode_plant(name):
    a = simulate(name, "duration=60")
    b = simulate(name, "duration=60", plant="ode")
    # Same law, same held inputs; the plants differ by RK4's truncation at 5 ms, largest in the circle's
    # stiff transient (u2 peaks near 200 N m on J = 2.76 kg m^2): 4.0e-6 observed there, 2.7e-7 at 2.5 ms.
    assert_allclose(_states(a), _states(b), atol=2e-5)


# The error bound holds in each case; the decay (15) on V3 does not on the circle and the line: the 5 ms
# hold slows V3 to 0.0797 /s (circle, 5.2 % over the bound) and 0.0969 /s (line, 0.15 % over) against the
# certified 0.1 /s. The continuous loop keeps it (tests/test_theorem1.py); the set point does on MuJoCo too.
@pytest.mark.physics
@pytest.mark.parametrize("name, final, decay, margin", [("ship_circle", 0.1744, False, -0.0522),
                                                        ("ship_line", 0.1750, False, -0.00152),
                                                        ("ship_setpoint", 0.0990, True, 2.45e-5)])
def test_each_case_keeps_the_error_bound_and_the_sampled_loop_breaks_15_where_measured(name, final, decay, margin):
    r = simulate(name)
    setup = build(name)
    t1 = r.theorem1
    assert r.status == "ok" and t1["error_bound"]["holds"] and t1["bounded"], r.message
    assert t1["decay"]["holds"] is decay and t1["holds"] is decay
    # the measured smallest margin to the 3 digits the README quotes
    assert_allclose(t1["decay"]["margin_min"], margin, rtol=5e-3)
    err = position_error(r)[-1]
    assert err < setup.certificate.epsilon  # inside the certified ball
    # The measured final error, to the 4 digits the README quotes: it has settled (the last 10 % of the
    # log varies by under 1e-3 m in each case).
    assert abs(err - final) < 1e-3


@pytest.mark.physics
def test_the_ship_runs_ahead_on_the_circle_and_the_line():
    for name in ("ship_circle", "ship_line"):
        r = simulate(name)
        assert r.column("u")[-1] > 0.15  # surging forward at about the reference's 0.2 m/s


def test_B_is_the_derived_matrix_with_gamma():
    # S2: B = [[1, m22 delta2 + (m22 - m11) a2], [0, -(m11 delta1 + (m11 - m22) a1)]], a = R' p_d'.
    setup = build("ship_circle")
    m11, m22 = np.diag(setup.vehicle.model.M)
    d = setup.gains.delta
    rng = np.random.default_rng(8)
    for _ in range(5):
        th = rng.uniform(-np.pi, np.pi)
        R = PlanarLayout.rotation(np.array([0, 0, th]))
        ref = setup.reference(rng.uniform(0, 60))
        out = setup.law(ref, rng.standard_normal(2), R, rng.standard_normal(2) * 0.2, rng.standard_normal(1) * 0.2)
        a = R.T @ ref[1]
        want = np.array([[1.0, m22 * d[1] + (m22 - m11) * a[1]], [0.0, -(m11 * d[0] + (m11 - m22) * a[0])]])
        assert_allclose(out.B, want, rtol=1e-12, atol=1e-12)


def test_delta_inside_the_rank_bound_is_refused(tmp_path, capsys):
    # |delta1| must exceed |m11 - m22| max|p_d'| / m11 = 8 x 0.2094 / 25.8 = 0.0649 m/s on the circle.
    code, _, err = run_cli(["run", str(SCENARIOS / "ship_circle.toml"), "--out", str(tmp_path / "o"),
                            "--set", "controller.delta=[-0.06, 0.0]"], capsys)
    assert code == 2 and "controller.delta" in err and "0.0649" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_native_is_refused_for_a_hull(tmp_path, capsys):
    code, _, err = run_cli(["run", str(SCENARIOS / "ship_circle.toml"), "--out", str(tmp_path / "o"),
                            "--set", 'physics.added_mass="native"'], capsys)
    assert code == 2 and "physics.added_mass" in err and "only \"complete\"" in err
