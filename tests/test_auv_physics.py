"""The AUV plant against Kirchhoff's equations: the added-mass completion, buoyancy, and its limits.

Drag, lift, viscosity and gravity are switched off where a test needs added mass alone, so the
motion must follow Kirchhoff's equations for a body in an ideal fluid, integrated here by scipy
independently of mjtrack's own code.
"""

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from mjtrack import vehicles
from mjtrack.errors import ConfigError
from mjtrack.support.geometry import quat_to_rot
from mjtrack.plants.base import SpatialLayout
from mjtrack.plants.mujoco import MujocoPlant

pytestmark = pytest.mark.physics

V0, W0 = np.array([1.0, 0.3, -0.2]), np.array([0.2, -0.3, 0.4])  # a tumbling, sideslipping start


def _ideal_fluid_model(neutral=False, drag=False, gravity=False):
    m = mujoco.MjModel.from_xml_path(str(vehicles.models_dir() / "auv_scene.xml"))
    if not gravity:
        m.opt.gravity[:] = 0.0  # also removes buoyancy, which gravcomp derives from gravity
    if not drag:
        m.opt.viscosity = 0.0
        m.geom_fluid[:, 1:6] = 0.0  # blunt/slender/angular drag, Kutta and Magnus lift off; added mass stays
    if neutral:
        hull = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "auv")
        m.body_mass[hull] = m.opt.density * 4 / 3 * np.pi * 2.0 * 0.8 * 0.98
    return m


def _inertia(m):
    hull = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hull")
    body = m.geom_bodyid[hull]
    MA, JA = m.opt.density * m.geom_fluid[hull, 6:9], m.opt.density * m.geom_fluid[hull, 9:12]
    return m.body_mass[body] + MA, m.body_inertia[body] + JA


def _kirchhoff(m, T, v0=V0, w0=W0):
    """Scipy's DOP853 on Kirchhoff's equations in body axes, with p and the quaternion."""
    Mt, Jt = _inertia(m)

    def rhs(t, y):
        q, v, w = y[3:7], y[7:10], y[10:13]
        R = quat_to_rot(q / np.linalg.norm(q))
        qd = 0.5 * np.array([-q[1] * w[0] - q[2] * w[1] - q[3] * w[2], q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
                             q[0] * w[1] + q[3] * w[0] - q[1] * w[2], q[0] * w[2] + q[1] * w[1] - q[2] * w[0]])
        vd = np.cross(Mt * v, w) / Mt
        wd = (np.cross(Jt * w, w) + np.cross(Mt * v, v)) / Jt
        return np.concatenate((R @ v, qd, vd, wd))

    y0 = np.concatenate((np.zeros(3), [1, 0, 0, 0], v0, w0))
    sol = solve_ivp(rhs, (0, T), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    return sol


def _simulate(m, mode, integrator, dt, T, sample=1.0, v0=V0, w0=W0):
    plant = MujocoPlant(m, SpatialLayout, dt, integrator, True, mode)
    plant.reset(*SpatialLayout.to_generalized(np.zeros(3), np.eye(3), v0, w0))
    out, n = [], int(round(T / dt))
    every = int(round(sample / dt))
    for k in range(n + 1):
        if k % every == 0:
            out.append(plant.state())
        if k < n:
            plant.step(np.zeros(m.nu))
    return out


def test_completion_conserves_energy_and_impulse():
    m = _ideal_fluid_model()
    Mt, Jt = _inertia(m)
    states = _simulate(m, "complete", "rk4", 0.001, 20.0)
    E = [0.5 * s.v @ (Mt * s.v) + 0.5 * s.w @ (Jt * s.w) for s in states]
    P = [s.R @ (Mt * s.v) for s in states]
    # RK4 at 1 ms on this smooth motion: the drift is round-off level (observed ~1e-14).
    assert np.abs(np.array(E) / E[0] - 1).max() < 1e-10
    assert np.abs(np.array(P) - P[0]).max() < 1e-10 * np.abs(P[0]).max()


@pytest.mark.parametrize("integrator, dt, tol", [
    ("rk4", 0.001, 1e-9),           # fourth order: 1.2e-11 m observed over 20 s, near scipy's own 1e-12
    ("rk4", 0.005, 1e-9),           # the AUV scenarios' step: 4.9e-11 m observed
    ("euler", 0.001, 0.02),         # first order: 0.0106 m observed, and 0.0053 m at dt = 0.5 ms
    ("implicitfast", 0.001, 0.03),  # first order too: 0.0153 m observed
])
def test_completion_matches_kirchhoffs_equations(integrator, dt, tol):
    m = _ideal_fluid_model()
    truth = _kirchhoff(m, 20.0)
    states = _simulate(m, "complete", integrator, dt, 20.0)
    for k, s in enumerate(states):
        assert_allclose(s.p, truth.sol(float(k))[:3], atol=tol, err_msg=f"{integrator} at t = {k} s")
    assert np.linalg.norm(states[-1].p) > 5  # it really moved


def test_native_mujoco_fails_kirchhoff():
    # The documented reason the completion exists: without the added inertia the hull drifts metres away.
    m = _ideal_fluid_model()
    truth = _kirchhoff(m, 20.0)
    states = _simulate(m, "native", "rk4", 0.001, 20.0)
    assert np.linalg.norm(states[-1].p - truth.sol(20.0)[:3]) > 1.0


@pytest.mark.parametrize("axis", [0, 1], ids=["roll", "pitch"])
@pytest.mark.parametrize("mode", ["complete", "native"])
def test_roll_and_pitch_periods_include_added_inertia(axis, mode):
    # Small oscillations about upright under the restoring moment z_B B sin(angle):
    # T = 2 pi sqrt((J_RB + J_A) / (z_B B)) for roll (x) and pitch (y); native MuJoCo leaves J_A out.
    m = _ideal_fluid_model(neutral=True, gravity=True)
    _, Jt = _inertia(m)
    J_rb = Jt - m.opt.density * m.geom_fluid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hull"), 9:12]
    B = m.opt.density * 4 / 3 * np.pi * 2.0 * 0.8 * 0.98 * 9.81
    zB = 0.15
    T0 = 2 * np.pi * np.sqrt(Jt[axis] / (zB * B))
    T_native = 2 * np.pi * np.sqrt(J_rb[axis] / (zB * B))
    amp = 0.05
    w0 = np.zeros(3)
    w0[axis] = amp * 2 * np.pi / T0  # starts upright with the rate of a 0.05 rad oscillation
    dt = 0.005
    plant = MujocoPlant(m, SpatialLayout, dt, "rk4", True, mode)
    plant.reset(*SpatialLayout.to_generalized(np.zeros(3), np.eye(3), np.zeros(3), w0))
    rates, times = [], []
    for k in range(int(2.5 * T0 / dt)):
        rates.append(plant.state().w[axis])
        times.append(k * dt)
        plant.step(np.zeros(3))
    r = np.array(rates)
    down = [times[i] - dt * r[i] / (r[i + 1] - r[i]) for i in range(len(r) - 1) if r[i] > 0 >= r[i + 1]]
    period = down[1] - down[0]
    # Finite amplitude lengthens the period by ~amp^2/16 = 1.6e-4; 1e-3 bounds that and the crossing fit.
    expected, other = (T0, T_native) if mode == "complete" else (T_native, T0)
    assert abs(period / expected - 1) < 1e-3
    assert abs(period / other - 1) > 0.01  # the two predictions differ by 1.7 % (roll) and 10 % (pitch)


def test_neutral_hull_holds_depth():
    m = _ideal_fluid_model(neutral=True, drag=True, gravity=True)
    states = _simulate(m, "complete", "rk4", 0.005, 20.0, v0=np.zeros(3), w0=np.zeros(3))
    # W = B through the CoM line and no other force: nothing moves (1e-9 m over 20 s).
    assert max(abs(s.p[2]) for s in states) < 1e-9
    assert max(np.abs(s.w).max() for s in states) < 1e-12


def test_heavy_hull_sinks_at_the_net_weight():
    # Slightly heavy by default (1.005 rho V): from rest, p_z'' = (B - W) / (m + M_A,z) at first.
    m = _ideal_fluid_model(gravity=True)
    Mt, _ = _inertia(m)
    states = _simulate(m, "complete", "rk4", 0.005, 1.0, v0=np.zeros(3), w0=np.zeros(3))
    W = 6600.863156310585 * 9.81
    B = m.opt.density * 4 / 3 * np.pi * 2.0 * 0.8 * 0.98 * 9.81
    assert_allclose(states[-1].p[2], 0.5 * (B - W) / Mt[2] * 1.0**2, rtol=1e-9)


def test_completion_refuses_a_layout_it_cannot_make_exact():
    xml = (vehicles.models_dir() / "auv.xml").read_text().replace(
        '<geom name="hull" class="hull" size="2.0 0.8 0.98" material="hull"/>',
        '<geom name="hull" class="hull" size="2.0 0.8 0.98" pos="0.3 0 0" material="hull"/>')
    m = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(ConfigError, match="centred on the body origin"):
        MujocoPlant(m, SpatialLayout, 0.005, "rk4", True, "complete")
    with pytest.raises(ConfigError, match="complete.*native"):
        MujocoPlant(m, SpatialLayout, 0.005, "rk4", True, "partial")


def test_completion_leaves_no_global_callback_behind():
    # MuJoCo's control callback is process-global; the completion sets it only inside its own steps,
    # so other simulations, and model compilation, see none.
    m = _ideal_fluid_model()
    plant = MujocoPlant(m, SpatialLayout, 0.005, "rk4", True, "complete")
    plant.reset(*SpatialLayout.to_generalized(np.zeros(3), np.eye(3), V0, W0))
    plant.step(np.zeros(3))
    assert mujoco.get_mjcb_control() is None
    assert vehicles.load("hovercraft").model.params["m"] == 5.5  # compiling still works
