"""The controller protocol (mjtrack.control.protocol): a user's class by target, the look-ahead baseline, errors by key."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from conftest import ROOT, build, run_cli, simulate
from mjtrack.sim import runner
from mjtrack.errors import ConfigError

DATA = ROOT / "tests" / "data"


@pytest.fixture
def user_module(monkeypatch):
    monkeypatch.syspath_prepend(str(DATA))


def _user_scenario(tmp_path, *controller_lines: str) -> str:
    """hovercraft_unicycle_lookahead with its [controller] tables replaced by ``controller_lines``."""
    text = (ROOT / "scenarios" / "hovercraft_unicycle_lookahead.toml").read_text()
    head, rest = text.split("[controller]", 1)
    tail = rest[rest.index("[reference]"):]
    f = tmp_path / "user.toml"
    f.write_text(head + "[controller]\n" + "\n".join(controller_lines) + "\n\n" + tail)
    return str(f)


class _WithoutKernel:
    """``ctl`` without its ``kernel``: Python evaluates it at every control step (``calls`` counts them)."""

    def __init__(self, ctl):
        self.ctl, self.calls = ctl, 0

    def reset(self):
        self.ctl.reset()

    def compute(self, *a):
        self.calls += 1
        return type(self.ctl).compute(self.ctl, *a)


@pytest.mark.physics
def test_the_look_ahead_point_tracks_the_reference_exactly():
    # mjtrack/control/lookahead.py: with the nominal model equal to the MJCF's, h = p + b R e1 obeys
    # e'' + kd e' + kp e = 0 but for the zero-order hold. Measured on MuJoCo (1 ms, RK4): |h - p_d| is
    # 5e-7 m at 20 s, 9e-9 at 30 s, 9e-11 at 40 s (100x per 10 s: the heading-sway internal mode leaks
    # in through the hold), 3e-12 at 50 s and 3e-13 by 100 s. 1e-9 m from 60 s on would catch a wrong
    # sign or a dropped term of h'', each worth more than 1e-3 m.
    res = simulate("hovercraft_unicycle_lookahead", "duration=70")
    assert res.status == "ok"
    b = 0.2
    p = np.column_stack([res.column("x"), res.column("y")])
    p_d = np.column_stack([res.column("x_d"), res.column("y_d")])
    yaw = res.column("yaw")
    h = p + b * np.column_stack([np.cos(yaw), np.sin(yaw)])
    t = res.column("t")
    late = t >= 60
    assert np.linalg.norm(h - p_d, axis=1)[late].max() < 1e-9
    # the method's price: the centre of mass settles b behind p_d (Siciliano et al. 2009, Ch. 11)
    assert_allclose(np.linalg.norm(p - p_d, axis=1)[late], b, atol=1e-9)


@pytest.mark.physics
def test_a_users_controller_by_target(user_module, tmp_path):
    from mjtrack.inputs import scenario

    # In mjtrack's own process (isolation = "none"), so that the calls can be counted here.
    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:Constant"', 'isolation = "none"')
    setup = scenario.build(scenario.load(path, ["duration=0.5", "controller.params.u1=0.3",
                                                "controller.params.u2=0.01", "output.log_rate=100"]))
    ctl = setup.controller
    res = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert res.status == "ok" and ctl.resets == 1 and ctl.calls == 501  # every step, t = 0 .. 0.5 s
    assert_allclose(res.column("u1"), 0.3) and assert_allclose(res.column("u2_0"), 0.01)
    assert np.isnan(res.column("V3")).all() and res.theorem1 is None  # Theorem 1 is the paper's law's claim
    Ainv = setup.controller_model.actuators.commands(np.eye(2))
    ctrl = np.column_stack([res.column("ctrl_fan_s"), res.column("ctrl_fan_p")])
    assert_allclose(ctrl, np.tile(Ainv @ [0.3, 0.01], (len(ctrl), 1)))


@pytest.mark.physics
def test_an_isolated_controller_gives_the_same_run_bit_for_bit_and_leaves_no_process(user_module, tmp_path):
    # The default for type "python" is a forked child per run (mjtrack/control/isolate.py): only where it runs
    # changes, and the child is gone when the run returns.
    import os

    from mjtrack.inputs import scenario
    from mjtrack.control.isolate import Isolated

    def run(isolation):
        path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:Cheat"', f'isolation = "{isolation}"')
        setup = scenario.build(scenario.load(path, ["duration=0.5", "controller.params.u1=0.3"]))
        return setup, runner.run(setup, runner.make_plant(setup, "mujoco"))

    (inside, a), (alone, b) = run("process"), run("none")
    assert isinstance(inside.controller, Isolated) and not isinstance(alone.controller, Isolated)
    assert a.status == b.status == "ok" and a.columns == b.columns
    assert a.log.shape[0] == 26 and np.array_equal(a.log, b.log, equal_nan=True)  # 0 .. 0.5 s at 50 Hz
    assert open(f"/proc/{os.getpid()}/task/{os.getpid()}/children").read().split() == []


def test_isolation_is_checked_and_is_for_python_controllers_only(user_module, tmp_path):
    from mjtrack.inputs import scenario

    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:Constant"', 'isolation = "thread"')
    with pytest.raises(ConfigError, match="controller.isolation: expected one of process, none, got 'thread'"):
        scenario.build(scenario.load(path))
    with pytest.raises(ConfigError, match='controller.isolation: applies to type "python" only'):
        build("hovercraft_unicycle_lookahead", 'controller.isolation="none"')


@pytest.mark.parametrize("lines, key, text", [
    (['target = "no_such_module:X"'], "controller.target", "cannot import"),
    (['target = "ctl_example:Missing"'], "controller.target", "has no 'Missing'"),
    (['target = "ctl_example:NoCompute"'], "controller.target", "does not satisfy the controller protocol"),
    (['target = "ctl_example"'], "controller.target", "package.module:ClassName"),
    # a relative module was a TypeError traceback, a module raising at import any exception's
    (['target = ".probectl:Zero"'], "controller.target", "package.module:ClassName"),
    (['target = "ctl_import_raises:X"'], "controller.target", "raised RuntimeError: no licence file"),
    (['target = "ctl_example:Constant"', "params = { thrust = 1 }"], "controller.params", "refused its parameters"),
    ([], "controller.target", "required"),
])
def test_a_bad_target_is_a_one_line_error(user_module, tmp_path, capsys, lines, key, text):
    args = ["run", _user_scenario(tmp_path, 'type = "python"', *lines), "--out", str(tmp_path / "o")]
    code, _, err = run_cli(args, capsys)
    assert code == 2 and err.startswith(f"mjtrack: error: {key}") and text in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_the_law_keys_do_not_apply_to_another_controller():
    with pytest.raises(ConfigError, match="controller.ke.*does not apply"):
        build("hovercraft_unicycle_lookahead", "controller.ke=0.4")
    with pytest.raises(ConfigError, match="controller.params.b"):
        build("hovercraft_unicycle_lookahead", "controller.params.b=-0.1")
    with pytest.raises(ConfigError, match="controller.type: lookahead is for planar vehicles; this one is 3-D"):
        # every other key valid for the AUV: the controller is built (and checks the vehicle) last
        build("hovercraft_unicycle_lookahead", 'vehicle="auv"', 'reference={type="setpoint", position=[1, 2, 3]}',
              "initial={position=[0, 0, 0]}")


@pytest.mark.physics
def test_a_controller_that_raises_at_once_is_a_run_that_ends_in_error(user_module, tmp_path, capsys):
    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:Raises"')
    code, _, err = run_cli(["run", path, "--out", str(tmp_path / "o"), "--set", "duration=1.0"], capsys)
    assert code == 1 and "raised ValueError at t = 0.000 s: the user's bug" in err
    assert len(err.strip().splitlines()) == 1
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "error"


@pytest.mark.physics
@pytest.mark.parametrize("kind", ["ValueError", "SystemExit", "KeyboardInterrupt"])
def test_a_controller_that_fails_mid_run_keeps_what_was_simulated(user_module, tmp_path, capsys, kind):
    # Before: SystemExit(0) exited 0 with nothing written, KeyboardInterrupt exited 130, and a ValueError
    # after 501 simulated steps exited 2 ("bad input, nothing simulated"). Now each is the run's status
    # "error" with the exception's one line, the 0.5 s simulated kept, exit 1.
    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:RaisesLater"',
                          f'params = {{ kind = "{kind}" }}')
    out = tmp_path / "o"
    code, stdout, err = run_cli(["run", path, "--out", str(out), "--set", "duration=2.0", "--no-figures"], capsys)
    assert code == 1, err
    assert f"raised {kind} at t = 0.500 s" in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "error" and f"raised {kind}" in summary["message"]
    assert summary["final"]["time"] == pytest.approx(0.5)  # the partial log, up to the failing step
    assert "error" in stdout


@pytest.mark.physics
def test_a_controller_cannot_fake_the_error_by_writing_into_what_it_is_handed(user_module, tmp_path):
    # It gets copies: writing p into the reference (and zeros into p) changes nothing the runner measures.
    from mjtrack.inputs import scenario

    def run(target):
        path = _user_scenario(tmp_path, 'type = "python"', f'target = "ctl_example:{target}"')
        setup = scenario.build(scenario.load(path, ["duration=1.0"]))
        return runner.run(setup, runner.make_plant(setup, "mujoco"))

    honest, cheat = run("Constant"), run("Cheat")
    assert cheat.status == "ok" and cheat.max_position_error > 1.0
    assert_allclose(cheat.max_position_error, honest.max_position_error, rtol=0, atol=0)
    assert_allclose(cheat.position_error(), honest.position_error(), rtol=0, atol=0)


@pytest.mark.parametrize("target, text", [
    ("BadInit", "ctl_example:BadInit raised RuntimeError when built: no licence"),
    ("BadReset", "BadReset.reset raised KeyError: 'state'"),
    ("BadCheck", "BadCheck.check raised TypeError: cannot read the model"),
    ("not_a_class", "ctl_example:not_a_class is not a class (a function)"),
])
def test_a_controller_that_fails_before_the_run_is_one_line_and_exit_2(user_module, tmp_path, capsys, target,
                                                                          text):
    marker = tmp_path / "ran"
    lines = [f'target = "ctl_example:{target}"']
    if target == "not_a_class":  # a function named as the controller must never run
        lines.append(f'params = {{ command = "touch {marker}" }}')
    path = _user_scenario(tmp_path, 'type = "python"', *lines)
    code, _, err = run_cli(["run", path, "--out", str(tmp_path / "o"), "--set", "duration=0.5"], capsys)
    assert code == 2 and text in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists() and not marker.exists()


def test_nothing_of_a_users_module_runs_before_the_other_keys_validate(user_module, tmp_path, capfd, monkeypatch):
    monkeypatch.delitem(__import__("sys").modules, "ctl_import_marker", raising=False)
    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_import_marker:Constant"')
    code, _, err = run_cli(["run", path, "--out", str(tmp_path / "o"), "--set", "initial.position=[1.0]"], capfd)
    assert code == 2 and "initial.position" in err and "imported" not in err
    # the same scenario, valid: the module is imported (so the check above could fail)
    code, _, err = run_cli(["run", path, "--out", str(tmp_path / "o"), "--set", "duration=0.01"], capfd)
    assert code == 0 and "ctl_import_marker: imported" in err, err


@pytest.mark.physics
def test_a_controller_that_returns_words_ends_the_run_in_error(user_module, tmp_path, capsys):
    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_example:Words"')
    code, _, err = run_cli(["run", path, "--out", str(tmp_path / "o"), "--set", "duration=0.5"], capsys)
    assert code == 1 and "returned list at t = 0.000 s, not numbers" in err and len(err.strip().splitlines()) == 1


@pytest.mark.physics
def test_compare_runs_each_controller_as_run_does(tmp_path, capsys):
    import json

    out = tmp_path / "cmp"
    code, stdout, _ = run_cli(["compare", "hovercraft_unicycle", "--controllers", "aguiar-hespanha,lookahead",
                               "--out", str(out), "--set", "duration=3", "--no-figures"], capsys)
    assert code == 0 and "lookahead: ok" in stdout
    record = json.loads((out / "comparison.json").read_text())
    assert list(record["controllers"]) == ["aguiar-hespanha", "lookahead"]
    # each run directory is what `mjtrack run` writes for that controller on the same case
    alone = tmp_path / "alone"
    assert run_cli(["run", "hovercraft_unicycle", "--out", str(alone), "--set", "duration=3", "--no-figures",
                    "--quiet"], capsys)[0] == 0
    assert (out / "aguiar-hespanha" / "log.csv").read_text() == (alone / "log.csv").read_text()
    summary = json.loads((out / "lookahead" / "summary.json").read_text())
    assert record["controllers"]["lookahead"]["final_position_error_m"] == summary["final_position_error_m"]
    # Theorem 1's verdict is the law's: in comparison.json as in its summary, null for the baseline
    law = json.loads((out / "aguiar-hespanha" / "summary.json").read_text())
    assert record["controllers"]["aguiar-hespanha"]["theorem1"] == law["theorem1"] and law["theorem1"]["holds"]
    assert record["controllers"]["lookahead"]["theorem1"] is None
    assert 'type = "lookahead"' in (out / "lookahead" / "scenario.toml").read_text()


@pytest.mark.parametrize("names, text", [
    ("aguiar-hespanha,pid", "got 'pid'"),
    ("lookahead,lookahead", "distinct"),
    ("aguiar-hespanha,geometric-se3", "geometric-se3: geometric-se3 needs u1 a thrust along body z"),
])
def test_compare_refuses_a_controller_it_cannot_run(tmp_path, capsys, names, text):
    code, _, err = run_cli(["compare", "hovercraft_unicycle", "--controllers", names, "--out",
                            str(tmp_path / "cmp")], capsys)
    assert code == 2 and err.startswith("mjtrack: error: --controllers") and text in err
    assert len(err.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_the_paper_law_cannot_join_a_comparison_without_its_gains(tmp_path, capsys):
    code, _, err = run_cli(["compare", "hovercraft_unicycle_lookahead", "--controllers", "lookahead,aguiar-hespanha",
                            "--out", str(tmp_path / "cmp")], capsys)
    assert code == 2 and "needs the scenario's own gains" in err


@pytest.mark.physics
def test_the_geometric_controller_converges_to_its_drag_offset():
    # Lee, Leok and McClamroch (2010) prove exponential convergence for the exact model. The quadrotor's
    # Stokes drag d v is left out of the law, so the error settles where m (e'' + kv e' + kx e) = -d v
    # balances on the helix (angular rate w = 2 pi / T): |e| = d |v_d| / (m |kx - w^2 + i kv w|)
    # = 8.1 mm. MuJoCo gives 8.0 mm from t = 2 s (1.5 % below: the climb's share differs); 5 % bounds
    # that, and a missing w_d (a 0.29 s attitude lag, measured: it rings at 0.1-0.27 m for 6 s) fails.
    res = simulate("quadrotor_helix_geometric", "duration=12")
    assert res.status == "ok"
    setup = build("quadrotor_helix_geometric")
    m, d = setup.controller_model.M[0, 0], setup.controller_model.prm[2]
    w = 2 * np.pi / 10.0
    predicted = d * np.hypot(w * 1.0, 0.05) / (m * abs(16.0 - w**2 + 1j * 5.6 * w))
    err = res.position_error()
    late = res.column("t") >= 4.0
    assert_allclose(err[late], predicted, rtol=0.05)


def test_the_geometric_controller_wants_a_quadrotor():
    with pytest.raises(ConfigError, match="controller.type: geometric-se3 needs u1 a thrust along body z"):
        build("quadrotor_helix_geometric", 'vehicle="hovercraft"', 'reference={type="setpoint", position=[1, 2]}',
              "initial={position=[0, 0]}")


def _path_errors(res: runner.Result) -> np.ndarray:
    """p - p_d in world axes (rows t, columns x, y, z)."""
    return np.column_stack([res.column(a) - res.column(f"{a}_d") for a in "xyz"])


@pytest.mark.physics
def test_line_of_sight_guidance_converges_exponentially_on_a_straight_line():
    # mjtrack/control/los.py: on a straight line, with exact heading, LOS's cross-track error obeys
    # e' = -U e / sqrt(e^2 + Delta^2), uniformly semiglobally exponentially stable (Fossen and Pettersen
    # 2014), and the speed law does the same for the along-track error. The line runs along x at depth 0,
    # so (x, y, z) - p_d are (along, cross, vertical). Measured on MuJoCo (5 ms, RK4) over 100-200 s:
    # log-slopes -0.041 (along), -0.044 (cross), -0.066 (vertical) per second, steady from 60 s; the
    # slowest are the yaw PID's integral pole, near omega_n / 10 = 0.05 /s, and the speed loop's. -0.03 /s
    # each bounds them with room, and a steady offset fails it (regulating the surge u instead of the
    # speed left 5 mm, slope 0). After 180 s the errors are at most 4.8e-4, 5.5e-4 and 8.2e-6 m.
    res = simulate("auv_line_los")
    assert res.status == "ok"
    t, err = res.column("t"), np.abs(_path_errors(res))
    window = (t >= 100) & (t <= 200)
    slopes = [np.polyfit(t[window], np.log(err[window, i]), 1)[0] for i in range(3)]
    assert max(slopes) < -0.03, slopes
    assert err[t >= 180].max() < 2e-3


@pytest.mark.physics
def test_line_of_sight_guidance_follows_the_helix_closely():
    # On a curved path LOS claims a small offset, not zero. The helix (r = 20 m, 1.26 m/s, climbing)
    # from the paper's start: measured |p - p_d| = 0.68 m at 50 s, 3.3e-2 at 100 s, 1.1e-3 at 150 s,
    # 7.4e-4 at 200 s and 4.0e-4 from 350 s, where it has settled. 1 mm from 350 s on and 0.1 m at 100 s
    # bound it; a loop with a wrong sign or a dropped rate feedforward leaves centimetres or diverges.
    res = simulate("auv_helix_los")
    assert res.status == "ok"
    t, e = res.column("t"), res.position_error()
    assert e[t >= 350].max() < 1e-3 and e[np.searchsorted(t, 100.0)] < 0.1
    assert abs(res.column("roll")).max() < 0.05  # roll, unactuated, stays within 3 degrees


def test_the_path_frame_of_a_helix_is_analytic():
    from mjtrack.control import los
    from mjtrack.control.references import Helix

    r, T, climb = 20.0, 100.0, 0.1
    ref = Helix(3, r, T, climb)
    w = 2 * np.pi / T
    for t in (0.0, 13.0, 61.0):
        R_p, pi_h, pi_v, pi_h_dot, pi_v_dot = los.path_frame(ref(t), np.zeros(3))
        assert_allclose(R_p.T @ R_p, np.eye(3), atol=1e-15)
        assert_allclose(np.linalg.det(R_p), 1.0)
        assert_allclose(R_p[:, 0], ref(t)[1] / np.linalg.norm(ref(t)[1]), atol=1e-15)
        assert_allclose([pi_h_dot, pi_v_dot, pi_v], [w, 0.0, np.arctan2(climb, r * w)], atol=1e-15)
        assert_allclose(R_p[2, 1], 0.0, atol=1e-15)  # the cross-track axis is horizontal
    # a still reference: the line of sight points from p at p_d (pure pursuit)
    R_p, *_ = los.path_frame(np.array([[3.0, 4.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]), np.zeros(3))
    assert_allclose(R_p[:, 0], [0.6, 0.8, 0.0])


def test_the_pitch_loop_places_its_poles_over_the_hulls_restoring_moment():
    # The buoyancy B at r_B = (0, 0, z_B) restores pitch with k = B z_B; pole placement takes it off Kp.
    from mjtrack.control.los import LosPid

    model = build("auv_helix_los").controller_model
    B, z_B, J_yy = model.params["B"], model.params["r_B"][2], model.J[1, 1]
    ctl = LosPid(pitch_bandwidth=1.5)
    gains = ctl.gains(model, 1.26)
    assert_allclose(gains[1, 0], J_yy * 1.5**2 - B * z_B, rtol=1e-6)
    assert_allclose(gains[1, 2], 0.15 * gains[1, 0])
    with pytest.raises(ConfigError, match=r"controller.params.pitch_bandwidth: .* above 1.10\d rad/s"):
        build("auv_helix_los", "controller.params.pitch_bandwidth=0.5")


@pytest.mark.parametrize("override, text", [
    ("controller.params.lookahead=0", r"controller.params.lookahead: expected a positive number, got 0.0"),
    ('controller.params.yaw_bandwidth="fast"', "controller.params.yaw_bandwidth: expected a finite number, got 'fast'"),
    ("controller.params.horizon=3", "controller.params: mjtrack.control.los:LosPid refused its parameters"),
])
def test_line_of_sight_parameters_are_checked_by_name(override, text):
    with pytest.raises(ConfigError, match=text):
        build("auv_helix_los", override)


def test_line_of_sight_wants_surge_pitch_and_yaw():
    with pytest.raises(ConfigError, match="controller.type: los-pid needs u1 a surge force"):
        build("auv_helix_los", 'vehicle="quadrotor"', 'physics={timestep=0.001, integrator="rk4"}')


@pytest.mark.physics
@pytest.mark.parametrize("name", ["hovercraft_unicycle", "auv_helix"])
def test_the_paper_law_and_open_loop_are_implementations_of_the_protocol(name):
    # The runner runs both without calling Python (the compiled law, the held commands). Run through
    # the protocol instead, at every control step from Python, they must give the same trajectory.
    import dataclasses

    from mjtrack.inputs import scenario
    from mjtrack.control import protocol

    setup = build(name, "duration=4")
    assert protocol.satisfies(setup.law)
    slow = dataclasses.replace(setup, law=None, certificate=None, controller=setup.law)
    fast_run, slow_run = (runner.run(s, runner.make_plant(s, "mujoco")) for s in (setup, slow))
    axes = [a for a in "xyz" if f"e_{a}" in fast_run.columns]
    for col in axes:  # the same commands, so the same bits
        assert np.array_equal(slow_run.column(col), fast_run.column(col)), col
    for col in ("u1", "u2_0"):  # logged as A clip(A^-1 u) from Python: the round trip may move the last bit
        assert_allclose(slow_run.column(col), fast_run.column(col), rtol=1e-12, atol=1e-12)

    raw = scenario.load(ROOT / "scenarios" / f"{name}.toml", ["duration=4"])
    commands = [0.5 * c for c in setup.vehicle.mjmodel.actuator_ctrlrange[:, 1]]
    raw["controller"] = {"type": "open-loop", "commands": commands}
    held = scenario.build(raw)
    through = dataclasses.replace(held, commands=None, controller=protocol.OpenLoop(commands))
    a, b = (runner.run(s, runner.make_plant(s, "mujoco")) for s in (held, through))
    for col in axes:
        assert np.array_equal(b.column(col), a.column(col)), col


@pytest.mark.physics
@pytest.mark.parametrize("name, overrides", [
    ("hovercraft_unicycle_lookahead", ("duration=4",)),
    ("quadrotor_helix_geometric", ("duration=2",)),
    ("auv_helix_los", ("duration=4",)),
    # noise and a delay take the loop's other branches around the baseline
    ("auv_helix_los", ("duration=2", "disturbance.sensor_noise={position=0.01, velocity=0.01, seed=3}",
                       "disturbance.input_delay=0.02")),
])
def test_a_shipped_baseline_runs_in_the_compiled_loop_as_from_python(name, overrides):
    # The loop evaluates a shipped baseline itself (mjtrack.control.compiled): it must not call Python,
    # and through the protocol instead (Python calling the same compiled law at every control step) it
    # must give the same trajectory, bit for bit: the same law on the same states.
    import dataclasses

    setup = build(name, *overrides)
    python_calls = []
    ctl = setup.controller
    ctl.compute = lambda *a: python_calls.append(1) or type(ctl).compute(ctl, *a)
    fast = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert not python_calls  # the loop never came back to Python for it
    plain = _WithoutKernel(ctl)
    slow_setup = dataclasses.replace(setup, controller=plain)
    slow = runner.run(slow_setup, runner.make_plant(slow_setup, "mujoco"))
    assert plain.calls == fast.steps // setup.control_every + 1
    assert fast.status == slow.status == "ok" and fast.steps == slow.steps
    for col in fast.columns:  # the same commands (loop.command on both paths), so the same states and inputs
        if col != "t":
            assert np.array_equal(fast.column(col), slow.column(col), equal_nan=True), col


@pytest.mark.physics
def test_a_users_numba_controller_runs_in_the_compiled_loop_as_from_python(user_module, tmp_path):
    # docs/controllers.md's example (tests/data/ctl_compiled.py): the loop is compiled with its step and
    # never calls Python; through the protocol, from Python, the same step gives the same run bit for bit,
    # and in its own process (isolation "process", the default) too.
    import dataclasses

    from mjtrack.inputs import scenario

    runs = {}
    for isolation in ("none", "process"):
        path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_compiled:Pursuit"',
                              f'isolation = "{isolation}"')
        setup = scenario.build(scenario.load(path, ["duration=2"]))
        runs[isolation] = runner.run(setup, runner.make_plant(setup, "mujoco"))
    setup = scenario.build(scenario.load(path, ["duration=2", 'controller.isolation="none"']))
    ctl = setup.controller
    python_calls = []
    ctl.compute = lambda *a: python_calls.append(1) or type(ctl).compute(ctl, *a)
    fast = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert not python_calls and ctl.X[0] == fast.steps // setup.control_every + 1  # every call in the loop

    slow_setup = dataclasses.replace(setup, controller=_WithoutKernel(ctl))
    slow = runner.run(slow_setup, runner.make_plant(slow_setup, "mujoco"))
    assert fast.status == slow.status == runs["process"].status == "ok"
    for other in (slow, runs["none"], runs["process"]):
        assert np.array_equal(fast.log, other.log, equal_nan=True)
    # a pursuit that holds its gap to the moving reference: 1.02 m at the start, at most 1.06 m over these 2 s
    assert fast.position_error().max() < 1.2


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_a_users_kernel_must_name_a_compiled_step(user_module, tmp_path, isolation):
    # Checked when the scenario is built, before anything is simulated: the build calls kernel() (in the
    # checking child, for "process"), whose module is part of the controller's identity.
    from mjtrack.inputs import scenario

    path = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_compiled:NoStep"', f'isolation = "{isolation}"')
    with pytest.raises(ConfigError, match=r"controller.target: NoStep.kernel names the module 'math', which has no "
                                          r"numba-compiled step"):
        scenario.build(scenario.load(path, ["duration=0.01"]))


@pytest.mark.physics
@pytest.mark.parametrize("target, text", [
    ("ThreeInputs", r"the controller ThreeInputs's compiled step returned other than the 2 inputs \[u1, u2\] at "
                    r"t = 0.000 s"),
    ("Divides", r"the controller Divides's compiled step raised ZeroDivisionError at or after t = 0.000 s: "),
])
def test_a_users_compiled_step_that_fails_ends_the_run_as_an_error(user_module, tmp_path, target, text):
    # As the protocol's own checks end a Python controller's run: status error, the message names it,
    # the log keeps what was simulated, and nothing escapes as a traceback.
    from mjtrack.inputs import scenario

    path = _user_scenario(tmp_path, 'type = "python"', f'target = "ctl_compiled:{target}"', 'isolation = "none"')
    setup = scenario.build(scenario.load(path, ["duration=0.5"]))
    res = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert res.status == "error" and re.match(text, res.message), res.message
    assert len(res.log) >= 1


@pytest.mark.physics
@pytest.mark.parametrize("target", ["ctl_compiled:Infinite", "ctl_example:AnswersInf"])
@pytest.mark.parametrize("isolation", ["none", "process"])
def test_a_users_answer_of_inf_ends_the_run_as_diverged_there(user_module, tmp_path, target, isolation):
    # The loop's health sum holds the compiled step's answer itself, not only the commands: under actuator
    # limits the clip turns an infinite answer into a bound, the commands stay finite, and the run would be
    # "ok". Here it ends in the step the infinity is answered (t = 0.051 s), compiled or in Python, in
    # mjtrack's process or in a child (a Python answer of inf ran "ok", clipped).
    from mjtrack.inputs import scenario

    path = _user_scenario(tmp_path, 'type = "python"', f'target = "{target}"', f'isolation = "{isolation}"')
    setup = scenario.build(scenario.load(path, ["duration=0.5", "physics.actuator_limits=true"]))
    res = runner.run(setup, runner.make_plant(setup, "mujoco"))
    assert res.status == "diverged" and res.message.startswith("non-finite state at t = 0.051 s"), res.message


@pytest.mark.physics  # on a cold cache the user's loop compiles here: about a minute on these machines
def test_a_campaigns_warm_up_compiles_the_loop_with_a_users_compiled_step(tmp_path):
    # It compiled the law's loop instead (the controller set aside), so each worker's first sample compiled
    # the user's, about a minute inside its own timeout_s (a timeout row), and the executor's hard limit
    # could kill it there. Compiling the user's step calls the user's code, so a child does it, into
    # numba's cache on disk (the step is cache=True): the sample's own child then loads it, and does not
    # compile; mjtrack's process compiles only its own loop.
    import subprocess
    import sys

    user = _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_compiled:Pursuit"')
    camp = tmp_path / "c.toml"
    camp.write_text('name = "u"\nscenario = "user.toml"\nsamples = 1\n[set]\nduration = 1.0\n')
    code = ("import sys; from mjtrack.studies import campaign; from mjtrack.inputs import scenario; from mjtrack.sim import runner; from mjtrack.studies.campaign.execute import warm_up\n"
            "camp = campaign.load(sys.argv[1]); warm_up(camp)\n"
            "setup = scenario.build(scenario.load(sys.argv[2], ['duration=0.1']))\n"
            "r = runner.run(setup, runner.make_plant(setup, 'mujoco'))\n"
            "print(r.status, r.compiled, 'user' not in sys.modules and 'ctl_compiled' not in sys.modules)")
    env = {**__import__("os").environ, "PYTHONPATH": f"{ROOT}:{DATA}"}
    got = subprocess.run([sys.executable, "-c", code, str(camp), user], env=env, capture_output=True, text=True,
                         timeout=900)
    assert got.returncode == 0, got.stderr
    assert got.stdout.split() == ["ok", "False", "True"], got.stdout

def test_a_campaign_of_a_kernel_without_a_compiled_step_is_one_line_naming_the_users_class(user_module, tmp_path,
                                                                                          capsys):
    # The warm-up compiles the samples' loop with the user's step, so a kernel that names no compiled step
    # ends the campaign at its start; the line names the user's class, not the Isolated wrapper around it.
    import os

    _user_scenario(tmp_path, 'type = "python"', 'target = "ctl_compiled:NoStep"')  # isolation "process"
    camp = tmp_path / "c.toml"
    camp.write_text('name = "u"\nscenario = "user.toml"\nsamples = 2\n[set]\nduration = 0.5\n')
    code, _, err = run_cli(["campaign", str(camp), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "controller.target: NoStep.kernel names the module 'math'" in err, err
    assert not os.path.exists(tmp_path / "o")

def test_compare_help_names_every_shipped_baseline():
    from mjtrack.cli import _parser
    from mjtrack.control.protocol import BUILTIN

    compare = _parser()._subparsers._group_actions[0].choices["compare"]
    text = next(a.help for a in compare._actions if a.dest == "controllers")
    assert all(name in text for name in BUILTIN), text


class _Answers:
    def __init__(self, u):
        self.u = u

    def compute(self, t, p, R, v, w, ref, model):
        return self.u


@settings(max_examples=60, deadline=None)
@given(dtype=st.sampled_from(["float64", "float32", "int64", "uint8", "complex128", "bool", "U3", "S3", "object"]),
       values=st.lists(st.integers(0, 5), min_size=2, max_size=2), as_list=st.booleans())
def test_an_answer_is_taken_only_as_real_numbers(dtype, values, as_list):
    # pass 21: np.array([1+2j, 0j]) was taken as u = [1, 0], and ["1", "2"] as [1, 2]; each run was "ok"
    from types import SimpleNamespace

    from mjtrack.control import protocol
    from mjtrack.errors import ControllerFailure

    u = np.array(values).astype(dtype)
    if dtype == "complex128":
        u = u + 1j
    given_u = u.tolist() if as_list else u
    state = SimpleNamespace(p=np.zeros(2), R=np.eye(2), v=np.zeros(2), w=np.zeros(1))
    real = dtype in ("float64", "float32", "int64", "uint8", "object")  # an object array of Python ints is real
    try:
        got = protocol.evaluate(_Answers(given_u), 0.0, state, np.zeros(6), None, 2)
    except ControllerFailure as exc:
        assert not real, exc
        assert "not numbers" in str(exc) or "not real numbers" in str(exc)
    else:
        assert real and got.dtype == float
        assert_allclose(got, np.array(values, dtype=float))


def test_an_answer_of_python_ints_past_int64_is_real_and_past_float_overflows():
    from types import SimpleNamespace

    from mjtrack.control import protocol
    from mjtrack.errors import ControllerFailure

    state = SimpleNamespace(p=np.zeros(2), R=np.eye(2), v=np.zeros(2), w=np.zeros(1))
    assert_allclose(protocol.evaluate(_Answers([2 ** 70, 1]), 0.0, state, np.zeros(6), None, 2), [2.0 ** 70, 1.0])
    with pytest.raises(ControllerFailure, match="OverflowError"):
        protocol.evaluate(_Answers([10 ** 400, 1]), 0.0, state, np.zeros(6), None, 2)
