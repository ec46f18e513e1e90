"""The Gymnasium environment (mjtrack.envs): the checker, the same physics as the runner, frames, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from numpy.testing import assert_allclose

from conftest import build, needs_gl, simulate
from mjtrack.errors import ConfigError

gym = pytest.importorskip("gymnasium", reason='the optional extra "gym" is not installed')
from gymnasium.utils.env_checker import check_env  # noqa: E402

from mjtrack.envs import ENV_ID, TrackingEnv  # noqa: E402


# The checker advises a [-1, 1] action Box and finite observation bounds; the actions here are the
# actuators' physical ranges and the errors are unbounded, by design (gymnasium.wrappers.RescaleAction).
@pytest.mark.filterwarnings("ignore:.*(symmetric and normalized|infinity).*:UserWarning")
@pytest.mark.parametrize("name", ["hovercraft_unicycle", "auv_helix", "quadrotor_helix"])
def test_the_environment_passes_gymnasiums_checker(name):
    env = gym.make(f"mjtrack.envs:{ENV_ID}", scenario=name, start_spread=1.0)
    check_env(env.unwrapped, skip_render_check=True)
    lo, hi = env.unwrapped.setup.vehicle.mjmodel.actuator_ctrlrange.T
    assert_allclose(env.action_space.low, lo) and assert_allclose(env.action_space.high, hi)
    obs, info = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    assert np.array_equal(obs, again) and info["t"] == 0.0
    assert len(env.unwrapped.observation_names) == obs.shape[0]


@pytest.mark.parametrize("name, extra", [("hovercraft_unicycle_lookahead", {}),
                                         ("hovercraft_unicycle_lookahead", {"controller.rate": 100.0}),
                                         ("auv_helix_los", {})])
def test_a_controller_in_the_agents_seat_reproduces_the_runner_bit_for_bit(name, extra):
    # The runner steps MuJoCo from compiled code (the added-mass completion as a C callback); the
    # environment steps it from Python. With the same controller and commands clipped to the same
    # ranges, the two trajectories must be identical, the AUV's completion and a held input included.
    overrides = {"duration": 3.0, "physics.actuator_limits": True, **extra}
    setup = build(name, *(f"{k}={str(v).lower()}" for k, v in overrides.items()))
    rate = 1.0 / (setup.control_every * setup.timestep)
    res = simulate(name, *(f"{k}={str(v).lower()}" for k, v in overrides.items()), f"output.log_rate={rate}")
    env = TrackingEnv(name, set=overrides)
    ctl, model, acts = setup.controller, setup.controller_model, setup.controller_model.actuators
    ctl.reset()
    env.reset(seed=0)
    positions, rewards = [env.plant.state().p.copy()], []
    truncated = False
    while not truncated:
        k = env._k
        s = env.plant.state()
        u = ctl.compute(k * setup.timestep, s.p, s.R, s.v, s.w, env._reference(), model)
        c = acts.commands(u)
        _, reward, terminated, truncated, info = env.step(c)
        assert not terminated and info["status"] == "ok"
        positions.append(info["p"])
        c = np.clip(c, env.action_space.low, env.action_space.high)
        scale = np.maximum(-env.action_space.low, env.action_space.high)
        rewards.append(reward + env.effort_weight * np.sum((c / scale) ** 2))  # -||p - p_d|| alone
    logged = np.column_stack([res.column(a) for a in "xyz"[:model.dim]])
    assert res.status == "ok" and len(logged) == len(positions)
    assert np.array_equal(np.array(positions), logged)
    assert_allclose(-np.array(rewards), res.position_error()[1:], rtol=1e-12)


def test_a_diverging_run_terminates_with_the_runners_reason():
    env = TrackingEnv("hovercraft_unicycle", set={"limits.max_position_error": 1.0}, start_spread=0.0)
    env.reset(seed=0)
    for _ in range(10_000):
        _, reward, terminated, truncated, info = env.step(env.action_space.high)
        if terminated or truncated:
            break
    assert terminated and not truncated and info["status"] == "diverged"
    assert "exceeds limits.max_position_error = 1 m" in info["message"] and reward == -1.0


def test_in_a_vector_of_environments_each_judges_its_own_warnings():
    # MuJoCo's warning handler is process-wide: a NaN action in env 0 used to end the healthy env 1 as
    # "diverged" too. Each environment now judges the warnings raised while it stepped.
    envs = gym.vector.SyncVectorEnv([lambda: TrackingEnv("hovercraft_unicycle") for _ in range(2)],
                                    autoreset_mode=gym.vector.AutoresetMode.DISABLED)
    envs.reset(seed=1)
    action = np.zeros(envs.action_space.shape)
    action[0] = np.nan
    _, _, terminated, _, info = envs.step(action)
    assert terminated.tolist() == [True, False], info["status"]
    assert list(info["status"]) == ["diverged", "ok"] and "MuJoCo warned" in info["message"][0]
    envs.close()


@needs_gl
@pytest.mark.filterwarnings("ignore:.*(symmetric and normalized|infinity).*:UserWarning")
def test_rgb_array_frames_are_what_the_video_draws():
    env = TrackingEnv("hovercraft_unicycle", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.step(np.zeros(2))
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()
    made = gym.make(ENV_ID, scenario="hovercraft_unicycle", render_mode="rgb_array", width=64, height=48)
    check_env(made.unwrapped)  # made, so that the checker also tries the other render modes
    made.close()


@pytest.mark.parametrize("kwargs, text", [
    (dict(effort_weight=-1.0), "effort_weight: expected a number >= 0"),
    (dict(start_spread="far"), "start_spread: expected a number >= 0"),
    (dict(render_mode="human"), "render_mode: expected None or 'rgb_array'"),
    (dict(set={"disturbance.input_delay": 0.01}), "disturbance.input_delay: TrackingEnv observes the true state"),
    (dict(set={"controller.ke": -1.0}), "controller.ke"),
    (dict(camera="nope"), "camera: expected one of .*track"),  # pass 13: refused only at the first render()
])
def test_bad_arguments_are_config_errors_by_name(kwargs, text):
    with pytest.raises(ConfigError, match=text):
        TrackingEnv("hovercraft_unicycle", **kwargs)


@pytest.mark.parametrize("width, height", [(100000, 100000), (0, 240), (320, 10**400), (320.5, 240), (True, 240),
                                           ("320", 240)])
def test_a_frame_size_out_of_range_is_refused_before_mujoco_allocates_it(width, height):
    # 100000 x 100000 was a FatalError of MuJoCo's GL context, which ends the process
    key = "width" if width != 320 else "height"
    with pytest.raises(ConfigError, match=f"^{key}: expected a whole number in \\[16, 7680\\]"):
        TrackingEnv("hovercraft_unicycle", render_mode="rgb_array", width=width, height=height)


@settings(max_examples=6, deadline=None)
@given(duration=st.floats(0.0101, 0.06), rate=st.sampled_from([100.0, 200.0, 1000.0]))  # a period within the run
def test_an_episode_ends_where_mjtrack_run_ends(duration, rate):
    """Truncation at the runner's last physics step, not at a whole number of actions (pass 13: 0.015 s at
    100 Hz truncated at 0.02 s, 0.025 s at 0.02 s)."""
    import mjtrack

    over = {"duration": duration, "controller.rate": rate}
    env = TrackingEnv("hovercraft_unicycle", set=over)
    env.reset(seed=0)
    truncated = False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        assert not terminated
    run = mjtrack.run("hovercraft_unicycle", set=over)
    assert info["t"] == run.result.log[-1, 0]


@settings(max_examples=6, deadline=None)
@given(at=st.integers(1, 2999))
def test_the_error_limit_is_checked_between_actions(at):
    """With zero thrust the hovercraft stays where it starts, so the first physics step past the limit is
    known from the reference alone; at 1 Hz the episode must end there, not at the next action (pass 13:
    the limit passed at 30.085 s and the episode ran on, "ok", to 40 s)."""
    from mjtrack import load_scenario

    setup = load_scenario("hovercraft_unicycle").setup()
    ts = np.arange(0, 3001) * setup.timestep
    err = np.linalg.norm(setup.reference.table(ts)[:, 0] - setup.qpos0[:2], axis=1)
    limit = float(np.nextafter(err[at], -np.inf))
    assume(err[0] <= limit)  # a limit the start already passes ends the episode at its first step
    first = int(np.argmax(err > limit))
    env = TrackingEnv("hovercraft_unicycle", set={"duration": 3.0, "controller.rate": 1.0,
                                                  "limits.max_position_error": limit})
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and info["status"] == "diverged"
    assert info["t"] == first * setup.timestep
