"""The AUV: its nominal model against MuJoCo, the shipped scenarios on MuJoCo, and its bad inputs."""

import json

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import vehicles
from mjtrack.cli import main
from mjtrack.support.geometry import quat_to_rot
from mjtrack.plants.base import SpatialLayout

from conftest import SCENARIOS, build, position_error, run_cli, simulate, summary_of
from test_docs import check_results_row

T_LITERAL_5MS = 0.035  # where the c = 1 run at 5 ms stops (measured; docs/paper-notes.md A7)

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


@pytest.mark.physics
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


def _offset(name, *overrides):
    """The predicted steady offset |e| on the helix: the 3-D relative equilibrium (mjtrack.verdict.analysis)."""
    from mjtrack.verdict.analysis import helix_relative_equilibrium

    eq = helix_relative_equilibrium(build(name, *overrides))
    assert eq["residual"] < 1e-9
    return eq["error"]


@pytest.mark.physics
def test_helix_converges_forward_onto_its_predicted_offset():
    result = simulate("auv_helix", "duration=150")
    err = position_error(result)
    late = result.column("t") >= 100
    # The relative equilibrium on the helix: inputs are constant in the body frame there, so the 5 ms hold
    # changes nothing and MuJoCo must land on it. Its transient decays at least at lambda / 2 = 0.1 /s (the
    # synthesized rate of V3), so after 150 s a 15 m start leaves 15 exp(-15) = 5e-6 m; RK4's error is
    # ~1e-11 m (test_auv_physics). Observed: 1e-13 m.
    predicted = _offset("auv_helix")
    assert abs(err[-1] - predicted) < 1e-5
    assert predicted < 2.0  # inside the certified epsilon = 2 m
    assert np.ptp(err[late]) < 1e-3  # settled: constant body-frame offset on the helix
    # Forward along the helix at its speed (2 pi 20 / 100 and 0.1 climb: 1.2606 m/s).
    assert_allclose(result.column("u")[late].mean(), 1.2606, rtol=0.01)
    # Roll is outside V3 (paper-notes A5): bounded by buoyancy and drag here, a few degrees.
    assert np.degrees(np.abs(result.column("roll"))).max() < 10
    # Section 5's u2 leaves -D_w z2 as damping, so the transient asks for more torque than (10) would
    # (23.2 kN m unsaturated): it saturates at the MJCF's 20 kN m limit and still lands on the equilibrium.
    assert_allclose(result.max_abs_u2, 20000.0, rtol=1e-12)


@pytest.mark.physics
def test_helix_with_an_unknown_current_matches_the_ode_plant_with_that_current():
    # The current breaks the helix's symmetry, so there is no relative equilibrium to predict; the independent
    # prediction is the paper's equations with the same current (the fluid sees v - R' current, as MuJoCo's
    # wind does). RK4 at 5 ms against DOP853 on the closed loop: 1e-4 m, as the current-free case below.
    a = simulate("auv_helix_current", "duration=60")
    b = simulate("auv_helix_current", "duration=60", plant="ode")
    pa = np.column_stack([a.column(c) for c in ("x", "y", "z")])
    pb = np.column_stack([b.column(c) for c in ("x", "y", "z")])
    assert a.status == b.status == "ok"
    assert np.abs(pa - pb).max() < 1e-4
    # Without the current in the ODE the two part by 0.37 m, three orders above the agreement: the test can tell.
    c = simulate("auv_helix_current", "duration=60", "environment.current=[0,0,0]", plant="ode")
    assert np.abs(pa - np.column_stack([c.column(k) for k in ("x", "y", "z")])).max() > 0.1


@pytest.mark.physics
def test_setpoint_is_regulated_onto_its_fixed_point():
    from mjtrack.verdict.analysis import setpoint_equilibrium

    result = simulate("auv_setpoint", "duration=150")
    err = position_error(result)
    assert err[0] > 10  # 10.4 m away at the start
    # The fixed point of the closed loop at the set point (found by a root solve started from the run's end):
    # the AUV hangs nose-up on its thruster against the 322 N net weight. The slowest mode decays at about
    # 0.05 /s here, so after 150 s a 10 m start leaves ~5e-3 m; 1e-2 m bounds it.
    nq = sum(c.startswith("qpos_") for c in result.columns)
    qpos = np.array([result.column(f"qpos_{i}")[-1] for i in range(nq)])
    eq = setpoint_equilibrium(build("auv_setpoint"), qpos)
    assert eq["residual"] < 1e-9
    assert abs(err[-1] - eq["error"]) < 1e-2
    assert np.abs(result.column("u")[-20:]).max() < 1e-2  # at rest


@pytest.mark.physics
def test_papers_gains_read_as_k_e_0_1_m_settle_on_the_predicted_offset():
    # auv_helix_paper: k_e = 0.1 m, K_phi = K_z2 = I, c = m (paper-notes A7). A clean run on MuJoCo at the
    # shipped 5 ms step. Its slowest mode decays at 0.029 /s (measured: the gap to the equilibrium shrinks
    # 18x per 100 s, from 2.5e-3 m at 200 s), so 600 s leave 2e-8 m; 1e-6 m bounds it.
    result = simulate("auv_helix_paper", "duration=600")
    assert result.status == "ok", result.message
    predicted = _offset("auv_helix_paper")
    assert abs(predicted - 11.9565) < 1e-4  # the figure in README and paper-notes A7
    assert abs(position_error(result)[-1] - predicted) < 1e-6


@pytest.mark.physics
def test_papers_literal_gains_blow_up_a_5_ms_hold_first():
    # auv_helix_paper_literal (c = 1): the phi-z2 cross term B_b' M phi is ~1e7 N m; at 5 ms the sampled loop
    # grows without bound while B is well-conditioned, and MuJoCo then resets a huge control. Pinned: the
    # time (within two steps) and the cause, so that any broken law that merely diverges does not pass.
    result = simulate("auv_helix_paper_literal", "duration=20")
    assert result.status == "diverged"
    assert "MuJoCo warned" in result.message and "CTRL" in result.message
    assert "sampled loop blew up" in result.message  # V3 grew 20x in one step with B well-conditioned
    assert abs(result.column("t")[-1] - T_LITERAL_5MS) <= 0.010


@pytest.mark.physics
def test_a_diverged_runs_headline_is_the_last_valid_step(tmp_path, capsys):
    # The headline gave the error of the state MuJoCo reset to after its warning, not the run's own.
    import csv

    out = tmp_path / "o"
    code, stdout, err = run_cli(["run", "auv_helix_paper_literal", "--out", str(out), "--set", "duration=20",
                                 "--no-figures", "--quiet"], capsys)
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and "MuJoCo warned" in summary["message"] and summary["final_is_last_valid_step"]
    with open(out / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    e = [float(np.linalg.norm([float(r[f"e_{a}"]) for a in "xyz"])) for r in rows[-2:]]
    assert summary["final_position_error_m"] == e[0] != e[1]  # the row before the warning's, exactly
    assert summary["final"]["time"] == float(rows[-2]["t"]) < float(rows[-1]["t"])
    assert f"error {e[0]:.4g} m at the last valid step (t = {float(rows[-2]['t']):.4g} s" in stdout, stdout


@pytest.mark.physics
def test_papers_literal_gains_hold_in_continuous_time():
    # The same law with no hold (--plant continuous, the setting of the paper's own simulation) runs its 400 s
    # and settles on its own relative equilibrium, with torques near 1e8 N m in the transient (paper-notes A7).
    # The same slow mode as above leaves ~1e-5 m at 400 s (observed 9.6e-6 m): 1e-4 m bounds it.
    result = simulate("auv_helix_paper_literal", plant="continuous")
    assert not check_results_row("auv_helix_paper_literal", summary_of("auv_helix_paper_literal", result, "continuous"))
    assert result.status == "ok", result.message
    assert abs(position_error(result)[-1] - _offset("auv_helix_paper_literal")) < 1e-4
    assert 5e7 < result.max_abs_u2 < 2e8  # 9.7e7 N m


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
    xml = (vehicles.models_dir() / "auv.xml").read_text().replace(
        'size="2.0 0.8 0.98" material="hull"', 'size="2.0 0.8 0.98" pos="0 0 0.2" material="hull"')
    f = tmp_path / "offset_hull.xml"
    f.write_text(xml)
    code = main(["run", str(SCENARIOS / "auv_helix.toml"), "--out", str(tmp_path / "o"), "--set", f'vehicle="{f}"'])
    err = capsys.readouterr().err
    assert code == 2 and "centred" in err and len(err.strip().splitlines()) == 1


def test_identified_diagonal_drag_is_mujocos_along_each_axis(auv):
    # Along a body axis MuJoCo's drag is exactly linear plus quadratic, so the fit must recover the
    # closed forms: lin = mu 3 pi D, quad = rho (A_proj C_blunt + C_slender (A_max - A_proj)).
    from mjtrack.vehicles.identify import identify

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
    mismatched = simulate("auv_helix", "duration=300", "controller.model.hydrodynamics=diagonal")
    e0, e1 = position_error(matched)[-1], position_error(mismatched)[-1]
    # No Kutta or Magnus lift and no coupling in the controller's model. With Section 5's u2 the angular
    # drag the controller mis-models is left acting as damping, so the offset hardly moves: 0.7443 ->
    # 0.7429 m (it moved to 0.89 m when u2 cancelled all of f_w). The prediction with the mismatched law
    # (the relative equilibrium solved with the diagonal model in the law, the true one in the plant) is
    # the independent check; the mismatched loop settles more slowly (2.3e-5 m off at 150 s), so 300 s.
    predicted = _offset("auv_helix", "controller.model.hydrodynamics=diagonal")
    assert abs(e1 - predicted) < 1e-5 and abs(e1 - e0) > 1e-3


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
    setup = build("auv_setpoint")
    p = setup.vehicle.model.params
    m11 = setup.vehicle.model.M[0, 0]
    u_singular = m11 * -0.05 / (p["C_magnus"] * p["rho"] * 4 / 3 * np.pi * p["a"] * p["b"] * p["c"])
    assert abs(u_singular + 0.059) < 1e-3
    result = simulate("auv_setpoint", "controller.delta=[-0.05,0,0]", "duration=60")
    assert result.status == "diverged" and "Assumption 2 fails" in result.message
    assert "rank loss came first" in result.message  # not the sampled loop: B was already near-singular
    # It loses rank where the surge speed reaches the singular one (to the 0.1 % that the log's last row,
    # one control step after the rank test, allows), at t = 18.17 s (31.85 s with Section 3's u2). Both moved
    # (from 28.49 s and 26.8 s) when the first step's alpha-dot at rest was corrected (the mjMINVAL floor,
    # test_law_identities.py -k at_rest): a 4 % torque change at t = 0 drifts the surge along a flat valley.
    assert abs(result.column("u")[-1] - u_singular) < 1e-3 * abs(u_singular)
    assert abs(result.column("t")[-1] - 18.17) < 0.01
