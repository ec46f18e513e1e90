"""The nominal hovercraft model comes from the MJCF, and only from it."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjtrack import vehicles
from mjtrack.errors import ConfigError


@pytest.fixture(scope="module")
def hover():
    return vehicles.load("hovercraft").model


def test_parameters_are_the_papers(hover):
    # Section 5.1: m = 5.5 kg, J = 0.047 kg m^2, d_v = 4.5, d_w = 0.41, l = 0.123 m.
    assert hover.params == {"m": 5.5, "J": 0.047, "d_v": 4.5, "d_w": 0.41}
    assert_allclose(hover.lever_arm, 0.123, rtol=1e-12)
    assert_allclose(hover.M, 5.5 * np.eye(2))


def test_actuator_map_is_the_papers(hover):
    # u1 = F_s + F_p, u2 = l (F_s - F_p), and its inverse (F_s, F_p) = ((u1 + u2/l)/2, (u1 - u2/l)/2).
    Fs, Fp, l = 1.3, -0.4, 0.123
    assert_allclose(hover.actuators.inputs(np.array([Fs, Fp])), [Fs + Fp, l * (Fs - Fp)], rtol=1e-14)
    u1, u2 = 0.7, 0.05
    assert_allclose(hover.actuators.commands(np.array([u1, u2])), [(u1 + u2 / l) / 2, (u1 - u2 / l) / 2], rtol=1e-14)


def test_mismatch_scales_the_controllers_copy_only(hover):
    heavy = hover.perturbed(mass_scale=1.2, damping_scale=0.5)
    assert_allclose(heavy.M, 6.6 * np.eye(2))
    assert heavy.params["d_v"] == 2.25 and heavy.params["d_w"] == 0.205
    assert hover.params["m"] == 5.5  # the original is untouched
    with pytest.raises(ConfigError, match="controller.model.mass"):
        hover.perturbed(mass=1.2)
    with pytest.raises(ConfigError, match="positive"):
        hover.perturbed(mass_scale=-1.0)


def test_parameters_follow_the_compiled_mjcf(tmp_path):
    # Whatever MuJoCo compiles is the truth; here the mass comes from the geom.
    xml = (vehicles.models_dir() / "hovercraft.xml").read_text().replace('mass="5.5"', 'mass="7.0"')
    f = tmp_path / "heavy.xml"
    f.write_text(xml)
    assert vehicles.load(str(f)).model.params["m"] == 7.0


@pytest.mark.parametrize("edit, message", [
    (('<text name="mjtrack.vehicle" data="hovercraft"/>', ""), "declares no mjtrack.vehicle: name its type"),
    (('data="hovercraft"', 'data="zeppelin"'), "zeppelin"),
    (('<site name="fan_s" pos="-0.1 -0.123 0"/>', '<site name="fan_s" pos="-0.1 -0.123 0" euler="0 0 0.3"/>'), "outside span"),
])
def test_mjcf_outside_the_class_is_refused(tmp_path, edit, message):
    xml = (vehicles.models_dir() / "hovercraft.xml").read_text().replace(*edit)
    f = tmp_path / "bad.xml"
    f.write_text(xml)
    with pytest.raises(ConfigError, match=message):
        vehicles.load(str(f))


def test_missing_vehicle_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="hovercraft"):
        vehicles.load("zeppelin")


def _cross(a, b):
    """a x b in the plane's convention (paper-notes N2): planar vectors lie in z = 0, rates along z."""
    pad = (lambda x: np.array([0.0, 0.0, x[0]]) if len(x) == 1 else np.append(x, 0.0) if len(x) == 2 else x)
    return np.cross(pad(a), pad(b))


@pytest.mark.parametrize("name", ["hovercraft", "auv", "quadrotor", "ship"])
def test_the_compiled_2a_2b_are_the_papers_equations_as_numpy_writes_them(name):
    # vehicles.equations writes (2a)-(2b) in scalars for the law's hot path; here they are np.cross and
    # np.linalg.solve, sharing only the vehicle's forces. M^-1 is precomputed there and solved for here:
    # the two differ by a few ulps times cond(M) (< 10 for every vehicle), so 1e-13 relative bounds it.
    from mjtrack.support import specialise

    model = vehicles.load(name).model
    eq = specialise.for_vehicle(specialise.EQUATIONS, model)
    M, J, n = model.M, model.J, model.dim
    rng = np.random.default_rng(11)
    for _ in range(10):
        v, w = rng.normal(size=n), rng.normal(size=J.shape[0])
        R = np.linalg.qr(rng.normal(size=(n, n)))[0]
        R *= np.linalg.det(R)  # a rotation, det +1 (n = 2 and 3 both)
        u1 = rng.normal() * 5
        fv1, fv2 = model.f_v1(v, R), model.f_v2(v, R)
        rhs = -_cross(w, M @ v)[:n] + fv1 + fv2 @ w + model.g1 * u1
        expected_v = np.linalg.solve(M, rhs)
        got_v = eq.v_dot_with(M, model.inverse("M"), model.g1, v, w, fv1, fv2, u1)
        assert_allclose(got_v, expected_v, rtol=1e-13, atol=1e-13 * np.abs(expected_v).max())
        moment = -_cross(v, M @ v) - _cross(w, J @ w)
        expected_w = (moment[2:] if n == 2 else moment) + model.f_w(v, w, R)
        got_w = eq.torque_drift(model.prm, M, J, v, w, R)
        assert_allclose(got_w, expected_w, rtol=1e-13, atol=1e-13 * np.abs(expected_w).max())
        assert_allclose(eq.v_dot(model.prm, M, model.inverse("M"), model.g1, v, w, R, u1), got_v, rtol=0, atol=0)
