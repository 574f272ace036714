"""The four open-loop paths match what Table 4.2 and Figure 4.1 give about them."""
import numpy as np
import pytest

from thermaltrack.errors import ConfigurationError
from thermaltrack.sim.openloop import THESIS_TABLE_4_2
from thermaltrack.sim.paths import (
    PATH_NAMES,
    SAMPLE_RATE_HZ,
    THERMAL_EAST_M,
    THERMAL_NORTH_M,
    drifting_circle,
    get_path,
    sinusoid,
)


@pytest.mark.parametrize("name", PATH_NAMES)
def test_sample_count_matches_table_4_2(name):
    assert get_path(name).n_samples == THESIS_TABLE_4_2[name]["samples"]


@pytest.mark.parametrize("name", PATH_NAMES)
def test_initial_error_matches_table_4_2(name):
    # The thesis prints whole metres; the straight line's (100, 450) start is 403.1 m out.
    p = get_path(name)
    assert p.initial_position_error_m() == pytest.approx(THESIS_TABLE_4_2[name]["initial_position_error_m"], abs=0.5)
    assert p.initial_position_error_m() == pytest.approx(
        np.hypot(p.east_m[0] - THERMAL_EAST_M, p.north_m[0] - THERMAL_NORTH_M)
    )


# Axis extents read off Figure 4.1 (x range, y range), with 1 m of slack for sampling.
EXTENTS = {
    "large_sinusoid": ((200, 800), (250, 750)),
    "small_sinusoid": ((350, 650), (380, 520)),
    "circling": ((350, 650), (250, 700)),
    "straight_line": ((100, 800), (450, 450)),
}


@pytest.mark.parametrize("name", PATH_NAMES)
def test_paths_stay_inside_figure_4_1_axes(name):
    p = get_path(name)
    (x0, x1), (y0, y1) = EXTENTS[name]
    assert p.east_m.min() >= x0 - 1 and p.east_m.max() <= x1 + 1
    assert p.north_m.min() >= y0 - 1 and p.north_m.max() <= y1 + 1
    assert p.dt_s == pytest.approx(1.0 / SAMPLE_RATE_HZ)
    assert np.all(np.isfinite(p.east_m)) and np.all(np.isfinite(p.north_m))


def test_thermal_radius_per_path():
    # Table 4.1 footnote: 75 m for the small sinusoid, 150 m otherwise.
    assert get_path("small_sinusoid").thermal_radius_m == 75.0
    for name in ("large_sinusoid", "circling", "straight_line"):
        assert get_path(name).thermal_radius_m == 150.0


def test_sinusoids_are_what_the_geometry_says():
    p = get_path("large_sinusoid")
    g = p.geometry
    assert np.allclose(np.abs(p.north_m - g["centre_north_m"]).max(), g["amplitude_m"], atol=0.5)
    assert np.all(np.diff(p.east_m) > 0)  # flown west to east
    assert p.north_m[1] < p.north_m[0]  # heads south first (see the docstring)
    s = get_path("small_sinusoid")
    # 2.5 periods over 300 samples: the path crosses its centre line 5 times
    crossings = np.sum(np.diff(np.sign(s.north_m - s.geometry["centre_north_m"])) != 0)
    assert crossings == 5


def test_circle_keeps_its_radius_about_the_drifting_centre():
    g = get_path("circling").geometry
    e, n = drifting_circle(**g)
    s = np.linspace(0, 1, g["n_samples"])
    cy = g["centre_start_m"][1] + s * (g["centre_end_m"][1] - g["centre_start_m"][1])
    assert np.allclose(np.hypot(e - g["centre_start_m"][0], n - cy), g["radius_m"])


def test_sinusoid_endpoints():
    e, n = sinusoid(0.0, 10.0, 5.0, 2.0, 1.0, 0.0, 11)
    assert e[0] == 0.0 and e[-1] == 10.0
    assert n[0] == pytest.approx(5.0) and n[-1] == pytest.approx(5.0)


def test_unknown_path_is_refused_by_name():
    with pytest.raises(ConfigurationError, match="zigzag"):
        get_path("zigzag")
    assert get_path("Straight-Line").name == "straight_line"
