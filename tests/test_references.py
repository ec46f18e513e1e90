"""Every reference's derivatives against finite differences, and the scenario contract."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack.errors import ConfigError
from mjtrack.control.references import Helix, Lissajous, Setpoint, Unicycle, Waypoints, from_config

CASES = [
    Unicycle(2, speed=0.2, turn_rate=0.1, pose=[0.3, -0.2, 0.5]),
    Unicycle(2, speed=0.4, turn_rate=0.0, pose=[0.0, 0.0, 1.0]),
    Unicycle(3, speed=0.2, turn_rate=-0.3, pose=[0.0, 1.0, 0.0]),
    Helix(3, radius=20.0, period=100.0, climb_rate=0.1, center=[1.0, 2.0, 3.0]),
    Helix(2, radius=1.5, period=30.0),
    Setpoint(2, [1.0, -2.0]),
    Lissajous(2, amplitude=[1.0, 0.5], frequency=[0.2, 0.4], phase=[0.0, 0.3], center=[0.1, 0.2]),
    Waypoints(2, points=[[0, 0], [1, 0.5], [2, -0.5], [3, 0]], times=[0, 5, 12, 20]),
    Waypoints(3, points=[[0, 0, 0], [1, 2, -1]], times=[0, 10]),
]


@pytest.mark.parametrize("ref", CASES, ids=lambda r: f"{r.kind}-{r.dim}d")
def test_derivatives_match_central_differences(ref):
    # A 4th-order central difference with h = 1e-3 s has truncation error ~h^4 |p^(5)|,
    # far below the 1e-7 relative tolerance for these smooth curves.
    h = 1e-3
    for t in np.linspace(0.7, 18.3, 9):
        for k in range(3):
            fd = (-ref(t + 2 * h)[k] + 8 * ref(t + h)[k] - 8 * ref(t - h)[k] + ref(t - 2 * h)[k]) / (12 * h)
            scale = max(1.0, np.abs(ref(t)[k + 1]).max())
            assert_allclose(fd, ref(t)[k + 1], atol=1e-7 * scale, err_msg=f"derivative {k + 1} at t={t}")


@pytest.mark.parametrize("ref", CASES, ids=lambda r: f"{r.kind}-{r.dim}d")
def test_one_call_is_the_tables_row_bit_for_bit(ref):
    # The continuous-time plant calls a reference at single times, the sampled loop reads its table: a
    # run on either must see the same p_d, so the scalar path (ClosedForm) may not differ in one bit.
    times = np.linspace(0.0, 250.0, 2001)
    table = ref.table(times)
    assert table.shape == (len(times), 4, ref.dim)
    for i in range(0, len(times), 7):
        assert np.array_equal(ref(times[i]), table[i]), times[i]


def test_unicycle_is_the_virtual_vehicle():
    ref = Unicycle(2, speed=0.2, turn_rate=0.1, pose=[0.0, 0.0, 0.0])
    for t in (0.0, 3.0, 40.0):
        theta = 0.1 * t
        assert_allclose(ref(t)[1], 0.2 * np.array([np.cos(theta), np.sin(theta)]), atol=1e-15)
    # A full turn closes the circle of radius u_d / w_d = 2 m.
    assert_allclose(ref(2 * np.pi / 0.1)[0], [0.0, 0.0], atol=1e-12)
    assert_allclose(ref(np.pi / 0.1)[0], [0.0, 4.0], atol=1e-12)


def test_helix_is_the_papers_curve():
    ref = Helix(3, radius=20.0, period=100.0, climb_rate=0.1)
    assert_allclose(ref(25.0)[0], [0.0, 20.0, 2.5], atol=1e-12)


def test_waypoints_interpolate_start_and_stop_at_rest_and_hold():
    pts = [[0, 0], [1, 0.5], [2, -0.5]]
    ref = Waypoints(2, pts, [0, 4, 10])
    for p, t in zip(pts, [0, 4, 10]):
        assert_allclose(ref(t)[0], p, atol=1e-12)
    assert_allclose(ref(1e-9)[1:3], 0.0, atol=1e-6)
    assert_allclose(ref(20.0)[0], pts[-1])
    assert_allclose(ref(20.0)[1:], 0.0)


@pytest.mark.parametrize("table, dim, key", [
    ({"type": "setpoint", "position": [1.0]}, 2, "reference.position"),
    ({"type": "setpoint", "position": [1.0, 2.0]}, 3, "reference.position"),
    ({"type": "helix", "radius": -1.0, "period": 10.0}, 3, "reference.radius"),
    ({"type": "helix", "radius": 1.0, "period": 10.0, "climb_rate": 0.1}, 2, "reference.climb_rate"),
    ({"type": "unicycle", "speed": 0.2}, 2, "reference.turn_rate"),
    ({"type": "unicycle", "speed": 0.2, "turn_rate": 0.1, "pose": [0, 0]}, 2, "reference.pose"),
    ({"type": "unicycle", "speed": 0.2, "turn_rate": 0.1, "sped": 1}, 2, "reference.sped"),
    ({"type": "waypoints", "points": [[0, 0]], "times": [0]}, 2, "reference.points"),
    ({"type": "waypoints", "points": [[0, 0], [1, 1]], "times": [1, 1]}, 2, "reference.times"),
    ({"type": "spiral"}, 2, "reference.type"),
    ({"type": "lissajous", "amplitude": [1, 1], "frequency": [1, "fast"]}, 2, "reference.frequency"),
])
def test_bad_reference_tables_name_the_key(table, dim, key):
    with pytest.raises(ConfigError) as exc:
        from_config(table, dim)
    assert exc.value.key == key
    assert "\n" not in str(exc.value)
