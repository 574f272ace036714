"""ThermalField: nearest-updraft rule, mass balance, drift, validation."""
import numpy as np
import pytest

from thermaltrack.errors import ConfigurationError
from thermaltrack.models.allen import allen_updraft
from thermaltrack.models.field import ThermalField

CENTRES = [(k * 1000 / 6, k * 1000 / 6) for k in range(1, 6)]


def reference_field(**kw):
    return ThermalField(CENTRES, zi_m=1401.0, wstar_mps=2.56, area_m=(0.0, 1000.0, 0.0, 1000.0), **kw)


def test_reference_values_through_field():
    f = reference_field()
    c = np.array(CENTRES[1])
    e = c[0] + np.array([0.0, 20.0, 40.0, 60.0, 80.0])
    w = f.vertical_wind(e, np.full(5, c[1]), 280.0)
    np.testing.assert_allclose(w, [2.738949, 2.578788, 1.826045, 0.726850, 0.033634], atol=1e-5)
    assert float(f.vertical_wind(900.0, 100.0, 280.0)) == pytest.approx(-0.128256, abs=1e-5)


def test_nearest_updraft_only():
    f = reference_field()
    # A point 30 m from updraft 3: same value as a lone updraft at 30 m (no superposition).
    w = float(f.vertical_wind(500.0 + 30.0, 500.0, 280.0))
    ref = float(allen_updraft(30.0, 280.0, 1401.0, 2.56, n_updrafts=5, area_m2=1e6))
    assert w == pytest.approx(ref, rel=1e-12)
    idx, d = f.nearest(530.0, 500.0)
    assert int(idx) == 2 and float(d) == pytest.approx(30.0)


def _net_and_up_flux(f, z):
    g = np.arange(0.5, 1000.0, 1.0)  # 1 m cells: the core (r1 ~ 10 m) is resolved
    e, n = np.meshgrid(g, g)
    w = f.vertical_wind(e, n, z)
    return w.sum(), w[w > 0].sum()


@pytest.mark.parametrize("z", [150.0, 280.0, 450.0, 650.0])
def test_mass_balance_over_area(z):
    # The sink is sized so that it carries the flux of the *trapezoid* updrafts (At wbar, eq. 21);
    # the bell shape is Allen's fit to that trapezoid, so the balance holds only to the fit:
    # below 0.5 zi (no downdraft ring) the net flux stays within 10 % of the updraft flux.
    net, up = _net_and_up_flux(reference_field(), z)
    assert up > 0
    assert abs(net) < 0.10 * up
    # ...whereas without the sink the net flux is all updraft.
    net0, up0 = _net_and_up_flux(reference_field(sink=False), z)
    assert net0 == pytest.approx(up0, rel=1e-9)


def test_zero_above_zi():
    f = reference_field()
    e, n = np.meshgrid(np.linspace(0, 1000, 41), np.linspace(0, 1000, 41))
    assert np.all(f.vertical_wind(e, n, 1401.0) == 0.0)
    assert np.all(f.vertical_wind(e, n, 3000.0) == 0.0)


def test_wind_drifts_thermals():
    f = reference_field(wind_mps=(2.0, -1.0))
    c = f.centres_at(100.0)
    np.testing.assert_allclose(c[2], [500.0 + 200.0, 500.0 - 100.0])
    w_still = float(reference_field().vertical_wind(500.0, 500.0, 280.0, 0.0))
    assert float(f.vertical_wind(700.0, 400.0, 280.0, 100.0)) == pytest.approx(w_still, rel=1e-12)
    ue, un = f.horizontal_wind(np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(ue, 2.0) and np.testing.assert_allclose(un, -1.0)


def test_batch_shapes():
    f = reference_field()
    w = f.vertical_wind(np.zeros((4, 3)), np.zeros((4, 3)), np.full((4, 3), 300.0), np.zeros((4, 3)))
    assert w.shape == (4, 3)


def test_bad_configuration():
    with pytest.raises(ConfigurationError, match="zi"):
        ThermalField(CENTRES, zi_m=0.0, wstar_mps=2.56, area_m=(0, 1000, 0, 1000))
    with pytest.raises(ConfigurationError, match="zi"):
        ThermalField(CENTRES, zi_m=-100.0, wstar_mps=2.56, area_m=(0, 1000, 0, 1000))
    # 40 thermals with rbar up to 107 m need 1.4 km^2: more than the 1 km^2 area allows.
    many = [(20.0 + 24 * k, 500.0) for k in range(40)]
    with pytest.raises(ConfigurationError, match="area allows"):
        ThermalField(many, zi_m=1401.0, wstar_mps=2.56, area_m=(0, 1000, 0, 1000))
    with pytest.raises(ConfigurationError, match="outside the area"):
        ThermalField([(2000.0, 0.0)], zi_m=1401.0, wstar_mps=2.56, area_m=(0, 1000, 0, 1000))
    with pytest.raises(ConfigurationError):
        ThermalField([], zi_m=1401.0, wstar_mps=2.56, area_m=(0, 1000, 0, 1000))
