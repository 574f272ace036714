"""The one-filter loop built ahead of time (estimation/kernel_aot.py) is the JIT's loop:
the same bits on every path of the step (plain updates, soft resets, NaN samples, the
drift, a refused wind, the gate), and ``thermaltrack track`` runs it without numba. The
map's kernels built ahead of time give the JIT's results on the synthetic archive and every
shared flight, with their own error model (IEEE division), and a call whose arguments do not
match the build goes to the JIT rather than to a wrong number."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _flightdata import flight_file
from thermaltrack import ThermalUKF, presets
from thermaltrack.estimation import kernel_aot

kernels = pytest.importorskip("thermaltrack.estimation.kernels")
pytestmark = pytest.mark.skipif(not kernels.NUMBA_AVAILABLE, reason="numba not installed")
SRC = str(Path(__file__).resolve().parents[1] / "src")


@pytest.fixture(scope="module")
def aot():
    try:
        kernel_aot.build()  # a no-op once built for these sources (about 30 s the first time)
    except RuntimeError as exc:  # no C compiler, or a numba without numba.pycc: the JIT stays the path
        pytest.skip(f"the kernels cannot be compiled ahead of time here: {exc}")
    kernel_aot._loaded = False
    module = kernel_aot.load()
    assert module is not None
    return module


def _inputs(seed: int, T: int = 3000):
    """Circles round a drifting thermal, a 1.5 km excursion (soft resets) and back, an
    outlier the gate refuses, NaN samples, and a wind that is refused for a few steps."""
    rng = np.random.default_rng(seed)
    t = np.arange(T, dtype=float)
    away = (t > 1200) & (t < 1500)
    e = 120.0 * np.cos(0.21 * t) + 0.8 * t + np.where(away, 1500.0, 0.0) + rng.normal(0, 3, T)
    n = 120.0 * np.sin(0.21 * t) + rng.normal(0, 3, T)
    d2 = (e - 0.8 * t) ** 2 + n**2
    z = 2.5 * np.exp(-d2 / 110.0**2) - 0.6 + rng.normal(0, 0.3, T)
    z[rng.choice(T, 30, replace=False)] = np.nan
    z[2500] = 45.0  # far outside the innovation: gated under a finite gate
    dt = rng.uniform(0.5, 1.5, T)
    we, wn = np.full(T, 0.8), np.full(T, -0.3)
    we[100:105] = np.nan
    return [a[:, None] for a in (e, n, z, dt, we, wn)]


@pytest.mark.parametrize("model", ["wharington", "gedeon"])
@pytest.mark.parametrize("preset", [presets.RECORDED_FLIGHT, presets.RECORDED_FLIGHT_SLOW, presets.TABLE_4_4_WHARINGTON,
                                    presets.TABLE_4_1.replace(name="GATED", innovation_gate=50.0)])
@pytest.mark.parametrize("windy", [False, True])
def test_the_built_loop_gives_the_jit_bits(aot, model, preset, windy):
    f = ThermalUKF(preset=preset, model=model)
    p = kernels.pack_params(f.preset, f.model, f.points)
    e, n, z, dt, we, wn = _inputs(seed=7)
    wind = {"wind_east_mps": we, "wind_north_mps": wn} if windy else {}
    S_jit, S_aot = kernels.new_state(1, p), kernels.new_state(1, p)
    jit = kernels.run_filters(p, S_jit, e, n, z, dt, keep="all", **wind)
    out = kernel_aot.run_one(aot, p, S_aot, e, n, z, dt, **wind)
    for key in jit:
        np.testing.assert_array_equal(out[key], jit[key], err_msg=key)  # NaN where NaN, else bit for bit
    np.testing.assert_array_equal(S_aot, S_jit)  # the row: mean, covariance, counters, last step
    # the paths the test means to cover ran
    assert jit["skipped"].any()
    assert jit["soft_reset"].any() == (preset.reset_radius_factor is not None)
    if preset.name == "GATED":
        assert S_jit[0, kernels.N_GATED] > 0
    if windy:
        assert S_jit[0, kernels.N_BAD_WIND] == 5


def test_the_filter_runs_it_and_the_jit_gives_the_same(aot, monkeypatch):
    e, n, z, dt, we, wn = (a[:, 0] for a in _inputs(seed=3))
    taken = []
    real = kernel_aot.run_one
    monkeypatch.setattr(kernel_aot, "run_one", lambda *a, **k: taken.append(1) or real(*a, **k))
    # this process has the JIT kernels (the rule then takes them): as a fresh `track` process
    monkeypatch.setattr(kernel_aot, "use_for_run", lambda n_steps: True)
    f = ThermalUKF(preset=presets.RECORDED_FLIGHT)
    a = f.run(e, n, z, dt, wind_east_mps=we, wind_north_mps=wn)
    assert taken == [1]  # the built loop ran
    monkeypatch.setattr(kernel_aot, "_loaded", None)  # as if not built: the JIT loop
    g = ThermalUKF(preset=presets.RECORDED_FLIGHT)
    b = g.run(e, n, z, dt, wind_east_mps=we, wind_north_mps=wn)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.covariance, b.covariance)
    assert f.estimate.n_soft_resets == g.estimate.n_soft_resets > 0
    assert f.estimate.n_bad_wind == g.estimate.n_bad_wind == 5
    # and the streaming step after the run continues both the same (JIT entry, lazily made)
    assert np.array_equal(f.update(10.0, 5.0, 1.0, 1.0), g.update(10.0, 5.0, 1.0, 1.0))


def test_the_built_loop_only_where_numbas_start_is_most_of_the_cost(monkeypatch):
    # the JIT kernels loaded (as in this process): their start is paid and their loop is faster
    assert "thermaltrack.estimation.kernels" in sys.modules
    assert not kernel_aot.use_for_run(5_000)
    monkeypatch.delitem(sys.modules, "thermaltrack.estimation.kernels")  # a fresh process's view
    assert kernel_aot.use_for_run(5_000) and kernel_aot.use_for_run(kernel_aot.JIT_PAYS_ABOVE_STEPS - 1)
    assert not kernel_aot.use_for_run(kernel_aot.JIT_PAYS_ABOVE_STEPS)


def test_a_stale_or_disabled_build_is_not_loaded(aot, monkeypatch, tmp_path):
    monkeypatch.setattr(kernel_aot, "_loaded", False)
    monkeypatch.setenv("THERMALTRACK_NO_AOT", "1")
    assert kernel_aot.load() is None
    monkeypatch.delenv("THERMALTRACK_NO_AOT")
    monkeypatch.setattr(kernel_aot, "_loaded", False)
    monkeypatch.setattr(kernel_aot, "_paths", {})   # looked up again
    monkeypatch.setattr(kernel_aot, "module_path", lambda build="filter": tmp_path / "run_one_0000.so")  # no file
    assert kernel_aot.load() is None
    assert ThermalUKF().backend == "numba"  # the JIT, as before the build


def test_the_key_follows_the_kernels_source(aot, monkeypatch, tmp_path):
    here = Path(kernel_aot.__file__).parent
    a = kernel_aot.module_path()
    (tmp_path / "kernels.py").write_bytes((here / "kernels.py").read_bytes() + b"\n# changed\n")
    real = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes",
                        lambda self: real(tmp_path / "kernels.py") if self.name == "kernels.py" else real(self))
    assert kernel_aot.module_path() != a


def test_track_runs_without_numba(aot, tmp_path):
    code = ("import sys\nfrom thermaltrack.cli import main\n"
            f"rc = main(['track', {str(flight_file('igc_lib_napret.igc'))!r}, '--out', {str(tmp_path)!r}, '--quiet', "
            "'--no-figures'])\n"
            "print(rc, ' '.join(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'scipy', 'matplotlib'})))\n")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC, MPLBACKEND="Agg"),
                         capture_output=True, text=True, check=True).stdout.strip().splitlines()
    assert out[-1].strip() == "0"  # exit 0, and none of the three imported
    assert (tmp_path / "thermals.json").exists()


@pytest.mark.parametrize("name", ["igc_lib_napret.igc", "xcsoar_0asljd01.igc"])
def test_the_offline_kernels_built_give_the_jit_thermals(aot, monkeypatch, name):
    # the per-climb fit, the smoother's backward pass, the climbs' and the segments' passes
    # (offline_kernels.py) through the build, then through the JIT: every trusted thermal's
    # numbers, every climb and segment and the smoothed history the same, bit for bit
    from thermaltrack.flightlog.load import load_flight
    from thermaltrack.flightlog.pipeline import analyse_flight

    def thermals():
        a = analyse_flight(load_flight(flight_file(name)))
        return [(t.lat_deg, t.lon_deg, t.strength_mps, t.radius_m, t.centre_cov_m2, t.strength_status)
                for t in a.offline.thermals] + [a.offline.climbs, a.offline.segments,
                                                np.nan_to_num(a.offline.smoothed_state, nan=-1.0).tolist()]

    assert isinstance(kernel_aot.offline_kernels(), kernel_aot._OfflineKernels)
    built = thermals()
    monkeypatch.setattr(kernel_aot, "_loaded", None)
    from thermaltrack.estimation import offline_kernels

    assert kernel_aot.offline_kernels() is offline_kernels
    assert thermals() == built and len(built) >= 3


def test_every_map_kernel_is_in_a_build(aot):
    # the one list (MAP_MODULES, FILTER_MODULES) finds each module's table, and each entry is built
    import importlib

    for modname in kernel_aot.MAP_MODULES + kernel_aot.FILTER_MODULES:
        ns = kernel_aot.compiled(modname)
        assert isinstance(ns, kernel_aot._Built), modname
        table = importlib.import_module(modname).AOT_SIGNATURES
        assert table and all(getattr(ns, name).__doc__.startswith(f"{modname}.{name}, built") for name in table)


def _archive_and_flights(tmp_path, n_flights=12):
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    generate_archive(tmp_path, ArchiveConfig(n_flights=n_flights, n_hotspots=20, seed=3, hotspots_per_flight=(4, 8)))
    data = [(p.name, p.read_bytes()) for p in sorted(tmp_path.rglob("*.igc"))]
    shared = Path(__file__).resolve().parents[2] / "shared" / "flightdata"
    real = [(p.name, p.read_bytes()) for p in sorted(shared.rglob("*")) if p.is_file()] if shared.is_dir() else []
    return data, real


def test_the_map_kernels_built_give_the_jit_catalogue(aot, monkeypatch, tmp_path):
    # the whole per-flight pipeline (reader, circling, wind, netto, filter, records, trusted
    # thermals, cells) through the builds, then through the JIT: every row the same, to the bit
    import importlib
    import pickle

    import thermaltrack.maps.flights as mf

    data, real = _archive_and_flights(tmp_path)

    def outcomes():
        out = []
        for trusted in (True, False):
            cfg = mf.FlightWorkConfig(trusted=trusted)
            out.append(mf.process_many(data, cfg))
            out += [mf.process_many([r], cfg) for r in real]   # one at a time: its own ground level
        return pickle.dumps(out)

    kernel_aot._facades.clear()
    kernel_aot.FALLBACKS.clear()
    built = outcomes()
    assert kernel_aot.FALLBACKS == {}   # every call matched its build: none went to the JIT
    monkeypatch.setattr(kernel_aot, "compiled", importlib.import_module)   # the JIT modules
    monkeypatch.setattr(kernel_aot, "run_one_loops", lambda: kernels._RUN_ONE)
    monkeypatch.setattr(kernel_aot, "_loaded", None)   # offline_kernels(): the JIT module
    assert outcomes() == built
    assert len(real) >= 5 or not (Path(__file__).resolve().parents[2] / "shared" / "flightdata").is_dir()


def test_a_built_kernel_divides_as_numpy(aot):
    # error_model="numpy" kernels built with it (numba.pycc's default raises ZeroDivisionError)
    fk = kernel_aot.compiled("thermaltrack.flightlog.front_kernels")
    from thermaltrack.flightlog import front_kernels as jit

    t = np.array([0.0, 1.0, 1.0, 1.0, 2.0, 3.0])   # repeated times: zero spacings
    e = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0])
    n = np.zeros(6)
    course = np.arctan2(np.diff(e), np.diff(n))
    args = (t, e, n, course, 0.5, 3.0)
    np.testing.assert_array_equal(fk.bearing_rate(*args), jit.bearing_rate(*args))
    from thermaltrack.flightlog import front_passes as jit_fp

    fp = kernel_aot.compiled("thermaltrack.flightlog.front_passes")
    speeds = fp.speeds_above(t, e, n, 3.0)   # 1 m in 0 s: an infinite speed, not an error
    np.testing.assert_array_equal(speeds, jit_fp.speeds_above(t, e, n, 3.0))
    assert np.isinf(speeds).any()


def test_a_call_the_build_does_not_match_goes_to_the_jit(aot):
    # numba's ahead-of-time wrapper reads a strided or an int64 array where f8[::1] was built
    # as raw memory; the check hands such calls to the JIT's function: the same numbers
    tk = kernel_aot.compiled("thermaltrack.flightlog.track_kernels")
    from thermaltrack.flightlog import track_kernels as jit

    heading = np.cumsum(np.linspace(0.0, 0.5, 40))
    kernel_aot.FALLBACKS.clear()
    np.testing.assert_array_equal(tk.turns(heading), jit.turns(heading))
    assert kernel_aot.FALLBACKS == {}
    strided = np.repeat(heading, 2)[::2]
    np.testing.assert_array_equal(tk.turns(strided), jit.turns(heading))
    as_int = np.arange(40)
    np.testing.assert_array_equal(tk.turns(as_int), jit.turns(as_int.astype(float)))
    assert kernel_aot.FALLBACKS == {"thermaltrack.flightlog.track_kernels.turns": 2}


def test_the_map_pipeline_runs_without_numba(aot, tmp_path):
    # a fresh process: the synthetic archive's flights and the shared ones, trusted and not,
    # with neither numba nor scipy imported (a worker's start: docs/maps.md)
    from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

    generate_archive(tmp_path, ArchiveConfig(n_flights=6, n_hotspots=20, seed=3, hotspots_per_flight=(4, 8)))
    shared = Path(__file__).resolve().parents[2] / "shared" / "flightdata"
    code = ("import sys\nfrom pathlib import Path\nimport thermaltrack.maps.flights as mf\n"
            f"paths = sorted(Path({str(tmp_path)!r}).rglob('*.igc'))\n"
            f"shared = Path({str(shared)!r})\n"
            "paths += sorted(p for p in shared.rglob('*') if p.is_file()) if shared.is_dir() else []\n"
            "n = 0\n"
            "for trusted in (True, False):\n"
            "    for p in paths:\n"
            "        o = mf.process_many([(p.name, p.read_bytes())], mf.FlightWorkConfig(trusted=trusted))\n"
            "        n += sum(x.flight['status'] == 'ok' for x in o)\n"
            "print(n, ' '.join(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'scipy', 'llvmlite'})))\n")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC), capture_output=True,
                         text=True, check=True).stdout.strip().splitlines()
    n_ok, *imported = out[-1].split()
    assert imported == [] and int(n_ok) >= 12   # every synthetic flight in both modes; none of the three imported
