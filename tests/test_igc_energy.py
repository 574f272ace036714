"""No-airspeed energy path: netto from positions, wind, turn rate and a glider polar (physics checks)."""
from __future__ import annotations

import numpy as np
import pytest

from thermaltrack.flightlog.flight import Flight
from thermaltrack.flightlog.igc_energy import ASG29_18M, GLIDER_POLARS, PARAGLIDER_EN_C, get_polar, netto_from_flight
from thermaltrack.flightlog.wind import WindSeries
from thermaltrack.errors import ConfigurationError
from thermaltrack.telemetry import Telemetry

HOME = (46.0, 12.0, 0.0)
G = 9.80665


def _flight(t, e, n, h, airspeed=None):
    tel = Telemetry.from_enu(time_s=t, east_m=e, north_m=n, up_m=h, home=HOME, source="synthetic", airspeed_mps=airspeed)
    return Flight(telemetry=tel, kind="igc", pressure_alt_m=np.asarray(h, float))


def test_polar_presets_reproduce_their_three_points():
    # ASG 29E 18 m, XCSoar polar store: 90 km/h 0.499, 95.5 km/h 0.510, 196.4 km/h 2.12 m/s
    assert ASG29_18M.sink_mps(np.array([90, 95.5, 196.4]) / 3.6) == pytest.approx([0.499, 0.510, 2.12], abs=1e-9)
    assert 40 < ASG29_18M.best_glide_ratio < 60          # an 18 m ship: L/D near 50
    assert 7 < PARAGLIDER_EN_C.best_glide_ratio < 11      # a paraglider: L/D 8-10
    assert get_polar("ASG29") is ASG29_18M
    with pytest.raises(ConfigurationError):
        get_polar("jumbo")
    assert len(set(map(id, GLIDER_POLARS.values()))) >= 6


@pytest.mark.parametrize("updraft", [0.0, 1.5])
def test_straight_glide_netto_is_the_air_motion(updraft):
    v = 30.0
    t = np.arange(0.0, 300.0, 1.0)
    wind = (4.0, -2.0)
    sink = float(ASG29_18M.sink_mps(v))
    e = (v + wind[0]) * t          # heading east, airspeed v, wind from the polar's frame
    n = wind[1] * t
    h = 1500.0 + (updraft - sink) * t
    r = netto_from_flight(_flight(t, e, n, h), WindSeries(np.array([0.0]), np.array([wind[0]]), np.array([wind[1]]), "test"), ASG29_18M)
    sel = slice(20, -20)
    assert np.nanmean(r.airspeed_mps[sel]) == pytest.approx(v, abs=0.05)
    assert np.nanmean(np.abs(r.bank_rad[sel])) < 1e-6
    assert np.nanmean(r.w_hat_mps[sel]) == pytest.approx(updraft, abs=0.02)


@pytest.mark.parametrize("dt_s", [1.0, 4.0])
def test_circling_netto_uses_bank_from_turn_rate(dt_s):
    v, period = 27.0, 24.0
    om = 2 * np.pi / period
    bank = np.arctan(v * om / G)               # coordinated turn: tan(phi) = V omega / g  (about 36 deg)
    sink = float(ASG29_18M.sink_mps(v, bank))
    w_air = 2.0
    t = np.arange(0.0, 10 * period, dt_s)
    r_c = v / om
    e = r_c * np.sin(om * t)
    n = r_c * np.cos(om * t)
    h = 800.0 + (w_air - sink) * t
    res = netto_from_flight(_flight(t, e, n, h), WindSeries.zero(), ASG29_18M)
    sel = slice(10, -10)
    assert np.degrees(np.nanmedian(np.abs(res.bank_rad[sel]))) == pytest.approx(np.degrees(bank), abs=1.0)
    assert np.nanmedian(res.airspeed_mps[sel]) == pytest.approx(v, rel=0.01)
    assert np.nanmean(res.w_hat_mps[sel]) == pytest.approx(w_air, abs=0.1)


def test_logged_tas_is_preferred_and_ground_is_not_flying():
    t = np.arange(0.0, 200.0, 1.0)
    e = np.where(t < 60, 0.0, (t - 60) * 25.0)         # a minute parked, then flying
    h = np.where(t < 60, 100.0, 100.0 - (t - 60) * 0.6)
    tas = np.where(t < 60, 0.0, 25.0)
    res = netto_from_flight(_flight(t, e, np.zeros_like(t), h, airspeed=np.where(tas > 0, tas, np.nan)),
                            WindSeries.zero(), ASG29_18M)
    assert "logged airspeed" in res.airspeed_source
    assert np.all(np.isnan(res.w_hat_mps[:40]))          # on the ground: no netto
    assert np.all(np.isfinite(res.w_hat_mps[100:]))
