"""The AUV: its nominal model against MuJoCo, the shipped scenarios on MuJoCo, and its bad inputs."""

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import vehicles
from mjtrack.cli import main
from mjtrack.geometry import quat_to_rot
from mjtrack.plants.base import SpatialLayout

from conftest import SCENARIOS, position_error, simulate

rng = np.random.default_rng(52)


@pytest.fixture(scope="module")
def auv():
    return vehicles.load("auv")


def _random_state():
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return rng.normal(size=3) * 5, quat_to_rot(q), rng.normal(size=3) * 1.5, rng.normal(size=3) * 0.3


def test_parameters_come_from_the_mjcf(auv):
    p = auv.model.params
    V = 4 / 3 * np.pi * 2.0 * 0.8 * 0.98
    assert_allclose(p["m"], 1.005 * 1000 * V, rtol=1e-12)
    assert_allclose(p["B"], 1000 * V * 9.81, rtol=1e-12)
    assert_allclose(p["r_B"], [0, 0, 0.15], atol=1e-12)
    m = auv.mjmodel
    hull = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hull")
    assert_allclose(p["M_A"], 1000 * m.geom_fluid[hull, 6:9])  # rho times MuJoCo's virtual masses
    assert_allclose(np.diag(auv.model.M), p["m"] + p["M_A"])
    assert auv.model.actuated == (1, 2)  # pitch and yaw rates; roll stays a state


def test_lambs_added_masses(auv):
    # MuJoCo's virtual masses against Lamb's ellipsoid coefficients (alpha_0, beta_0, gamma_0).
    from scipy.integrate import quad

    a, b, c = 2.0, 0.8, 0.98
    D = lambda s: np.sqrt((a * a + s) * (b * b + s) * (c * c + s))  # noqa: E731
    coef = [a * b * c * quad(lambda s, k=k: 1 / ((k * k + s) * D(s)), 0, np.inf)[0] for k in (a, b, c)]
    V = 4 / 3 * np.pi * a * b * c
    lamb = [1000 * V * k / (2 - k) for k in coef]
    # MuJoCo computes the same integrals at compile time; agreement to 1e-6 (its quadrature).
    assert_allclose(auv.model.params["M_A"], lamb, rtol=1e-6)


def test_nominal_hydrodynamics_match_mujocos_qfrc_fluid(auv):
    # The controller's "mujoco" hydrodynamics re-implement MuJoCo's ellipsoid model; with the
    # added-mass Coriolis and Munk terms, they must equal qfrc_fluid (1e-9 relative; observed 1e-15).
    m, d, veh = auv.mjmodel, mujoco.MjData(auv.mjmodel), auv.model
    prm = veh.prm.copy()
    prm[10:12] = 0.0  # weight and buoyancy are not fluid forces in MuJoCo
    MA, JA = veh.params["M_A"], veh.params["J_A"]
    for _ in range(50):
        p, R, v, w = _random_state()
        d.qpos[:], d.qvel[:] = SpatialLayout.to_generalized(p, R, v, w)
        mujoco.mj_forward(m, d)
        fv1, fv2 = veh.forces_v(prm, v, R)
        F = fv1 + fv2 @ w + np.cross(MA * v, w)
        T = veh.forces_w(prm, v, w, R) + np.cross(MA * v, v) + np.cross(JA * w, w)
        assert_allclose(np.concatenate((R @ F, T)), d.qfrc_fluid, rtol=0, atol=1e-9 * np.abs(d.qfrc_fluid).max())


def test_restoring_force_and_moment_match_mujoco(auv):
    m, d, veh = auv.mjmodel, mujoco.MjData(auv.mjmodel), auv.model
    prm = veh.prm
    for _ in range(20):
        p, R, _, _ = _random_state()
        d.qpos[:], d.qvel[:] = SpatialLayout.to_generalized(p, R, np.zeros(3), np.zeros(3))
        mujoco.mj_forward(m, d)
        mujoco_net = d.qfrc_gravcomp - d.qfrc_bias  # at rest the bias is gravity alone
        fv1, _ = veh.forces_v(prm, np.zeros(3), R)
        fw = veh.forces_w(prm, np.zeros(3), np.zeros(3), R)
        drag_free = veh.prm.copy()
        drag_free[10:12] = 0
        f_static = fv1 - veh.forces_v(drag_free, np.zeros(3), R)[0]  # the net weight alone
        assert_allclose(R @ f_static, mujoco_net[:3], atol=1e-8 * veh.params["W"])
        assert_allclose(fw - veh.forces_w(drag_free, np.zeros(3), np.zeros(3), R), mujoco_net[3:], atol=1e-8 * veh.params["W"])


def test_mujocos_fluid_force_is_affine_in_w(auv):
    # Assumption 1: f_v(v, w, R) = f_v1(v, R) + f_v2(v, R) w. Checked on MuJoCo's own qfrc_fluid (force part,
    # in body axes): its second difference in w vanishes; the torque may be anything.
    m, d = auv.mjmodel, mujoco.MjData(auv.mjmodel)

    def force(R, v, w):
        d.qpos[:], d.qvel[:] = SpatialLayout.to_generalized(np.zeros(3), R, v, w)
        mujoco.mj_forward(m, d)
        return R.T @ d.qfrc_fluid[:3]

    for _ in range(20):
        _, R, v, w1 = _random_state()
        w2 = rng.normal(size=3) * 0.3
        second = force(R, v, w1) + force(R, v, w2) - 2 * force(R, v, (w1 + w2) / 2)
        assert np.abs(second).max() < 1e-9 * np.abs(force(R, v, w1)).max()


@pytest.mark.physics
def test_helix_converges_forward_inside_the_certified_ball():
    result = simulate("auv_helix", "duration=150")
    err = position_error(result)
    late = result.column("t") >= 100
    # Synthesized for epsilon = 2 m, lambda = 0.2 /s: the bound allows 2 m; it settles at 0.744 m.
    assert err[late].max() < 1.0
    assert np.ptp(err[late]) < 1e-3  # settled: constant body-frame offset on the helix
    # Forward along the helix at its speed (2 pi 20 / 100 and 0.1 climb: 1.2606 m/s).
    assert_allclose(result.column("u")[late].mean(), 1.2606, rtol=0.01)
    # Roll is outside V3 (paper-notes A5): bounded by buoyancy and drag here, a few degrees.
    assert np.degrees(np.abs(result.column("roll"))).max() < 10
    assert result.max_abs_u2 <= 20000 + 1e-9  # within the MJCF's torque limits (it peaks at 16.4 kN m)


@pytest.mark.physics
def test_helix_with_an_unknown_current_stays_bounded():
    result = simulate("auv_helix_current", "duration=150")
    err = position_error(result)
    assert result.status == "ok"
    assert err[result.column("t") >= 100].max() < 1.5  # 0.2 m/s unmodelled current: bounded, ~0.7 m


@pytest.mark.physics
def test_setpoint_is_regulated():
    result = simulate("auv_setpoint", "duration=150")
    err = position_error(result)
    assert err[0] > 10 and err[-1] < 0.1  # 10.4 m away at the start; 0.062 m at the end
    assert np.abs(result.column("u")[-20:]).max() < 1e-2  # at rest


@pytest.mark.physics
def test_papers_verbatim_gains_diverge_on_this_vehicle():
    # k_e = 0.1, K_phi = K_z2 = I in SI for a 7.8 t AUV: the phi-z2 cross term B_b' M phi in (10) is ~1e7 N m,
    # a loop near 100 rad/s that a 5 ms zero-order hold cannot hold (paper-notes A7). Pinned so that a change
    # in behaviour is noticed.
    result = simulate("auv_helix_paper", "duration=5")
    assert result.status == "diverged"
    assert result.column("t")[-1] < 1.0


@pytest.mark.physics
def test_mujoco_plant_matches_the_nominal_model_as_ode_plant():
    # Matched model: the same law on MuJoCo (completed) and on the controller's own equations.
    a = simulate("auv_helix", "duration=20", plant="mujoco")
    b = simulate("auv_helix", "duration=20", plant="ode")
    pa = np.column_stack([a.column(c) for c in ("x", "y", "z")])
    pb = np.column_stack([b.column(c) for c in ("x", "y", "z")])
    # RK4 at 5 ms against DOP853 on a closed loop with fast transients: 1e-4 m (observed ~1e-6).
    assert np.abs(pa - pb).max() < 1e-4


@pytest.mark.physics
def test_native_added_mass_changes_the_transient_not_the_steady_state():
    # Native MuJoCo lacks M_A (v_b' + w x v_b) and J_A w' (plants/added_mass.py). On the helix at steady state
    # v_b' = w' = 0 in body axes, so the missing terms vanish: the plants differ only while the AUV manoeuvres.
    a = simulate("auv_helix", "duration=60")
    b = simulate("auv_helix", "duration=60", "physics.added_mass=native")
    ea, eb = position_error(a), position_error(b)
    assert np.abs(ea - eb).max() > 0.05  # the transient: the controller's M is wrong for native MuJoCo
    assert abs(ea[-1] - eb[-1]) < 1e-6  # the steady state: the same (observed 1e-9 m)


@pytest.mark.parametrize("name, extra, key, hint", [
    ("auv_helix", ["--set", "initial.quaternion=[1,0,0,0.1]"], "initial.quaternion", "unit quaternion"),
    ("auv_helix", ["--set", "initial.quaternion=[1,0,0,0]", "--set", "initial.euler=[0,0,0]"], "initial.quaternion",
     "not both"),
    ("auv_helix", ["--set", "initial.yaw=0.3"], "initial.yaw", "euler"),
    ("auv_helix_paper", ["--set", "controller.delta=[0,0,0]"], "controller.delta", "rank bound"),
    # The paper's rank bound m11 |delta1| > |a1| max|m11 - mjj| fails here at the start (a1 = 1.26 m/s).
    ("auv_helix_paper", ["--set", "controller.delta=[-0.3,0,0]"], "controller.delta", "m11 |delta1| > max|p_d'|"),
    ("auv_helix", ["--set", "physics.added_mass=partial"], "physics.added_mass", "native"),
    ("auv_helix", ["--set", "environment.current=[0.2,0]"], "environment.current", "3 numbers"),
    ("auv_helix", ["--set", "controller.h_form=section4"], "controller.h_form", "section5"),
    ("auv_helix_paper", ["--set", "controller.K_z2=[1,1,1]"], "controller.K_z2", "2x2"),
])
def test_bad_auv_input(tmp_path, capsys, name, extra, key, hint):
    code = main(["run", str(SCENARIOS / f"{name}.toml"), "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and key in err and hint in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_fluid_keys_are_refused_for_the_hovercraft(tmp_path, capsys):
    for extra in (["--set", "physics.added_mass=complete"], ["--set", "environment.current=[0.1,0,0]"]):
        code = main(["run", "hovercraft_unicycle", "--out", str(tmp_path / "o"), *extra])
        assert code == 2 and "fluid" in capsys.readouterr().err


def test_completion_on_a_layout_it_cannot_complete(tmp_path, capsys):
    xml = (vehicles.MODELS_DIR / "auv.xml").read_text().replace(
        'size="2.0 0.8 0.98" material="hull"', 'size="2.0 0.8 0.98" pos="0 0 0.2" material="hull"')
    f = tmp_path / "offset_hull.xml"
    f.write_text(xml)
    code = main(["run", str(SCENARIOS / "auv_helix.toml"), "--out", str(tmp_path / "o"), "--set", f'vehicle="{f}"'])
    err = capsys.readouterr().err
    assert code == 2 and "centred" in err and len(err.strip().splitlines()) == 1


def test_identified_diagonal_drag_is_mujocos_along_each_axis(auv):
    # Along a body axis MuJoCo's drag is exactly linear plus quadratic, so the fit must recover the
    # closed forms: lin = mu 3 pi D, quad = rho (A_proj C_blunt + C_slender (A_max - A_proj)).
    from mjtrack.identify import identify

    p = auv.model.params
    a, b, c = p["a"], p["b"], p["c"]
    D = 2 / 3 * (a + b + c)
    A_max = np.pi * a * c  # the two largest semi-axes
    coef = identify(auv.mjmodel)
    for axis, A_proj in (("u", np.pi * b * c), ("v", np.pi * c * a), ("w", np.pi * a * b)):
        assert_allclose(coef[f"{axis}_lin"], p["mu"] * 3 * np.pi * D, rtol=1e-9)
        assert_allclose(coef[f"{axis}_quad"], p["rho"] * (A_proj * p["C_blunt"] + p["C_slender"] * (A_max - A_proj)),
                        rtol=1e-9)


def test_identify_writes_coefficients_data_and_plot(tmp_path, capsys):
    import tomllib

    out = tmp_path / "id"
    assert main(["identify", "auv", "--out", str(out)]) == 0
    coef = tomllib.loads((out / "coefficients.toml").read_text())
    assert set(coef) == {f"{a}_{k}" for a in "uvwpqr" for k in ("lin", "quad")}
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"
    assert len((out / "towing.csv").read_text().splitlines()) == 42
    assert main(["identify", "hovercraft", "--out", str(tmp_path / "h")]) == 2
    assert "no fluid" in capsys.readouterr().err


@pytest.mark.physics
def test_diagonal_hydrodynamics_is_a_bounded_mismatch_case():
    matched = simulate("auv_helix", "duration=150")
    mismatched = simulate("auv_helix", "duration=150", "controller.model.hydrodynamics=diagonal")
    e0, e1 = position_error(matched)[-1], position_error(mismatched)[-1]
    # No Kutta or Magnus lift and no coupling in the controller's model: the offset moves (0.74 -> 0.88 m)
    # but stays bounded (Theorem 1 is silent on model error).
    assert e1 < 1.5 and abs(e1 - e0) > 0.05


@pytest.mark.parametrize("name, value, hint", [("auv_helix", "fossen", "mujoco, diagonal"),
                                               ("hovercraft_unicycle", "diagonal", "fluid")])
def test_bad_hydrodynamics_choice(tmp_path, capsys, name, value, hint):
    code = main(["run", name, "--out", str(tmp_path / "o"), "--set", f"controller.model.hydrodynamics={value}"])
    err = capsys.readouterr().err
    assert code == 2 and "controller.model.hydrodynamics" in err and hint in err


@pytest.mark.physics
def test_opposite_sign_of_delta_tracks_the_helix_backwards():
    # paper-notes A1: delta = M^-1 delta_paper has delta1 < 0 and drives forward (previous tests); the other
    # reading, delta = -M^-1 delta_paper, converges too, but with the AUV going astern along the helix.
    result = simulate("auv_helix", "duration=100", "controller.delta=[1.2073,0,0]")
    late = result.column("t") >= 60
    assert_allclose(result.column("u")[late].mean(), -1.2606, rtol=0.01)


@pytest.mark.physics
def test_magnus_lift_makes_a_small_delta_lose_rank_at_rest():
    # paper-notes A6: with p_d' = 0 the printed B is nonsingular for any delta1 != 0, but MuJoCo's Magnus
    # lift puts v into B: det B = 0 at surge u = m11 delta1 / (C_M rho V) = -0.059 m/s for delta1 = -0.05.
    result = simulate("auv_setpoint", "controller.delta=[-0.05,0,0]", "duration=60")
    assert result.status == "diverged" and "singular" in result.message
