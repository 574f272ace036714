"""Speed of the thermal filter's implementations, side by side on identical data.

    python benchmarks/run.py [--quick] [--out benchmarks/results.json]

Every row runs the same filter (TABLE_4_1, Wharington) on the same noisy samples of the
thesis's circling path (600 samples at 20 Hz, repeated as needed), from Python, on this
machine. Streaming rows time one update call at a time (the median over calls is what a
real-time loop sees); whole-array and batched rows time one call over many updates and
divide. The batch least-squares row times one fit of the full 90-sample queue.

Writes ``benchmarks/results.json`` (CPU model, library versions, every row) and prints a
markdown table (us per update, updates per second, ratio to filterpy).

``--track`` times ``thermaltrack track`` instead, as a user runs it (a new Python process,
CLI start included), with and without figures, on the real flights, beside the peer
that can be installed here: igc_lib is not on PyPI, so the peer is aerofiles' IGC parser
plus the plain circling detector igc_lib's rule is (``flightlog.circling``), also in a
new process. The package's bytecode is compiled first (what ``pip install`` does), so a
process does not compile our modules again. Writes ``benchmarks/track_results.json`` (or
``--out``), with whether the machine had an idle second core for track's forked output
work (report/background.py) at the start and the end.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from thermaltrack import ThermalUKF, __version__, presets  # noqa: E402
from thermaltrack.estimation import kernels  # noqa: E402
from thermaltrack.estimation.batch_fit import BatchThermalFit  # noqa: E402
from thermaltrack.estimation.ekf import ThermalEKF  # noqa: E402
from thermaltrack.estimation.thermal_ukf import thermal_step_reference  # noqa: E402
from thermaltrack.models import wharington  # noqa: E402
from thermaltrack.sim.paths import circling  # noqa: E402

PRESET = presets.TABLE_4_1
DT = 0.05


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions() -> dict:
    out = {"python": platform.python_version(), "thermaltrack": __version__}
    for name in ("numpy", "scipy", "numba", "filterpy"):
        try:
            out[name] = __import__(name).__version__
        except Exception:  # noqa: BLE001 - a missing library is reported, not fatal
            out[name] = None
    return out


def data(T: int, seed: int = 0):
    p = circling()
    reps = -(-T // p.east_m.size)
    e = np.tile(p.east_m, reps)[:T]
    n = np.tile(p.north_m, reps)[:T]
    z = wharington(e - 500.0, n - 500.0, 3.0, 150.0) + np.random.default_rng(seed).normal(0, 0.1, T)
    return e, n, z


def time_calls(fn, args_list) -> np.ndarray:
    """Per-call times [s] of fn(*args) over args_list, perf_counter resolution."""
    clock = time.perf_counter
    out = []
    for args in args_list:
        t0 = clock()
        fn(*args)
        out.append(clock() - t0)
    return np.array(out)


def streaming(fn, args_list, windows: int = 5) -> tuple[float, float]:
    """(lowest, median) over ``windows`` separate windows of the median call time [s] of
    fn(*args) over args_list. The median of a window is what a real-time loop sees; this
    VM's speed changes within seconds, so the lowest window is the machine undisturbed and
    the median window what a run is likely to see (the table shows both)."""
    meds = [float(np.median(time_calls(fn, args_list))) for _ in range(windows)]
    return min(meds), float(np.median(meds))


def time_loop(fn, args_list) -> float:
    """Mean time per call [s] of a tight loop (no per-call timer overhead)."""
    clock = time.perf_counter
    t0 = clock()
    for args in args_list:
        fn(*args)
    return (clock() - t0) / len(args_list)


RUNS = 9


def best_of(fn, runs: int = RUNS) -> tuple[float, float]:
    """(shortest, median) of ``runs`` timed calls of ``fn()`` [s]. The machine is shared:
    the best run is the one least disturbed by other work, the median what a run is
    likely to see; the table shows both."""
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out), float(np.median(out))


def bench(quick: bool) -> list[dict]:
    rows = []
    Ts = 600 if quick else 3000
    e, n, z = data(Ts)
    args = list(zip(e.tolist(), n.tolist(), z.tolist(), [DT] * Ts))

    def row(name, kind, per_update_s, note, median_s=None):
        rows.append({"name": name, "kind": kind, "us_per_update": per_update_s * 1e6,
                     "median_us": None if median_s is None else median_s * 1e6,
                     "updates_per_s": 1.0 / per_update_s, "note": note})  # fmt: skip
        print(f"  {name:<44} {per_update_s * 1e6:10.3f} us", flush=True)

    # filterpy 2.0.0's UKF, same filter (sigma points redrawn after predict, as ours)
    try:
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        pts = MerweScaledSigmaPoints(4, alpha=PRESET.alpha, beta=PRESET.beta, kappa=PRESET.kappa)

        def hx(s, east, north):  # eq. 3.33 written the way a filterpy user would (scalar math)
            return np.array([s[0] * math.exp(-((east - s[2]) ** 2 + (north - s[3]) ** 2) / s[1] ** 2)])

        ukf = UnscentedKalmanFilter(dim_x=4, dim_z=1, dt=DT, hx=hx, fx=lambda s, dt: s, points=pts)
        ukf.x = PRESET.initial_state(e[0], n[0]).copy()
        ukf.P = PRESET.initial_covariance_matrix.copy()
        ukf.Q = PRESET.process_noise_matrix(DT)
        ukf.R = np.array([[PRESET.measurement_noise]])

        def fp_update(ee, nn, zz, dt):
            ukf.predict()
            ukf.sigmas_f = pts.sigma_points(ukf.x, ukf.P)
            ukf.update(np.array([zz]), east=ee, north=nn)

        k = 100 if quick else 300
        b, m = streaming(fp_update, args[:k])
        row("filterpy UnscentedKalmanFilter (streaming)", "streaming", b, "filterpy predict+update per sample", m)
    except ImportError:
        print("  filterpy not installed: its row is skipped")

    # the generic numpy UKF, the readable reference (thermal_step_reference)
    ref = ThermalUKF(PRESET, backend="numpy")
    ref.reset(e[0], n[0])
    k = 100 if quick else 300
    b, m = streaming(ref.update, args[:k])
    row("generic numpy UKF, ThermalUKF(backend='numpy')", "streaming", b, "thermal_step_reference on ukf_predict/ukf_update", m)
    x, P = ref._x.copy(), ref._P.copy()
    step_args = [(x, P, np.array([a[0]]), np.array([a[1]]), np.array([a[2]]), np.array([DT]), PRESET, ref.model, ref.points) for a in args[:k]]
    b, m = streaming(thermal_step_reference, step_args)
    row("thermal_step_reference (bare function)", "streaming", b, "no ThermalUKF wrapper", m)

    # compiled: the public object path, then the lean call
    f = ThermalUKF(PRESET)
    f.reset(e[0], n[0])
    f.update(*args[0])
    b, m = streaming(f.update, args)
    row("ThermalUKF.update (numba, streaming)", "streaming", b, "public API, returns a new [4] array", m)
    loop = time_loop(f.update, args * 3)
    row("ThermalUKF.update (numba, tight loop mean)", "streaming", loop, "mean of a loop without per-call timer")
    p = kernels.pack_params(f.preset, f.model, f.points)
    s = kernels.new_state(1, p)[0]
    su = kernels.stream_update
    su(p, s, *args[0])
    lean = [(p, s) + a for a in args]
    b, m = streaming(su, lean)
    row("kernels.stream_update (numba, lean streaming)", "streaming", b, "one dispatch, scalars in, status out", m)
    loop = time_loop(su, lean * 3)
    row("kernels.stream_update (numba, tight loop mean)", "streaming", loop, "mean of a loop without per-call timer")
    # the compiled entry ThermalUKF.update calls: the buffer [params, row] by its address
    entry = kernels.stream_entry()
    buf = np.concatenate([p, kernels.new_state(1, p)[0]])
    addr = buf.ctypes.data
    entry(addr, *args[0])
    at = [(addr,) + a for a in args]
    b, m = streaming(entry, at)
    row("kernels.stream_entry() (compiled entry, buffer by address)", "streaming", b, "what ThermalUKF.update calls; no dispatch", m)
    # A/B of the private numba API alone: the same compiled function on the same buffer through
    # its dispatcher (public API), which resolves the argument types on every call
    b, m = streaming(kernels.stream_update_at, at)
    row("kernels.stream_update_at (dispatcher, buffer by address)", "streaming", b,
        "as the row above without numba's private entry point", m)

    # whole-array run over a flight (one filter), full history kept
    T = 200_000 if not quick else 20_000
    E, N, Z = data(T, seed=1)
    g = ThermalUKF(PRESET)
    g.reset(E[0], N[0])
    g.run(E[:10], N[:10], Z[:10], DT)  # compile / load
    def run_one():
        g.reset(E[0], N[0])
        g.run(E, N, Z, DT)

    b, m = best_of(run_one)
    row(f"ThermalUKF.run, one filter, T={T} (numba)", "whole-array", b / T, f"history of state, covariance, flags kept; best of {RUNS}", m / T)
    E1, N1, Z1, dt1 = E[:, None].copy(), N[:, None].copy(), Z[:, None].copy(), np.full((T, 1), DT)
    b, m = best_of(lambda: kernels.run_filters(p, kernels.new_state(1, p), E1, N1, Z1, dt1, keep="none"))
    row(f"kernels.run_filters, one filter, T={T}, no history", "whole-array", b / T, f"final state only; one filter is a serial chain; best of {RUNS}", m / T)

    # batched: many independent filters
    M = 10_000 if not quick else 2_000
    Tb = 200 if not quick else 50
    rng = np.random.default_rng(2)
    off = rng.uniform(-50, 50, (1, M))
    Eb = np.ascontiguousarray(E[:Tb, None] + off)
    Nb = np.ascontiguousarray(N[:Tb, None] + off[:, ::-1])
    Zb = np.ascontiguousarray(Z[:Tb, None] + rng.normal(0, 0.1, (Tb, M)))
    dtb = np.full((Tb, M), DT)
    kernels.run_filters(p, kernels.new_state(M, p), Eb[:2], Nb[:2], Zb[:2], dtb[:2], keep="none")  # compile / load
    b, m = best_of(lambda: kernels.run_filters(p, kernels.new_state(M, p), Eb, Nb, Zb, dtb, keep="none"))
    row(f"kernels.run_filters, M={M} filters x T={Tb}, no history", "batched", b / (M * Tb), f"SIMD lanes, parallel over chunks ({os.cpu_count()} cores); best of {RUNS}", m / (M * Tb))
    b, m = best_of(lambda: kernels.run_filters(p, kernels.new_state(M, p), Eb, Nb, Zb, dtb, keep="state"))
    row(f"kernels.run_filters, M={M} x T={Tb}, state history", "batched", b / (M * Tb), f"per-step reported state kept; best of {RUNS}", m / (M * Tb))
    # the closed-loop preset: clamps, soft resets (the reset test runs in every lane)
    g44 = ThermalUKF(presets.TABLE_4_4_WHARINGTON)
    p44 = kernels.pack_params(g44.preset, g44.model, g44.points)
    kernels.run_filters(p44, kernels.new_state(M, p44), Eb[:2], Nb[:2], Zb[:2], dtb[:2], keep="none")
    b, m = best_of(lambda: kernels.run_filters(p44, kernels.new_state(M, p44), Eb, Nb, Zb, dtb, keep="none"))
    row(f"kernels.run_filters, TABLE_4_4_WHARINGTON, M={M} x T={Tb}", "batched", b / (M * Tb), f"clamps and soft-reset test; best of {RUNS}", m / (M * Tb))
    fb = ThermalUKF(PRESET, batch=M)
    fb.reset(Eb[0], Nb[0])
    fb.update(Eb[0], Nb[0], Zb[0], DT)

    def stream_batch():
        for k in range(Tb):
            fb.update(Eb[k], Nb[k], Zb[k], DT)

    b, m = best_of(stream_batch)
    row(f"ThermalUKF(batch={M}).update, streaming batch", "batched", b / (M * Tb), f"one call per time step for all filters; best of {RUNS}", m / (M * Tb))
    fr = ThermalUKF(PRESET, batch=1000, backend="numpy")
    fr.reset(Eb[0, :1000], Nb[0, :1000])
    t0 = time.perf_counter()
    for k in range(20):
        fr.update(Eb[k, :1000], Nb[k, :1000], Zb[k, :1000], DT)
    row("ThermalUKF(batch=1000, backend='numpy').update", "batched", (time.perf_counter() - t0) / (1000 * 20), "vectorised numpy reference")

    # EKF and the batch fit
    ekf = ThermalEKF(PRESET)
    ekf.reset(e[0], n[0])
    b, m = streaming(ekf.update, args[: 100 if quick else 300])
    row("ThermalEKF.update (numpy, streaming)", "streaming", b, "analytic Jacobian, Joseph form", m)
    eb, nb, zb = data(1200 if quick else 3900, seed=3)
    bargs = list(zip(eb.tolist(), nb.tolist(), zb.tolist(), [DT] * eb.size))
    bf = BatchThermalFit(PRESET)
    bf.reset(eb[0], nb[0])
    for a in bargs[:900]:
        bf.update(*a)  # fills the 90-sample queue (every tenth sample)
    fits = []
    for a in bargs[900:]:
        before = bf.n_fits
        t0 = time.perf_counter()
        bf.update(*a)
        if bf.n_fits > before:
            fits.append(time.perf_counter() - t0)
    med = float(np.median(fits))
    row("BatchThermalFit, one fit of a full 90-sample queue", "batch-fit", med, "least_squares + analytic Jacobian, warm start; one fit per 10 samples", med)

    # The closed loop's real-time factor on one core: one aircraft on Table 4.3's route, the
    # whole pipeline (aircraft, sensors, energy rate, filter, controller). "us per update" is
    # wall time per simulated second; "updates/s" is then the real-time factor.
    from thermaltrack.sim.closedloop import WHARINGTON_RUN, run_closed_loop
    from thermaltrack.sim.jsbsim_aircraft import jsbsim_available

    sim_s = 60.0 if quick else 200.0
    for ac in ("point-mass", "minisgs") if jsbsim_available() else ("point-mass",):
        cfg = WHARINGTON_RUN.replace(duration_s=sim_s, aircraft=ac)
        b, m = best_of(lambda: run_closed_loop(cfg, seeds=(0,)), runs=3)
        row(f"closed loop, {ac}, 1 aircraft (real-time factor)", "closed-loop", b / sim_s,
            f"{sim_s:g} s of Table 4.3's route at 1 Hz telemetry; updates/s = simulated s per wall s", m / sim_s)
    return rows


def markdown(rows: list[dict], meta: dict) -> str:
    fp = next((r for r in rows if r["name"].startswith("filterpy")), None)
    lines = [
        f"Measured by `make bench` on {meta['cpu']} ({meta['cpu_count']} cores), Python {meta['versions']['python']}, "
        f"numpy {meta['versions']['numpy']}, numba {meta['versions']['numba']}, filterpy {meta['versions']['filterpy']}, {meta['date']}; "
        f"load average {meta['load_average_at_start'][0]:.2f} at the start, {meta['load_average_at_end'][0]:.2f} at the end.",
        "",
        "| implementation | kind | us per update | updates/s | speed-up vs filterpy | median window/run, us |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        ratio = f"{fp['us_per_update'] / r['us_per_update']:.1f}x" if fp else "n/a"
        med = "" if r["median_us"] is None or r["kind"] in ("batch-fit", "closed-loop") else f"{r['median_us']:.3g}"
        lines.append(f"| {r['name']} | {r['kind']} | {r['us_per_update']:.3g} | {r['updates_per_s']:.3g} | {ratio} | {med} |")
    lines += ["", "Streaming rows: the median of individually timed calls, in the lowest of 5 separate windows "
              "(last column: the median window); \"tight loop mean\": a loop's mean, without the timer's own ~0.1 us. "
              f"Whole-array and batched rows: the best of {RUNS} runs (last column: the median run). "
              "Batch-fit row: the median fit, made once per ten 20 Hz samples. "
              "Closed-loop rows: wall time per simulated second (best of 3), so updates/s is the real-time factor "
              "on one core (JSBSim: the minisgs flown at 120 Hz by the inner loops)."]
    return "\n".join(lines)


PEER = """
import sys
from aerofiles.igc import Reader
sys.path.insert(0, {src!r})
import numpy as np
from thermaltrack.geo import HomePoint, geodetic_to_enu
from thermaltrack.flightlog.circling import detect_circling
with open({path!r}, encoding="latin-1") as fh:
    fixes = Reader().read(fh)["fix_records"][1]
t = np.array([f["time"].hour * 3600 + f["time"].minute * 60 + f["time"].second for f in fixes], float)
lat = np.array([f["lat"] for f in fixes]); lon = np.array([f["lon"] for f in fixes])
alt = np.array([f["pressure_alt"] or f["gps_alt"] for f in fixes], float)
e, n, _ = geodetic_to_enu(lat, lon, np.zeros_like(lat), HomePoint(lat[0], lon[0], 0.0))
print(len(detect_circling(t - t[0], e, n, alt)))
"""


#: the bench's 5-hour flight (issue 18: "a 5-hour, 5,000-fix flight"): a sailplane on a
#: straight 600 km task with a thermal every 7 km, a fix every 3.5 s (tests/_synthetic_igc.py,
#: the synthetic flights' generator; seeded, so the same file every time)
SYNTHETIC_5H = HERE.parent / "out" / "bench_track" / "synthetic_5h.igc"


def synthetic_5h_flight() -> Path:
    """Write :data:`SYNTHETIC_5H` once (about 6 CPU s) and return its path."""
    if SYNTHETIC_5H.exists():
        return SYNTHETIC_5H
    sys.path.insert(0, str(HERE.parent / "tests"))
    from _synthetic_igc import SAILPLANE, Thermal, fly, write_igc

    rng = np.random.default_rng(5)
    thermals = tuple(Thermal(7000.0 * (k + 1) + rng.uniform(-500, 500), rng.uniform(-300, 300),
                             float(rng.uniform(150, 300))) for k in range(60))
    truth = fly(SAILPLANE, thermals, duration_s=18000.0, dt_s=0.5, route_m=((-1000.0, 0.0), (600000.0, 0.0)),
                start_height_m=1500.0, model="wharington", strength_mps=3.5, radius_m=150.0)
    SYNTHETIC_5H.parent.mkdir(parents=True, exist_ok=True)
    tmp = SYNTHETIC_5H.with_name(f".{SYNTHETIC_5H.name}.tmp")
    write_igc(tmp, truth, fix_s=3.5)
    os.replace(tmp, SYNTHETIC_5H)
    return SYNTHETIC_5H


def bench_track(runs: int) -> list[dict]:
    """Wall-clock seconds of whole processes, best and median of ``runs``, and their CPU
    seconds (user + system of the child: what the machine's load does not inflate much,
    on a machine shared with other work)."""
    import compileall
    import resource
    import subprocess
    import tempfile

    # the package's bytecode, as `pip install` writes it for a user: without it (a source
    # tree run with PYTHONDONTWRITEBYTECODE=1, as on the shared machine) every process
    # compiles the ~130 modules it imports again (0.08 CPU s of `track`; docs/flights.md, "Speed")
    compileall.compile_dir(str(HERE.parent / "src" / "thermaltrack"), quiet=1)
    data = HERE.parent.parent / "shared" / "flightdata"
    py = sys.executable
    env = dict(os.environ, PYTHONPATH=str(HERE.parent / "src"), MPLBACKEND="Agg")
    # and the dataclasses' compiled methods beside them (thermaltrack/_dataclass_code.py:
    # what a first run writes where bytecode is written; 20-30 ms of each `track`)
    subprocess.run([py, "-m", "thermaltrack._compile_dataclasses"], env=env, check=True, capture_output=True)
    out = []
    flights = [synthetic_5h_flight()] + [data / name for name in ("xcsoar_0asljd01.igc", "igc_lib_olsztyn.igc",
                                                                  "igc_lib_napret.igc")]
    for path in flights:
        if not path.exists():
            continue
        name = path.name
        n_fixes = sum(1 for line in path.read_bytes().splitlines() if line.startswith(b"B"))
        with tempfile.TemporaryDirectory() as tmp:
            cmds = {
                "thermaltrack track (figures)": [py, "-m", "thermaltrack", "track", str(path), "--out", tmp, "--quiet"],
                "thermaltrack track --no-figures": [py, "-m", "thermaltrack", "track", str(path), "--out", tmp,
                                                    "--quiet", "--no-figures"],
                "peer: aerofiles + circling rule": [py, "-c", PEER.format(src=str(HERE.parent / "src"), path=str(path))],
                "python -c 'import numpy' (floor)": [py, "-c", "import numpy"],
            }
            for label, cmd in cmds.items():
                times, cpu = [], []
                for _ in range(runs):
                    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    t0 = time.perf_counter()
                    subprocess.run(cmd, env=env, check=True, capture_output=True)
                    times.append(time.perf_counter() - t0)
                    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    cpu.append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
                out.append({"flight": name, "fixes": n_fixes, "what": label, "best_s": min(times),
                            "median_s": float(np.median(times)), "cpu_best_s": min(cpu),
                            "cpu_median_s": float(np.median(cpu)), "load_average": list(os.getloadavg())})
                print(f"  {name:<24} {label:<36} wall best {min(times):6.2f} s median {np.median(times):6.2f} s; "
                      f"cpu best {min(cpu):6.2f} s median {np.median(cpu):6.2f} s", flush=True)
    return out


def _aot_built() -> bool:
    """Whether the one-filter kernel is built ahead of time (estimation/kernel_aot.py)."""
    from thermaltrack.estimation import kernel_aot

    return kernel_aot.load() is not None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    ap.add_argument("--out", default=None,
                    help="results file (default benchmarks/results.json; with --track, benchmarks/track_results.json)")
    ap.add_argument("--track", action="store_true", help="time `thermaltrack track` and its peer instead")
    ap.add_argument("--runs", type=int, default=5, help="--track: processes per command")
    ap.add_argument("--archive", action="store_true",
                    help="also the thermal-map rows (reader vs aerofiles, pipeline, 1 vs 2 workers, hotspots found; "
                         "docs/maps.md)")
    ap.add_argument("--archive-only", action="store_true", help="only the thermal-map rows (the filter rows kept from --out)")
    ap.add_argument("--archive-flights", type=int, default=2000, help="synthetic archive size (default 2000)")
    ap.add_argument("--archive-big", type=int, default=0, help="also a run over an archive of this many flights (memory)")
    ap.add_argument("--archive-dir", default=str(HERE.parent / "out" / "bench_archive"))
    ap.add_argument("--archive-subset", type=int, default=0,
                    help="flights of the 1- against 2-worker rows (default 0: the whole archive)")
    ap.add_argument("--archive-speed-only", action="store_true",
                    help="only the reader, pipeline and 1- against 2-worker rows (no hotspot or memory run)")
    args = ap.parse_args(argv)
    if args.track:
        from thermaltrack.report import background

        load0, idle0 = list(os.getloadavg()), background.available()
        rows = bench_track(args.runs)
        res = {"meta": {"cpu": cpu_model(), "cpu_count": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
                        "load_average_at_start": load0, "load_average_at_end": list(os.getloadavg()),
                        "runs": args.runs, "one_filter_built_ahead_of_time": _aot_built(),
                        "package_bytecode_compiled": True,
                        "outputs_forked_at_start_and_end": [idle0, background.available()]}, "rows": rows}
        out = Path(args.out) if args.out else HERE / "track_results.json"
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(json.dumps(res, indent=2) + "\n")
        os.replace(tmp, out)
        print(f"wrote {out}")
        return 0
    meta = {
        "cpu": cpu_model(), "cpu_count": os.cpu_count(), "platform": platform.platform(),
        "versions": versions(), "date": time.strftime("%Y-%m-%d"), "quick": args.quick,
        "numba_threads": __import__("numba").get_num_threads() if kernels.NUMBA_AVAILABLE else None,
        "load_average_at_start": list(os.getloadavg()),
    }  # fmt: skip
    print(f"thermaltrack benchmarks on {meta['cpu']} ({meta['cpu_count']} cores)")
    out = Path(args.out) if args.out else HERE / "results.json"
    before: dict = json.loads(out.read_text()) if out.exists() else {}
    # the tables docs/ quotes stay: an --archive-only run keeps the filter rows of the last
    # full run; a full run keeps the last one's as previous_make_bench, and every other key
    doc: dict = {k: v for k, v in before.items() if args.archive_only or k not in ("meta", "rows", "markdown")}
    if not args.archive_only:
        rows = bench(args.quick)
        meta["load_average_at_end"] = list(os.getloadavg())
        table = markdown(rows, meta)
        print()
        print(table)
        if before.get("rows"):
            doc["previous_make_bench"] = {k: before[k] for k in ("meta", "rows", "markdown") if k in before}
        doc.update({"meta": meta, "rows": rows, "markdown": table})
    if args.archive or args.archive_only:
        from archive import bench_archive
        from archive import markdown as archive_markdown

        partial = out.with_name(out.stem + ".archive-partial.json")   # what a run stopped early measured
        res = bench_archive(Path(args.archive_dir), args.archive_flights, big=args.archive_big, quick=args.quick,
                            save=partial, subset=args.archive_subset, speed_only=args.archive_speed_only)
        res["meta"] = {**meta, "load_average_at_end": list(os.getloadavg())}
        res["markdown"] = archive_markdown(res)
        print()
        print(res["markdown"])
        old = doc.get("archive") or {}
        if old.get("rows"):   # the runs docs/maps.md quotes stay, the last make bench as previous_make_bench
            res["previous_make_bench"] = {k: old[k] for k in ("rows", "meta", "note", "accuracy") if k in old}
            for k, v in old.items():
                if k not in res and k not in ("rows", "meta", "note", "accuracy", "markdown", "n_flights", "n_fixes",
                                              "memory_figure", "previous_make_bench"):
                    res[k] = v
        doc["archive"] = res
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2, default=str) + "\n")
    os.replace(tmp, out)
    if args.archive or args.archive_only:
        partial.unlink(missing_ok=True)    # all of it is in ``out`` now
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
