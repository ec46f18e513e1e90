"""Sensor noise and input delay: validated like every key, seeded, and doing exactly what they say."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from mjtrack.inputs import scenario
from mjtrack.plants.disturbance import InputDelay, SensorNoise
from mjtrack.errors import ConfigError
from mjtrack.support.geometry import quat_to_rot

from conftest import SCENARIOS, build, simulate

SHORT = ("duration=0.5", "output.log_rate=1000.0")


@pytest.mark.parametrize("override, key", [
    ("disturbance.wind=1.0", "disturbance.wind"),
    ("disturbance.sensor_noise.heading=0.1", "disturbance.sensor_noise.heading"),
    ("disturbance.sensor_noise.position=-0.1", "disturbance.sensor_noise.position"),
    ("disturbance.sensor_noise.velocity=nan", "disturbance.sensor_noise.velocity"),
    ("disturbance.sensor_noise.seed=-3", "disturbance.sensor_noise.seed"),
    ("disturbance.sensor_noise.seed=1.5", "disturbance.sensor_noise.seed"),
    ("disturbance.sensor_noise=0.1", "disturbance.sensor_noise"),
    ("disturbance.input_delay=0.0005", "disturbance.input_delay"),   # half a 1 ms step
    ("disturbance.input_delay=-0.01", "disturbance.input_delay"),
    ("disturbance.input_delay='soon'", "disturbance.input_delay"),
])
def test_bad_disturbances_name_their_key(override, key):
    with pytest.raises(ConfigError) as err:
        build("hovercraft_unicycle", override)
    assert str(err.value).startswith(key + ":")


def test_open_loop_takes_no_disturbance():
    raw = scenario.load(SCENARIOS / "hovercraft_unicycle.toml", ["disturbance.input_delay=0.01"])
    raw["controller"] = {"type": "open-loop", "commands": [1.0, 1.0]}
    with pytest.raises(ConfigError, match="disturbance: does not apply to the open-loop controller"):
        scenario.build(raw)


def test_planar_noise_has_the_stated_standard_deviations():
    sig = dict(position=0.02, attitude=0.01, velocity=0.05, angular_velocity=0.03)
    n = SensorNoise(**sig, seed=3)
    qpos, qvel = np.array([1.0, 2.0, 0.3]), np.array([0.1, -0.2, 0.05])
    draws = [n.measure(qpos, qvel, 2) for _ in range(20000)]
    dp = np.array([d[0] - qpos for d in draws])
    dv = np.array([d[1] - qvel for d in draws])
    # 20000 draws: the sample std is within 1.5 % of sigma at 3 standard errors (1/sqrt(2N) = 0.5 %)
    assert_allclose(dp.std(axis=0), [0.02, 0.02, 0.01], rtol=0.015)
    assert_allclose(dv.std(axis=0), [0.05, 0.05, 0.03], rtol=0.015)
    assert np.abs(dp.mean(axis=0)).max() < 3 * 0.02 / np.sqrt(20000) * 1.5


def test_spatial_attitude_noise_is_a_small_body_rotation():
    n = SensorNoise(attitude=0.01, seed=4)
    q = np.array([np.cos(0.4), np.sin(0.4), 0.0, 0.0])
    R = quat_to_rot(q)
    angles = []
    for _ in range(5000):
        qp, _ = n.measure(np.concatenate(([1.0, 2.0, 3.0], q)), np.zeros(6), 3)
        assert abs(np.linalg.norm(qp[3:7]) - 1.0) < 1e-12
        dR = R.T @ quat_to_rot(qp[3:7])  # R exp(S(sigma n)): the error is in the body frame
        angles.append(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    # |sigma n| for n ~ N(0, I3): RMS angle sigma sqrt(3), within 2 % at 5000 draws
    assert_allclose(np.sqrt(np.mean(np.square(angles))), 0.01 * np.sqrt(3), rtol=0.02)


@pytest.mark.physics
def test_the_delay_line_releases_each_command_after_its_delay():
    d = InputDelay(3)
    ctrl = np.zeros(1)
    seen = []
    for k in range(8):
        d.push(k, np.array([float(k + 1)]))
        d.release(k, ctrl)
        seen.append(ctrl[0])
    assert seen == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


@pytest.mark.physics
def test_a_delayed_command_is_the_one_computed_that_long_before():
    res = simulate("hovercraft_unicycle", *SHORT, "disturbance.input_delay=0.01")
    setup = build("hovercraft_unicycle")
    Ainv = setup.controller_model.actuators.commands(np.eye(2))
    u = np.column_stack([res.column("u1"), res.column("u2_0")])
    ctrl = np.column_stack([res.column(c) for c in res.columns if c.startswith("ctrl_")])
    assert_array_equal(ctrl[:10], 0.0)  # nothing has arrived in the first 10 ms
    assert_allclose(ctrl[10:], u[:-10] @ Ainv.T, rtol=1e-14, atol=1e-14)


@pytest.mark.physics
def test_noise_is_seeded_and_zero_noise_changes_nothing():
    base = simulate("hovercraft_unicycle", *SHORT)
    zero = simulate("hovercraft_unicycle", *SHORT, "disturbance.sensor_noise.position=0.0",
                    "disturbance.input_delay=0.0")
    assert_array_equal(base.log, zero.log)
    a, b, c = (simulate("hovercraft_unicycle", *SHORT, "disturbance.sensor_noise.position=0.01",
                        f"disturbance.sensor_noise.seed={s}") for s in (1, 1, 2))
    assert_array_equal(a.log, b.log)
    assert not np.array_equal(a.log, c.log)
    # the bound is on the true error: the logged e is true, the law read a noisy one
    assert a.theorem1["error_bound"]["holds"] and a.theorem1["decay"]["holds"]
