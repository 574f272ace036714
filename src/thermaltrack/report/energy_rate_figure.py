"""Figure: w_hat reconstructed from simulated telemetry beside the true vertical wind.

A point-mass glider (the SBXC assumptions of :mod:`thermaltrack.sensing.polar`) flies
straight into a Wharington thermal (eq. 2.3; W = 3 m/s, R = 150 m, at (500, 500) m as
in the thesis's open-loop runs), circles in it, and leaves. Its telemetry (NED velocity,
true airspeed, attitude, body specific force, at 20 Hz with noise) goes through
:class:`~thermaltrack.sensing.EnergyRate` with the default and the thesis configurations.
The figure shows raw and low-passed w_hat beside the vertical wind at the aircraft; the
JSON summary beside it holds the errors.

Run ``python -m thermaltrack.report.energy_rate_figure OUT_DIR`` to write
``OUT_DIR/energy_rate.png`` and ``OUT_DIR/energy_rate.json`` (atomically).
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geo import HomePoint
from ..models import wharington
from ..sensing import ENERGY_RATE_DEFAULT, ENERGY_RATE_THESIS, EnergyRate, EnergyRateConfig
from ..sensing.energy_rate import EnergyRateResult
from ..sensing.polar import SBXC_POLAR, STANDARD_GRAVITY_MPS2
from ..telemetry import Telemetry
from .io import save_figure, write_json

__all__ = ["ThermalPass", "simulate_thermal_pass", "plot_energy_rate", "write_energy_rate_figure"]

_G = STANDARD_GRAVITY_MPS2
_MASS_KG = 12.0 * 0.45359237     # as SBXC_POLAR (polar.py)
_AREA_M2 = 0.90
_RHO = 1.225


@dataclass(frozen=True, eq=False)
class ThermalPass:
    """A simulated flight: its telemetry and the true vertical wind at the aircraft [m/s]."""

    telemetry: Telemetry
    true_w_mps: np.ndarray
    bank_rad: np.ndarray
    noise: dict


def _bank_schedule(t: float) -> float:
    """Wings level, roll right to 35 deg at 10 deg/s from t = 30 s, roll out at t = 95 s."""
    target = math.radians(35.0)
    rate = math.radians(10.0)
    if t < 30.0:
        return 0.0
    if t < 95.0:
        return min(target, rate * (t - 30.0))
    return max(0.0, target - rate * (t - 95.0))


def simulate_thermal_pass(
    *,
    seed: int = 0,
    duration_s: float = 120.0,
    rate_hz: float = 20.0,
    airspeed_mps: float = 13.0,
    strength_mps: float = 3.0,
    radius_m: float = 150.0,
    centre_en_m: tuple[float, float] = (500.0, 500.0),
    sigma_vel_mps: float = 0.05,
    sigma_accel_mps2: float = 0.05,
    sigma_airspeed_mps: float = 0.10,
) -> ThermalPass:
    """Fly the point-mass glider through a Wharington thermal; return noisy telemetry.

    The glider is integrated in the inertial NED frame (RK4, 5 sub-steps per sample):
    ``m dVi/dt = L + D + m g`` with lift perpendicular to the local air-relative velocity,
    banked by the schedule above, CL held at the still-air equilibrium of the commanded
    airspeed and bank, parabolic drag CD0 + B CL^2 of ``SBXC_POLAR``. Body axes are the
    wind axes (alpha = beta = 0); the accelerometer reads (L + D) / m in them.
    """
    rng = np.random.default_rng(seed)
    cd0, b = SBXC_POLAR.cd0, SBXC_POLAR.b
    ce, cn = centre_en_m

    def w_up(p: np.ndarray) -> float:
        return float(wharington(p[1] - ce, p[0] - cn, strength_mps, radius_m))

    def cl_for(mu: float) -> float:
        gamma = 0.0
        for _ in range(30):
            cl = 2 * _MASS_KG * _G * math.cos(gamma) / (_RHO * _AREA_M2 * airspeed_mps**2 * math.cos(mu))
            gamma = math.atan(-(cd0 + b * cl * cl) / cl / math.cos(mu))
        return cl

    def forces(state: np.ndarray, mu: float, cl: float):
        p, vi = state[:3], state[3:]
        va = vi - np.array([0.0, 0.0, -w_up(p)])
        v = float(np.linalg.norm(va))
        xa = va / v
        up = np.array([0.0, 0.0, -1.0])
        l0 = up - up.dot(xa) * xa
        l0 /= np.linalg.norm(l0)
        ldir = math.cos(mu) * l0 + math.sin(mu) * np.cross(xa, l0)
        q = 0.5 * _RHO * v * v * _AREA_M2
        f = q * cl * ldir - q * (cd0 + b * cl * cl) * xa
        return f, xa, ldir, v

    def deriv(state: np.ndarray, mu: float, cl: float) -> np.ndarray:
        f, *_ = forces(state, mu, cl)
        return np.concatenate([state[3:], f / _MASS_KG + np.array([0.0, 0.0, _G])])

    cl0 = cl_for(0.0)
    gamma0 = math.atan(-(cd0 + b * cl0 * cl0) / cl0)
    # start 420 m west of the centre, heading east (NED: north 500, east 80), 400 m up
    state = np.array([cn, ce - 420.0, -400.0,
                      0.0, airspeed_mps * math.cos(gamma0), -airspeed_mps * math.sin(gamma0)])
    state[3:] += np.array([0.0, 0.0, -w_up(state[:3])])
    n = int(round(duration_s * rate_hz)) + 1
    sub = 5
    h = 1.0 / (rate_hz * sub)
    rows = {k: np.empty((n, 3)) for k in ("p", "vi", "f_body", "euler")}
    va_col, w_col, bank_col = np.empty(n), np.empty(n), np.empty(n)
    from scipy.spatial.transform import Rotation

    for k in range(n):
        t = k / rate_hz
        mu = _bank_schedule(t)
        cl = cl_for(mu)
        f, xa, ldir, v = forces(state, mu, cl)
        zb = -ldir
        rot = np.column_stack([xa, np.cross(zb, xa), zb])
        yaw, pitch, roll = Rotation.from_matrix(rot).as_euler("ZYX")
        rows["p"][k], rows["vi"][k] = state[:3], state[3:]
        rows["f_body"][k] = rot.T @ (f / _MASS_KG)
        rows["euler"][k] = (roll, pitch, yaw)
        va_col[k], w_col[k], bank_col[k] = v, w_up(state[:3]), mu
        for j in range(sub):
            tj = t + j * h
            mu_j = _bank_schedule(tj)
            cl_j = cl_for(mu_j)
            k1 = deriv(state, mu_j, cl_j)
            k2 = deriv(state + 0.5 * h * k1, mu_j, cl_j)
            k3 = deriv(state + 0.5 * h * k2, mu_j, cl_j)
            k4 = deriv(state + h * k3, mu_j, cl_j)
            state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    p = rows["p"]
    tel = Telemetry.from_enu(
        time_s=np.arange(n) / rate_hz, east_m=p[:, 1], north_m=p[:, 0], up_m=-p[:, 2],
        home=HomePoint(35.7270, -78.6960, 100.0),
        vel_ned_mps=rows["vi"] + rng.normal(0.0, sigma_vel_mps, (n, 3)),
        airspeed_mps=va_col + rng.normal(0.0, sigma_airspeed_mps, n),
        euler_rad=rows["euler"],
        accel_body_mps2=rows["f_body"] + rng.normal(0.0, sigma_accel_mps2, (n, 3)),
        source=f"simulated thermal pass (seed {seed})",
    )
    noise = {"vel_ned_mps": sigma_vel_mps, "accel_body_mps2": sigma_accel_mps2, "airspeed_mps": sigma_airspeed_mps}
    return ThermalPass(telemetry=tel, true_w_mps=w_col, bank_rad=bank_col, noise=noise)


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
        "aircraft": {"polar": SBXC_POLAR.name, "airspeed_mps": 13.0, "bank_deg_while_circling": 35.0},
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
