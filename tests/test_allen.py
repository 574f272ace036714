"""Allen (2006) updraft model against the reference values of Allen's routine (digest)."""
import numpy as np
import pytest

from thermaltrack.errors import ConfigurationError
from thermaltrack.models.allen import (
    allen_profile,
    allen_shape_constants,
    allen_updraft,
    allen_updraft_count,
)

# The routine run unmodified (digest): w* = 2.56, zi = 1401, A = 1000 x 1000, five updrafts, z = 280.
WSTAR, ZI, AREA, Z = 2.56, 1401.0, 1.0e6, 280.0


def test_profile_reference_values():
    p = allen_profile(Z, ZI, WSTAR)
    assert float(p.r2_m) == pytest.approx(79.3752, abs=1e-4)
    assert float(p.wpeak_mps) == pytest.approx(2.738955, abs=1e-5)


def test_updraft_reference_values():
    w = allen_updraft([0.0, 20.0, 40.0, 60.0, 80.0], Z, ZI, WSTAR, n_updrafts=5, area_m2=AREA)
    np.testing.assert_allclose(w, [2.738949, 2.578788, 1.826045, 0.726850, 0.033634], atol=1e-5)


def test_updraft_count_reference():
    assert allen_updraft_count(1000.0, 1000.0, Z, ZI) == 5


def test_far_field_is_environmental_sink_exactly():
    # Far from any updraft (r > 2 r2) only the sink remains: we (A - At) = -At wbar (eq. 21-22).
    p = allen_profile(Z, ZI, WSTAR)
    w = float(allen_updraft(500.0, Z, ZI, WSTAR, n_updrafts=5, area_m2=AREA))
    at = 5 * np.pi * float(p.rbar_m) ** 2
    assert w * (AREA - at) == pytest.approx(-at * float(p.wbar_mps), rel=1e-12)
    assert float(allen_updraft(500.0, Z, ZI, WSTAR, n_updrafts=5, area_m2=AREA, sink=False)) == 0.0


@pytest.mark.parametrize("z", [ZI, ZI + 1.0, 2 * ZI, 0.0, -5.0])
def test_zero_at_and_above_zi_and_at_ground(z):
    w = allen_updraft(np.linspace(0, 300, 31), z, ZI, WSTAR, n_updrafts=5, area_m2=AREA)
    assert np.all(w == 0.0)


def test_just_below_zi_is_finite():
    # wbar crosses zero at zi/1.1; the sink scaling must not divide by zero there.
    for z in (ZI / 1.1, ZI / 1.1 - 1e-9, 0.95 * ZI):
        w = allen_updraft(np.linspace(0, 300, 31), z, ZI, WSTAR, n_updrafts=5, area_m2=AREA)
        assert np.all(np.isfinite(w))


def test_shape_constant_rows():
    np.testing.assert_allclose(allen_shape_constants(0.14), [1.5352, 2.5826, -0.0113, -0.1950])
    np.testing.assert_allclose(allen_shape_constants(0.19), [1.5352, 2.5826, -0.0113, -0.1950])
    np.testing.assert_allclose(allen_shape_constants(0.21), [1.5265, 3.6054, -0.0176, -0.1265])
    np.testing.assert_allclose(allen_shape_constants(0.95), [0.6189, 42.7965, 0.7157, -0.0033])


def test_bad_configuration():
    with pytest.raises(ConfigurationError, match="zi"):
        allen_updraft(0.0, 100.0, 0.0, WSTAR, n_updrafts=1, area_m2=AREA)
    with pytest.raises(ConfigurationError, match="zi"):
        allen_profile(100.0, -10.0, WSTAR)
    with pytest.raises(ConfigurationError, match="area"):
        allen_updraft(0.0, Z, ZI, WSTAR, n_updrafts=100, area_m2=AREA)
