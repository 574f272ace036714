"""Figure: w_hat reconstructed from simulated telemetry beside the true vertical wind.

The project's simulator flies the flight: :class:`~thermaltrack.sim.glider.PointMassGlider`
with the SBXC polar (:data:`~thermaltrack.sensing.polar.SBXC_POLAR`), steered by
:class:`~thermaltrack.sim.autopilot.Autopilot`, read by
:class:`~thermaltrack.sim.sensors.Sensors`. It flies straight east into a Wharington
thermal (eq. 2.3; W = 3 m/s, R = 150 m, at (500, 500) m as in the thesis's open-loop runs),
orbits its centre (turning right, radius 30 m: about 30 deg of bank at 13 m/s) from
t = 30 s to t = 95 s, and leaves along the leg. Its telemetry (NED velocity, true airspeed,
attitude, body specific force, at 20 Hz with the noise below) goes through
:class:`~thermaltrack.sensing.EnergyRate` with the default and the thesis configurations.
The figure shows raw and low-passed w_hat beside the vertical wind at the aircraft; the
JSON summary beside it holds the errors and the noise that was injected.

The simulator's glider is an energy-balance point mass (``dh/dt = w - sink - V dV/dt / g``,
pitch = flight-path angle): the figure checks that the sensor recovers the air from the
telemetry such a glider produces; the sensor's own tests (tests/test_energy_rate.py)
integrate a force-based point mass instead, for a check independent of the polar form.

Run ``python -m thermaltrack.report.energy_rate_figure OUT_DIR`` to write
``OUT_DIR/energy_rate.png`` and ``OUT_DIR/energy_rate.json`` (atomically).
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..geo import HomePoint
from ..models import wharington
from ..sensing import ENERGY_RATE_DEFAULT, ENERGY_RATE_THESIS, EnergyRate, EnergyRateConfig
from ..sensing.energy_rate import EnergyRateResult
from ..sensing.polar import SBXC_POLAR
from ..sim.autopilot import Autopilot, AutopilotParams, Route
from ..sim.glider import GliderParams, GliderState, PointMassGlider
from ..sim.sensors import SensorNoise, Sensors
from ..telemetry import Telemetry
from .io import save_figure, write_json

__all__ = ["ThermalPass", "FIGURE_NOISE", "simulate_thermal_pass", "plot_energy_rate", "write_energy_rate_figure"]

#: Sensor noise of the figure's run (1-sigma, white, per axis): GPS velocity 0.05 m/s,
#: accelerometer 0.05 m/s^2, airspeed 0.1 m/s, attitude 0.1 deg; positions do not enter w_hat.
FIGURE_NOISE = SensorNoise(gps_position_sigma_m=1.5, gps_height_sigma_m=2.5, gps_velocity_sigma_mps=0.05,
                           airspeed_sigma_mps=0.10, attitude_sigma_rad=math.radians(0.1), accel_sigma_mps2=0.05)


@dataclass(frozen=True, eq=False)
class ThermalPass:
    """A simulated flight: its telemetry and the truth at each telemetry sample.

    true_w_mps : vertical wind the aircraft flew in [m/s, up positive]
    bank_rad : true bank [rad]
    orbiting : [n] bool, the autopilot was orbiting the thermal centre
    noise : the :class:`~thermaltrack.sim.sensors.SensorNoise` injected, as a dict
    """

    telemetry: Telemetry
    true_w_mps: np.ndarray
    bank_rad: np.ndarray
    true_airspeed_mps: np.ndarray
    orbiting: np.ndarray
    noise: dict
    orbit_radius_m: float


def simulate_thermal_pass(
    *,
    seed: int = 0,
    duration_s: float = 120.0,
    rate_hz: float = 20.0,
    sim_dt_s: float = 0.01,
    airspeed_mps: float = 13.0,
    strength_mps: float = 3.0,
    radius_m: float = 150.0,
    centre_en_m: tuple[float, float] = (500.0, 500.0),
    orbit_radius_m: float = 30.0,
    orbit_window_s: tuple[float, float] = (30.0, 95.0),
    noise: SensorNoise = FIGURE_NOISE,
) -> ThermalPass:
    """Fly the simulator's glider into a Wharington thermal, orbit it, leave; noisy telemetry out.

    Start 420 m west of the centre at 400 m, heading east on a leg through the centre; the
    autopilot orbits the centre during ``orbit_window_s`` and otherwise follows the leg.
    Integration at ``sim_dt_s`` with the autopilot on the true state (as the closed-loop
    sim), telemetry every ``1 / rate_hz`` s; the glider flies one second before t = 0 so
    the first sample has settled kinematics.
    """
    ce, cn = centre_en_m
    steps = int(round(1.0 / (rate_hz * sim_dt_s)))
    if steps < 1 or abs(steps * sim_dt_s * rate_hz - 1.0) > 1e-9:
        raise ValueError(f"sim_dt_s {sim_dt_s} must divide the telemetry interval 1/{rate_hz} s")
    glider = PointMassGlider(SBXC_POLAR.sink_mps, GliderParams(airspeed_mps=airspeed_mps))
    ap = Autopilot(Route(((ce - 2000.0, cn), (ce + 2000.0, cn))),
                   AutopilotParams(airspeed_mps=airspeed_mps, orbit_airspeed_mps=airspeed_mps))
    sensors = Sensors(noise, np.random.default_rng(seed))

    def w_up(s: GliderState) -> np.ndarray:
        return np.asarray(wharington(s.east_m - ce, s.north_m - cn, strength_mps, radius_m), float)

    s = GliderState.initial(ce - 420.0 - airspeed_mps, cn, 400.0, math.pi / 2, airspeed_mps)
    s = glider.trimmed(s, w_up(s))
    target = np.array([1])
    one = np.ones(1)
    kin = None
    vel_ne = (np.zeros(1), np.full(1, airspeed_mps))
    n = int(round(duration_s * rate_hz)) + 1
    cols = {k: np.empty((n, 3)) for k in ("vel", "euler", "accel")}
    east, north, up, va, w_true, bank, v_true = (np.empty(n) for _ in range(7))
    orbiting = np.zeros(n, bool)
    k_tel = -int(round(rate_hz))  # one second of flight before t = 0
    t = k_tel / rate_hz
    while True:
        for _ in range(steps):
            orbit = np.array([orbit_window_s[0] <= t < orbit_window_s[1]])
            cmd = ap.command(s.east_m, s.north_m, vel_ne, target, orbit=orbit, orbit_east_m=ce * one,
                             orbit_north_m=cn * one, orbit_radius_m=orbit_radius_m * one)
            target = cmd.target
            s, kin = glider.step(s, cmd.bank_rad, cmd.airspeed_mps, w_up(s), (0.0, 0.0), sim_dt_s)
            vel_ne = (kin.vel_ned_mps[:, 0], kin.vel_ned_mps[:, 1])
            t += sim_dt_s
        k_tel += 1
        t = k_tel / rate_hz  # no drift of the clock from summing sim_dt_s
        if k_tel < 0:
            continue
        f = sensors.measure(t, s, kin)
        east[k_tel], north[k_tel], up[k_tel] = f.east_m[0], f.north_m[0], f.up_m[0]
        cols["vel"][k_tel], cols["euler"][k_tel], cols["accel"][k_tel] = f.vel_ned_mps[0], f.euler_rad[0], f.accel_body_mps2[0]
        va[k_tel] = f.airspeed_mps[0]
        w_true[k_tel], bank[k_tel], v_true[k_tel] = kin.w_air_mps[0], s.bank_rad[0], s.airspeed_mps[0]
        orbiting[k_tel] = orbit_window_s[0] <= t - 1e-9 < orbit_window_s[1]
        if k_tel == n - 1:
            break

    tel = Telemetry.from_enu(
        time_s=np.arange(n) / rate_hz, east_m=east, north_m=north, up_m=up,
        home=HomePoint(35.7270, -78.6960, 100.0),
        vel_ned_mps=cols["vel"], airspeed_mps=va, euler_rad=cols["euler"], accel_body_mps2=cols["accel"],
        source=f"simulated thermal pass (thermaltrack.sim, seed {seed})",
    )
    return ThermalPass(telemetry=tel, true_w_mps=w_true, bank_rad=bank, true_airspeed_mps=v_true,
                       orbiting=orbiting, noise=asdict(noise), orbit_radius_m=float(orbit_radius_m))


def _orbit_stats(flight: ThermalPass, *, centre_en_m: tuple[float, float], settle_s: float = 15.0) -> dict:
    """Measured while orbiting (after ``settle_s``): median bank, distance to the centre, airspeed."""
    t = flight.telemetry.time_s
    sel = flight.orbiting & (t >= t[flight.orbiting][0] + settle_s) if flight.orbiting.any() else flight.orbiting
    if not sel.any():
        return {}
    tel = flight.telemetry
    d = np.hypot(tel.east_m[sel] - centre_en_m[0], tel.north_m[sel] - centre_en_m[1])
    return {"bank_deg_while_circling": float(np.degrees(np.median(flight.bank_rad[sel]))),
            "circle_radius_m": float(np.median(d)),
            "airspeed_while_circling_mps": float(np.median(flight.true_airspeed_mps[sel]))}


def _errors(res: EnergyRateResult, true_w: np.ndarray, tau_s: float, settle_s: float = 5.0) -> dict:
    ok = (res.time_s >= res.time_s[0] + settle_s) & np.isfinite(res.w_hat_mps)
    # the low-pass delays by about tau: compare also with the truth filtered the same way
    lp = np.empty_like(true_w)
    lp[0] = true_w[0]
    for k in range(1, true_w.size):
        lp[k] = lp[k - 1] - math.expm1(-(res.time_s[k] - res.time_s[k - 1]) / tau_s) * (true_w[k] - lp[k - 1])
    e = res.w_hat_mps[ok] - true_w[ok]
    e_lp = res.w_hat_mps[ok] - lp[ok]
    raw = res.w_hat_raw_mps[ok] - true_w[ok]
    return {
        "rms_error_mps": float(np.sqrt(np.mean(e**2))),
        "mean_error_mps": float(np.mean(e)),
        "rms_error_vs_lowpassed_truth_mps": float(np.sqrt(np.mean(e_lp**2))),
        "raw_rms_error_mps": float(np.sqrt(np.mean(raw**2))),
        "raw_mean_error_mps": float(np.mean(raw)),
        "samples": int(ok.sum()),
    }


def plot_energy_rate(flight: ThermalPass, results: dict[str, EnergyRateResult]):
    """w_hat (raw and low-passed, per configuration) beside the true vertical wind; bank below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = flight.telemetry.time_s
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8.0, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    first = next(iter(results.values()))
    ax.plot(t, first.w_hat_raw_mps, color="0.75", lw=0.5, label="raw $\\hat w$ (default)")
    styles = ["tab:blue", "tab:orange", "tab:green"]
    for (name, res), color in zip(results.items(), styles):
        ax.plot(t, res.w_hat_mps, color=color, lw=1.2, label=f"$\\hat w$ low-passed ({name})")
    ax.plot(t, flight.true_w_mps, "k--", lw=1.2, label="true vertical wind at aircraft")
    ax.set_ylabel("vertical wind / $\\hat w$ [m/s]")
    ax.set_ylim(-1.5, 4.0)
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Energy-rate sensor (eq. 2.14) on simulated telemetry")
    ax2.plot(t, np.degrees(flight.bank_rad), "k", lw=1.0)
    ax2.set_ylabel("bank [deg]")
    ax2.set_xlabel("time [s]")
    ax2.grid(True, lw=0.3)
    fig.tight_layout()
    return fig


def write_energy_rate_figure(
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    configs: dict[str, EnergyRateConfig] | None = None,
) -> dict:
    """Simulate, run the sensor, write ``energy_rate.png`` and ``energy_rate.json``; return the summary."""
    out = Path(out_dir)
    flight = simulate_thermal_pass(seed=seed)
    configs = configs or {"default": ENERGY_RATE_DEFAULT, "thesis": ENERGY_RATE_THESIS}
    results = {name: EnergyRate(cfg).compute(flight.telemetry) for name, cfg in configs.items()}
    summary = {
        "what": "w_hat from simulated telemetry vs the true vertical wind at the aircraft",
        "thermal": {"model": "wharington (eq. 2.3)", "strength_mps": 3.0, "radius_m": 150.0, "centre_en_m": [500.0, 500.0]},
        "simulator": "thermaltrack.sim: PointMassGlider (SBXC polar), Autopilot (leg, orbit), Sensors",
        "aircraft": {"polar": SBXC_POLAR.name, "airspeed_cmd_mps": 13.0,
                     "orbit_radius_cmd_m": flight.orbit_radius_m, "orbit_window_s": [30.0, 95.0],
                     **_orbit_stats(flight, centre_en_m=(500.0, 500.0))},
        "seed": seed,
        "rate_hz": 20.0,
        "noise_sigma": flight.noise,
        "results": {name: {"config": cfg.name, "time_constant_s": cfg.time_constant_s,
                           **_errors(results[name], flight.true_w_mps, cfg.time_constant_s)}
                    for name, cfg in configs.items()},
        "true_w_max_mps": float(np.max(flight.true_w_mps)),
    }
    save_figure(plot_energy_rate(flight, results), out / "energy_rate.png", dpi=110)
    write_json(out / "energy_rate.json", summary)
    return summary


if __name__ == "__main__":  # pragma: no cover - a script entry point
    target = sys.argv[1] if len(sys.argv) > 1 else "docs/figures/energy_rate"
    s = write_energy_rate_figure(target)
    for name, r in s["results"].items():
        print(f"{name}: rms {r['rms_error_mps']:.3f} m/s, vs low-passed truth {r['rms_error_vs_lowpassed_truth_mps']:.3f} m/s,"
              f" raw mean {r['raw_mean_error_mps']:+.3f} m/s")
