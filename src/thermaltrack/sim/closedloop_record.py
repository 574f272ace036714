"""What a closed-loop run records (:mod:`thermaltrack.sim.closedloop`): the telemetry-instant
arrays while it flies, and the :class:`ClosedLoopResult` per arm with its metrics.

"Converged" (used by :meth:`ClosedLoopResult.thermal_metrics`, documented in
``docs/closedloop.md``): within one soaring episode on a thermal, the first telemetry time
t_c from which the estimated centre stays within ``settle_radius_m`` of its value at t_c
for ``settle_window_s``; the time to converge is t_c minus the episode's start, and the
converged error is the median distance between the estimate and the true (drifted) centre
from t_c to the end of the episode.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..estimation.contract import ThermalEstimate
from ..telemetry import Telemetry

if TYPE_CHECKING:
    from .closedloop import ClosedLoopConfig

__all__ = ["ClosedLoopResult"]


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """A closed-loop run for ``M`` seeds, sampled at the telemetry instants (``T`` of them);
    each field's shape, meaning and unit beside it (ENU frame, heights above ground)."""

    config: ClosedLoopConfig         #: the experiment's configuration
    seeds: tuple[int, ...]           #: the ``M`` random seeds, one per aircraft
    time_s: NDArray                  #: telemetry instants ``[T]`` [s]
    east_m: NDArray                  #: true aircraft position east ``[T, M]`` [m]
    north_m: NDArray                 #: true aircraft position north ``[T, M]`` [m]
    height_m: NDArray                #: true height above ground ``[T, M]`` [m]
    w_air_mps: NDArray               #: true vertical air velocity at the aircraft ``[T, M]`` [m/s]
    w_hat_mps: NDArray               #: the filter's input, the energy rate ``[T, M]`` [m/s]
    estimate: NDArray                #: the filter's output ``[T, M, 4]`` (W [m/s], R [m], east [m], north [m])
    covariance: NDArray              #: its covariance ``[T, M, 4, 4]``
    soaring: NDArray                 #: bool ``[T, M]``: orbiting the estimate (or centring)
    reason: NDArray                  #: the controller's :class:`~thermaltrack.control.soaring.Reason` ``[T, M]``
    orbit_radius_m: NDArray          #: the commanded orbit radius ``[T, M]`` [m]
    soft_reset: NDArray              #: bool ``[T, M]``: the filter's soft reset
    operator_thermal: NDArray        #: 0-based thermal the operator has engaged ``[T, M]`` (-1: none)
    thermal_centres_m: NDArray       #: the thermals' drifted centres ``[T, N, 2]`` (east, north) [m]
    tel_east_m: NDArray              #: telemetry position east ``[T, M]`` [m] (with sensor noise)
    tel_north_m: NDArray             #: telemetry position north ``[T, M]`` [m]
    tel_up_m: NDArray                #: telemetry height above ground ``[T, M]`` [m]
    tel_vel_ned_mps: NDArray         #: telemetry ground velocity ``[T, M, 3]`` (NED) [m/s]
    tel_airspeed_mps: NDArray        #: telemetry airspeed ``[T, M]`` [m/s]
    tel_euler_rad: NDArray           #: telemetry attitude ``[T, M, 3]`` (roll, pitch, yaw) [rad]
    tel_accel_body_mps2: NDArray     #: telemetry body specific force ``[T, M, 3]`` [m/s^2]
    landed_s: NDArray                #: time the aircraft touched the ground ``[M]`` [s] (NaN: never)
    phase: NDArray                   #: the automatic rule's :class:`~thermaltrack.control.soaring.Phase` ``[T, M]``
    restarted: NDArray               #: bool ``[T, M]``: the automatic rule restarted the filter at the aircraft
    tel_wind_mps: NDArray | None = None      #: the autopilot's wind estimate ``[T, M, 2]`` [m/s], NaN until valid
    tracker_wind_mps: NDArray | None = None  #: the drift the tracker used ``[T, M, 2]`` [m/s] (None: no drift)
    true_wind_mps: NDArray | None = None     #: the true horizontal wind at the aircraft ``[T, M, 2]`` [m/s], gusts too
    lean_m: NDArray | None = None            #: lean of the columns at the aircraft's height ``[T, M, 2]`` [m] (None: no shear)

    @property
    def n_runs(self) -> int:
        return len(self.seeds)

    def telemetry(self, i: int = 0) -> Telemetry:
        """Run ``i``'s noisy telemetry as a :class:`~thermaltrack.telemetry.Telemetry`."""
        return Telemetry.from_enu(
            time_s=self.time_s, east_m=self.tel_east_m[:, i], north_m=self.tel_north_m[:, i], up_m=self.tel_up_m[:, i],
            home=self.config.home, vel_ned_mps=self.tel_vel_ned_mps[:, i], source=f"closedloop {self.config.name} seed {self.seeds[i]}",
            airspeed_mps=self.tel_airspeed_mps[:, i], euler_rad=self.tel_euler_rad[:, i], accel_body_mps2=self.tel_accel_body_mps2[:, i],
        )

    def centres_seen_m(self, i: int = 0) -> NDArray:
        """True thermal centres ``[T, N, 2]`` at run ``i``'s height (the leaning column under shear)."""
        c = self.thermal_centres_m
        return c if self.lean_m is None else c + self.lean_m[:, i, None, :]

    def distance_to_thermals_m(self, i: int = 0) -> NDArray:
        """Aircraft distance ``[T, N]`` to each true thermal centre [m] (at the aircraft's height)."""
        c = self.centres_seen_m(i)
        return np.hypot(self.east_m[:, i, None] - c[:, :, 0], self.north_m[:, i, None] - c[:, :, 1])

    def estimation_error_m(self, i: int = 0) -> NDArray:
        """Distance ``[T, N]`` from the estimated centre to each true thermal centre [m] (at the aircraft's height)."""
        c = self.centres_seen_m(i)
        est = ThermalEstimate.from_array(self.estimate[:, i])
        return np.hypot(est.east_m[:, None] - c[:, :, 0], est.north_m[:, None] - c[:, :, 1])

    def episodes(self, i: int = 0) -> list[tuple[int, int, int]]:
        """Soaring episodes of run ``i``: (first index, last index + 1, 0-based thermal).

        The thermal is the operator's when the operator switched, otherwise the one nearest
        the aircraft's median position during the episode.
        """
        on = self.soaring[:, i].astype(int)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on, [0]])))
        out = []
        d = self.distance_to_thermals_m(i)
        for a, b in zip(edges[0::2], edges[1::2]):
            op = self.operator_thermal[a:b, i]
            op = op[op >= 0]
            k = int(np.bincount(op).argmax()) if op.size else int(np.argmin(np.median(d[a:b], axis=0)))
            out.append((int(a), int(b), k))
        return out

    def thermal_metrics(self, i: int = 0) -> list[dict]:
        """Per thermal: time to converge, converged error and height gained (definition in the module docstring).

        When a thermal was soared in several episodes the longest counts. Thermals never soared
        have ``None`` values. Heights are the true heights above ground.
        """
        t = self.time_s
        err_all = self.estimation_error_m(i)
        est = ThermalEstimate.from_array(self.estimate[:, i])
        best: dict[int, tuple[int, int]] = {}
        for a, b, k in self.episodes(i):
            if k not in best or (b - a) > (best[k][1] - best[k][0]):
                best[k] = (a, b)
        rows = []
        for k in range(self.thermal_centres_m.shape[1]):
            row = {"thermal": k + 1, "soared": k in best, "soaring_start_s": None, "soaring_end_s": None,
                   "time_to_converge_s": None, "converged_error_m": None, "height_gained_m": None,
                   "final_error_m": None, "max_error_after_convergence_m": None,
                   "height_gained_after_convergence_m": None}
            if k in best:
                a, b = best[k]
                row["soaring_start_s"] = float(t[a])
                row["soaring_end_s"] = float(t[b - 1])
                row["height_gained_m"] = float(self.height_m[b - 1, i] - self.height_m[a, i])
                row["final_error_m"] = float(err_all[b - 1, k])
                kc = _settle_index(t[a:b], est.east_m[a:b], est.north_m[a:b], self.config.settle_radius_m,
                                   self.config.settle_window_s, self.config.drift_mps)
                if kc is not None:
                    e = err_all[a + kc:b, k]
                    row["time_to_converge_s"] = float(t[a + kc] - t[a])
                    row["converged_error_m"] = float(np.median(e))
                    row["max_error_after_convergence_m"] = float(np.max(e))
                    row["height_gained_after_convergence_m"] = float(self.height_m[b - 1, i] - self.height_m[a + kc, i])
            rows.append(row)
        return rows

    def summary(self) -> dict:
        """JSON-ready summary: per-thermal metrics (run 0, or medians over the seeds), per-seed details."""
        per_seed = [self.thermal_metrics(i) for i in range(self.n_runs)]
        keys = ("time_to_converge_s", "converged_error_m", "height_gained_m")
        if self.n_runs == 1:
            thermals = per_seed[0]
        else:
            thermals = []
            for k in range(len(per_seed[0])):
                row = {"thermal": k + 1, "n_runs": self.n_runs}
                for key in keys:
                    vals = [r[k][key] for r in per_seed if r[k][key] is not None]
                    row[key] = float(np.median(vals)) if vals else None
                    row[key.replace("_s", "").replace("_m", "") + "_n"] = len(vals)
                thermals.append(row)
        h = self.height_m
        return {
            "experiment": "closedloop",
            "config": self.config.as_dict(),
            "seeds": list(self.seeds),
            "definition_converged": (
                f"first telemetry time t_c in a soaring episode from which the estimated centre stays within "
                f"{self.config.settle_radius_m:g} m of its value at t_c for {self.config.settle_window_s:g} s; "
                "time_to_converge_s = t_c - episode start; converged_error_m = median distance from the "
                "estimate to the true centre from t_c to the episode's end; height_gained_m = true height at "
                "the episode's end minus at its start"
            ),
            "thermals": thermals,
            "per_seed": [{"seed": s, "thermals": m, "height_start_m": float(h[0, i]), "height_end_m": float(h[-1, i]),
                          "height_max_m": float(np.max(h[:, i])), "soft_resets": int(self.soft_reset[:, i].sum()),
                          "landed_s": None if not np.isfinite(self.landed_s[i]) else float(self.landed_s[i])}
                         for i, (s, m) in enumerate(zip(self.seeds, per_seed))],
        }


def _settle_index(t: NDArray, e: NDArray, n: NDArray, radius_m: float, window_s: float,
                  wind_mps: tuple[float, float] = (0.0, 0.0)) -> int | None:
    """First index k with |est(j) - est(k) - wind (t_j - t_k)| <= radius for every j in [t_k, t_k + window].

    In wind the thermal drifts, so the estimate is judged in the frame that drifts with it.
    """
    m = t.shape[0]
    if m == 0 or t[-1] - t[0] < window_s:
        return None
    j_end = np.searchsorted(t, t + window_s, side="right")
    for k in range(m):
        if t[k] + window_s > t[-1] + 1e-9:
            return None
        dt = t[k:j_end[k]] - t[k]
        d = np.hypot(e[k:j_end[k]] - e[k] - wind_mps[0] * dt, n[k:j_end[k]] - n[k] - wind_mps[1] * dt)
        if np.all(d <= radius_m):
            return k
    return None


class ClosedLoopRecorder:
    """The arrays a closed-loop run fills, one row per telemetry instant, for ``m`` aircraft
    (every arm's seeds side by side) among ``n_thermals`` thermals; :meth:`results` cuts them
    into one :class:`ClosedLoopResult` per arm."""

    def __init__(self, n_tel: int, m: int, n_thermals: int, leans: bool) -> None:
        self.n_tel = n_tel
        self.rec = {k: np.full((n_tel, m), np.nan) for k in ("east", "north", "height", "w_air", "w_hat", "radius",
                                                            "tel_e", "tel_n", "tel_u", "tel_v")}
        self.vel = np.full((n_tel, m, 3), np.nan)
        self.eul = np.full((n_tel, m, 3), np.nan)
        self.acc = np.full((n_tel, m, 3), np.nan)
        self.est = np.full((n_tel, m, 4), np.nan)
        self.cov = np.full((n_tel, m, 4, 4), np.nan)
        self.soar = np.zeros((n_tel, m), dtype=bool)
        self.reason = np.zeros((n_tel, m), dtype=int)
        self.phase = np.zeros((n_tel, m), dtype=int)
        self.restart = np.zeros((n_tel, m), dtype=bool)
        self.reset = np.zeros((n_tel, m), dtype=bool)
        self.op = np.full((n_tel, m), -1, dtype=int)
        self.centres = np.zeros((n_tel, n_thermals, 2))
        self.tel_wind = np.full((n_tel, m, 2), np.nan)
        self.trk_wind = np.full((n_tel, m, 2), np.nan)
        self.true_wind = np.full((n_tel, m, 2), np.nan)
        self.lean = np.zeros((n_tel, m, 2)) if leans else None

    def record_tracker(self, j: int, arm: slice, step, alive: NDArray, wind_source: str) -> None:
        """What arm ``arm``'s tracker did at instant ``j`` (its :class:`~thermaltrack.control.tracker.TrackerStep`)."""
        self.rec["w_hat"][j, arm] = step.w_hat_mps
        self.est[j, arm], self.cov[j, arm] = step.state, step.covariance
        self.reason[j, arm], self.reset[j, arm] = step.reason, step.soft_reset
        self.phase[j, arm], self.restart[j, arm] = np.where(alive, step.phase, 0), step.restarted
        if wind_source != "none":
            self.trk_wind[j, arm, 0], self.trk_wind[j, arm, 1] = (np.where(step.wind_known, step.wind_east_mps, np.nan),
                                                                  np.where(step.wind_known, step.wind_north_mps, np.nan))

    def record_operator(self, j: int, arm: slice, soaring: NDArray, thermal_on: NDArray) -> None:
        """The emulated operator's thermal (0-based) where arm ``arm`` soars at instant ``j``, else -1."""
        self.op[j, arm] = np.where(soaring, thermal_on, -1)

    def record_world(self, j: int, s, w_air: NDArray, radius: NDArray, soaring: NDArray, frame,
                     true_wind: tuple[NDArray, NDArray], lean: tuple[NDArray, NDArray] | None,
                     centres: NDArray) -> None:
        """The truth and the telemetry at instant ``j``: aircraft state ``s``, the air at it, the
        orbit radius held, the sensors' ``frame``, the true horizontal wind, the columns' lean."""
        rec = self.rec
        rec["east"][j], rec["north"][j], rec["height"][j] = s.east_m, s.north_m, s.height_m
        rec["w_air"][j], rec["radius"][j] = w_air, radius
        rec["tel_e"][j], rec["tel_n"][j], rec["tel_u"][j] = frame.east_m, frame.north_m, frame.up_m
        rec["tel_v"][j] = frame.airspeed_mps
        self.vel[j], self.eul[j], self.acc[j] = frame.vel_ned_mps, frame.euler_rad, frame.accel_body_mps2
        self.soar[j] = soaring
        if frame.wind_east_mps is not None:
            ok = np.asarray(frame.wind_valid, bool)
            self.tel_wind[j] = np.where(ok[:, None], np.column_stack([frame.wind_east_mps, frame.wind_north_mps]), np.nan)
        self.true_wind[j, :, 0], self.true_wind[j, :, 1] = true_wind
        if self.lean is not None and lean is not None:
            self.lean[j, :, 0], self.lean[j, :, 1] = lean
        self.centres[j] = centres

    def results(self, configs, arms: list[slice], seeds: tuple[int, ...], dt_tel_s: float,
                landed_s: NDArray) -> list[ClosedLoopResult]:
        """One :class:`ClosedLoopResult` per configuration, its arm's columns."""
        rec = self.rec
        time_s = np.arange(self.n_tel) * dt_tel_s
        out = []
        for c, arm in zip(configs, arms):
            out.append(ClosedLoopResult(
                config=c, seeds=seeds, time_s=time_s,
                east_m=rec["east"][:, arm], north_m=rec["north"][:, arm], height_m=rec["height"][:, arm],
                w_air_mps=rec["w_air"][:, arm], w_hat_mps=rec["w_hat"][:, arm], estimate=self.est[:, arm],
                covariance=self.cov[:, arm], soaring=self.soar[:, arm], reason=self.reason[:, arm],
                orbit_radius_m=rec["radius"][:, arm], soft_reset=self.reset[:, arm], operator_thermal=self.op[:, arm],
                thermal_centres_m=self.centres, tel_east_m=rec["tel_e"][:, arm], tel_north_m=rec["tel_n"][:, arm],
                tel_up_m=rec["tel_u"][:, arm], tel_vel_ned_mps=self.vel[:, arm], tel_airspeed_mps=rec["tel_v"][:, arm],
                tel_euler_rad=self.eul[:, arm], tel_accel_body_mps2=self.acc[:, arm], landed_s=landed_s[arm],
                phase=self.phase[:, arm], restarted=self.restart[:, arm], tel_wind_mps=self.tel_wind[:, arm],
                tracker_wind_mps=None if c.wind_source == "none" else self.trk_wind[:, arm],
                true_wind_mps=self.true_wind[:, arm], lean_m=None if self.lean is None else self.lean[:, arm],
            ))
        return out
