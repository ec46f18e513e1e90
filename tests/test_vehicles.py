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
