"""Issue 18's checks on truth, for docs/flights.md: writes docs/figures/trust/summary.json
and the per-thermal figures of a paraglider and a sailplane flight.

    PYTHONPATH=src:tests MPLBACKEND=Agg python experiments/trusted_thermals.py [OUT]

1. Synthetic IGC flights (tests/_synthetic_igc.py) for every glider class at 1, 2 and 4 s
   fixes, the pilot centring each thermal or circling 0.25 or 0.5 circle radius off the
   core (two directions each): 150 thermals; centre error of the fit, of the filter's
   record centre and of the smoothed filter, and whether the 95 % ellipse holds the truth.
2. The real flights in ../shared/flightdata: thermals, circling without lift, centres
   inside the circled area (fit and filter), run time of the offline step.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _flightdata import FLIGHTDATA, IGC_FLIGHTS  # noqa: E402
from _synthetic_igc import GLIDER_CLASSES, HOME, two_thermal_flight, write_igc  # noqa: E402

from thermaltrack.estimation.thermal_fit import (CENTRE_BOUNDED, CENTRE_OUTSIDE, ThermalFitConfig,  # noqa: E402
                                                 chi2_1dof, chi2_2dof)
from thermaltrack.flightlog.load import load_flight  # noqa: E402
from thermaltrack.flightlog.offline import offline_thermals  # noqa: E402
from thermaltrack.flightlog.pipeline import analyse_flight  # noqa: E402
from thermaltrack.geo import enu_to_geodetic, geodetic_to_enu  # noqa: E402
from thermaltrack.report.io import save_figure  # noqa: E402
from thermaltrack.report.thermal_figures import plot_thermals  # noqa: E402


#: the pilot's offsets from the core, as fractions of the circle radius, and the offset
#: directions (first, second thermal) of each variant
OFFSETS = (0.0, 0.25, 0.5)
DIRECTIONS = (((1.0, 0.0), (0.0, -1.0)), ((0.0, 1.0), (-0.7071, 0.7071)))
FIX_S = (1, 2, 4)


def _plan(ac, off_fraction: float, direction):
    """The flight of tests/test_trusted_thermals.py for this class, the pilot circling off the core."""
    r = ac.orbit_radius_m
    o1, o2 = ((off_fraction * r * d[0], off_fraction * r * d[1]) for d in direction)
    return two_thermal_flight(ac, o1, o2)


def synthetic(tmp: Path) -> list[dict]:
    """Every class x pilot offset x direction x fix interval: the centre errors and the ellipse's coverage."""
    rows = []
    for name, ac in GLIDER_CLASSES.items():
        for off in OFFSETS:
            for k_dir, direction in enumerate(DIRECTIONS[:1] if off == 0.0 else DIRECTIONS):
                tr = _plan(ac, off, direction)
                for fix_s in FIX_S:
                    fl = load_flight(write_igc(tmp / "f.igc", tr, fix_s=fix_s, seed=fix_s + 10 * k_dir))
                    rows += _synthetic_rows(name, off * ac.orbit_radius_m, k_dir, fix_s, tr, fl, analyse_flight(fl))
    return rows


def _synthetic_rows(name, off, k_dir, fix_s, tr, fl, a) -> list[dict]:
    lat, lon, _ = enu_to_geodetic(0.0, 0.0, 0.0, fl.telemetry.home)
    sx, sy, _ = geodetic_to_enu(lat, lon, 0.0, HOME)
    rows = []
    for k, s0, s1 in tr.windows():
        th = max(a.offline.thermals, key=lambda x: min(x.end_s, s1) - max(x.start_s, s0))
        tm = 0.5 * (th.start_s + th.end_s)
        ce, cn = tr.centre_ground(k, tm)
        ce, cn = ce - float(sx), cn - float(sy)
        ve, vn, c = th.centre_cov_m2
        d = np.array([th.east_m - ce, th.north_m - cn])
        rows.append({
            "class": name, "offset_m": off, "direction": k_dir, "fix_s": fix_s, "thermal": k,
            "fit_error_m": float(np.hypot(*d)),
            "filter_error_m": math.hypot(th.filtered_east_m - ce, th.filtered_north_m - cn),
            "smoothed_error_m": math.hypot(th.smoothed_east_m - ce, th.smoothed_north_m - cn),
            "inside_95": bool(d @ np.linalg.solve(np.array([[ve, c], [c, vn]]), d) <= chi2_2dof(0.95)),
            "ellipse_major_m": th.ellipse_m[0], "strength_status": th.strength_status,
            "centre_status": th.fit.centre_status, "bound_cost": th.fit.bound_cost,
            "unbounded_error_m": float(np.hypot(th.fit.unbounded_centre_m[0] - th.fit.state[2] + d[0],
                                                th.fit.unbounded_centre_m[1] - th.fit.state[3] + d[1])),
            "radius_status": th.radius_status, "n_thermals": len(a.offline.thermals)})
    return rows


def real(out: Path) -> list[dict]:
    rows = []
    for name in sorted(IGC_FLIGHTS):
        p = FLIGHTDATA / name
        if not p.exists():
            continue
        fl = load_flight(p)
        a = analyse_flight(fl)
        t0 = time.perf_counter()
        offline_thermals(fl, a.result, w_fit_mps=None if a.netto is None else a.netto.w_raw_mps)  # timed only
        dt = time.perf_counter() - t0
        off = a.offline

        def inside(e, n, th):   # 1 um: the float rounding of a centre bounded to the edge, moved by the drift
            return math.hypot(e - th.circle_east_m, n - th.circle_north_m) <= th.circle_radius_m + 1e-6

        rows.append({
            "flight": name, "segments": len(off.segments), "thermals": len(off.thermals),
            "circling_without_lift": len(off.no_lift), "filter_records": len(a.result.thermals),
            "inside_fit": sum(inside(th.east_m, th.north_m, th) for th in off.thermals),
            "inside_filter": sum(inside(th.filtered_east_m, th.filtered_north_m, th) for th in off.thermals),
            "median_centre_to_centroid_m": float(np.median([math.hypot(th.east_m - th.circle_east_m,
                                                                        th.north_m - th.circle_north_m)
                                                             for th in off.thermals])),
            "centre_bounded": sum(th.fit.centre_status == CENTRE_BOUNDED for th in off.thermals),
            "centre_outside": sum(th.fit.centre_status == CENTRE_OUTSIDE for th in off.thermals),
            "strength_not_measured": sum(not th.strength_measured for th in off.thermals),
            "radius_not_measured": sum(not th.radius_measured for th in off.thermals),
            "min_mean_climb_mps": min(th.mean_climb_mps for th in off.thermals),
            "offline_s": dt,
            "outside": [{"thermal": th.index, "start_s": th.start_s, "duration_s": th.duration_s, "turns": th.turns,
                         "circle_radius_m": th.circle_radius_m,
                         "distance_circle_radii": math.hypot(th.east_m - th.circle_east_m, th.north_m - th.circle_north_m)
                         / th.circle_radius_m} for th in off.thermals if not inside(th.east_m, th.north_m, th)]})
        if name in ("igc_lib_napret.igc", "xcsoar_0asljd01.igc"):
            plot_thermals(a, out / f"thermals_{Path(name).stem}.png")
        bounded = [th for th in off.thermals if th.centre_status == CENTRE_BOUNDED]
        if bounded:
            free = offline_thermals(fl, a.result, w_fit_mps=None if a.netto is None else a.netto.w_raw_mps,
                                    fit_config=ThermalFitConfig(centre_bound_factor=None))
            rows[-1]["bounded"] = [_bounded_figure(a, th, next(f for f in free.thermals if f.start_s == th.start_s),
                                                   out / f"bounded_{Path(name).stem}_T{th.index}.png")
                                   for th in bounded]
    return rows


def _climb_samples(a, th):
    """The fit's samples of a thermal (as offline_thermals takes them): air-frame positions and
    the energy rate before its low-pass, NaN where the filter did not use the sample."""
    tel = a.flight.telemetry
    de, dn = a.result.wind.displacement(tel.time_s)
    c = next(c for c in a.offline.climbs if c.start_s == th.start_s and c.end_s == th.end_s)
    w = np.full(tel.time_s.size, np.nan)
    src = a.result.w_hat_mps if a.netto is None else a.netto.w_raw_mps[a.result.index]
    w[a.result.index] = src
    sl = slice(c.start, c.end + 1)
    e, n, z = (tel.east_m - de)[sl], (tel.north_m - dn)[sl], w[sl]
    ok = np.isfinite(e) & np.isfinite(n) & np.isfinite(z)
    return e[ok], n[ok], z[ok], (float(np.interp(0.5 * (th.start_s + th.end_s), tel.time_s, de)),
                                 float(np.interp(0.5 * (th.start_s + th.end_s), tel.time_s, dn)))


def _profile(fit, model, e, n, z, origin, unit, distances):
    """-2 ln posterior (the fit's noise and priors) with the centre at ``origin + d unit + s perp``,
    minimised over W, R and the perpendicular offset s, for each d: the profile along the
    direction from the circles' centroid to the data's optimum."""
    from scipy.optimize import minimize

    from thermaltrack.models.filter_models import get_filter_model

    h = get_filter_model(model).measure
    perp = np.array([-unit[1], unit[0]])
    (wl, wh), (rl, rh) = ThermalFitConfig().strength_bounds_mps, ThermalFitConfig().radius_bounds_m

    def cost(th):
        r = (h(th, e, n) - z) / fit.sigma_mps
        d = (th - fit.prior_mean) / fit.prior_sd
        return float(r @ r + d @ d)

    out = []
    for d in distances:
        def f(p, d=d):
            if not (wl <= p[0] <= wh and rl <= p[1] <= rh):
                return 1e12
            return cost(np.array([p[0], p[1], *(origin + d * unit + p[2] * perp)]))
        best = min((minimize(f, [fit.state[0], r0, 0.0], method="Nelder-Mead",
                             options={"xatol": 1e-3, "fatol": 1e-5, "maxiter": 4000})
                    for r0 in (fit.state[1], 0.5 * fit.state[1], 2.0 * fit.state[1])), key=lambda r: r.fun)
        out.append(best.fun)
    return np.array(out)


def _bounded_figure(a, th, old, path: Path) -> dict:
    """A thermal whose centre the circles bounded: its circles, the centre without the bound
    (before) and with it (now), each with its 95 % ellipse; and the profile of the posterior
    along the direction from the circles' centroid to the data's optimum."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e, n, z, dm = _climb_samples(a, th)
    o = np.array([th.circle_east_m - dm[0], th.circle_north_m - dm[1]])      # air frame
    r = th.circle_radius_m
    ub = np.asarray(th.fit.unbounded_centre_m)
    unit = (ub - o) / np.hypot(*(ub - o))
    dist = np.linspace(0.0, 2.5 * r, 41)
    prof = _profile(old.fit, a.result.model, e, n, z, o, unit, dist)
    cmin = min(float(prof.min()), _profile(old.fit, a.result.model, e, n, z, o, unit, [np.hypot(*(ub - o))])[0])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.8), layout="constrained")
    sc = ax.scatter(e - o[0], n - o[1], c=z, s=6, cmap="RdYlBu_r", vmin=-1, vmax=5)
    ax.plot(e - o[0], n - o[1], "-", color="0.7", lw=0.4, zorder=0)
    ang = np.linspace(0, 2 * np.pi, 120)
    ax.plot(r * np.cos(ang), r * np.sin(ang), "k:", lw=1.0, label=f"circled area (one circle radius, {r:.0f} m)")
    ax.plot(0, 0, "kx", ms=7)
    k = math.sqrt(chi2_2dof(0.95))
    for rec, st, col, lab in ((old, old.fit.state, "0.35", "before: the fit without the bound"),
                              (th, th.fit.state, "m", "now: bounded by the circles")):
        vals, vecs = np.linalg.eigh(np.asarray(rec.fit.centre_cov_m2))
        pts = vecs @ (np.sqrt(np.maximum(vals, 0.0))[:, None] * np.stack([np.cos(ang), np.sin(ang)])) * k
        c = st[2:] - o
        ax.plot(c[0] + pts[0], c[1] + pts[1], "-", color=col, lw=1.2)
        ax.plot(c[0], c[1], "+", color=col, ms=12, mew=2, label=f"{lab} ({np.hypot(*c) / r:.2f} r), 95 % ellipse")
    ax.set_aspect("equal")
    ax.set_xlabel("east of the circles' centroid [m], air-mass frame")
    ax.set_ylabel("north [m]")
    ax.legend(fontsize=6, loc="lower left")
    fig.colorbar(sc, ax=ax, shrink=0.8, label="raw netto [m/s]")
    bx.plot(dist / r, prof - cmin, "k-")
    bx.axvline(1.0, color="k", ls=":", lw=1.0, label="edge of the circled area")
    bx.axvline(np.hypot(*(ub - o)) / r, color="0.35", ls="--", lw=1.0, label="the fit before (its iteration's end)")
    bx.axhline(chi2_1dof(0.95), color="r", ls="--", lw=0.8, label="chi2(1) 95 % (3.84): the bound gives way above")
    bx.set_xlabel("centre's distance from the circles' centroid, toward the fit before [circle radii]")
    bx.set_ylabel("-2 ln posterior - its minimum\n(profiled over W, R and the offset across)")
    bx.set_ylim(-0.5, 20.0)
    bx.legend(fontsize=7)
    fig.suptitle(f"{Path(a.flight.telemetry.source).name} T{th.index} ({th.start_s:.0f}-{th.end_s:.0f} s, "
                 f"{th.turns:.1f} turns, {r:.0f} m loops): the lift fixes the gradient's direction, the distance "
                 f"beyond the loops hardly", fontsize=8)
    save_figure(fig, path)
    return {"thermal": th.index, "start_s": th.start_s, "end_s": th.end_s, "turns": th.turns, "circle_radius_m": r,
            "unbounded_distance_circle_radii": float(np.hypot(*(ub - o)) / r), "bound_cost": th.fit.bound_cost,
            "bounded_minus_unbounded_m": float(np.hypot(*(th.fit.state[2:] - ub))),
            "ellipse_before_m": list(old.ellipse_m), "ellipse_now_m": list(th.ellipse_m),
            "radius_before_m": float(old.radius_m), "radius_now_m": float(th.radius_m),
            "profile_distance_circle_radii": (dist / r).round(4).tolist(), "profile_cost": (prof - cmin).round(4).tolist(),
            "figure": path.name}


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path("docs/figures/trust")
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        syn = synthetic(Path(tmp))
    rr = real(out)
    summary = {"synthetic": syn, "real": rr, "by_group": {}, "offsets_fraction_of_circle_radius": list(OFFSETS),
               "fix_s": list(FIX_S), "ellipse_probability": 0.95}
    for grp, sel in (("sailplanes_and_hang_glider", lambda r: not r["class"].startswith("paraglider")),
                     ("paragliders", lambda r: r["class"].startswith("paraglider"))):
        for frac in OFFSETS:
            rows = [r for r in syn if sel(r) and abs(r["offset_m"] - frac * GLIDER_CLASSES[r["class"]].orbit_radius_m) < 1e-9]
            summary["by_group"][f"{grp}/offset {frac:g} r"] = {
                "n": len(rows), **{f"median_{k}": float(np.median([r[k] for r in rows]))
                                  for k in ("fit_error_m", "filter_error_m", "smoothed_error_m", "unbounded_error_m")},
                "inside_95": sum(r["inside_95"] for r in rows),
                "centre_bounded": sum(r["centre_status"] == CENTRE_BOUNDED for r in rows),
                "centre_outside": sum(r["centre_status"] == CENTRE_OUTSIDE for r in rows)}
    n_in = sum(r["inside_95"] for r in syn)
    summary["coverage_95"] = {"inside": n_in, "n": len(syn), "fraction": n_in / len(syn)}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary["by_group"], indent=1))
    for r in rr:
        print(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
