"""What the fork server of ``thermaltrack map``'s LocalCluster imports once, before it forks
the workers (:data:`thermaltrack.maps.engine.FORKSERVER_PRELOAD`): the per-flight pipeline's
modules and its kernels built ahead of time (estimation/kernel_aot.py), so that a worker
starts with them loaded instead of importing them (with ``spawn``, each worker imported
distributed, numpy and the pipeline itself: about 0.65 CPU s a worker, docs/maps.md).

Only builds that are there are loaded: without them this imports no numba (a worker then
compiles or loads its JIT kernels itself, as before), and a build made after the fork
server started is still found by the workers (nothing "not built" is remembered here).
"""
from __future__ import annotations

import importlib

from ..estimation import kernel_aot

#: the modules a worker's first batch imports (a missing one only costs that worker its import;
#: tests/test_maps_preload.py checks that a flight after this preload imports nothing new)
MODULES = ("thermaltrack.maps.engine", "thermaltrack.maps.flights", "thermaltrack.flightlog.pipeline", "thermaltrack.flightlog.igc_fast",
           "thermaltrack.flightlog.offline", "thermaltrack.flightlog.track_compiled", "thermaltrack.flightlog.tracking",
           "thermaltrack.flightlog.circling", "thermaltrack.flightlog.igc_energy", "thermaltrack.sensing.wind",
           "thermaltrack.telemetry", "thermaltrack.maps.h3cells", "h3", "pymap3d", "aerofiles", "aerofiles.igc",
           "numpy.ma",   # np.unique's first call imports it (the cells of a track)
           "thermaltrack.flightlog.load", "thermaltrack.control.tracker", "thermaltrack.estimation.thermal_ukf",
           "statistics")   # a fit whose radius is at its bound: the chi-square quantile (thermal_fit.chi2_1dof)


def _preload() -> None:
    for name in MODULES:
        try:
            importlib.import_module(name)
        except ImportError:  # pragma: no cover - an optional reader's library missing
            pass
    if all(kernel_aot.load(b) is not None for b in kernel_aot.BUILDS):
        kernel_aot.run_one_loops()
        for facade in [kernel_aot.compiled(n) for n in kernel_aot.MAP_MODULES + kernel_aot.FILTER_MODULES] + [
                kernel_aot.offline_kernels()]:
            if isinstance(facade, kernel_aot._Built):   # a module whose build lacks it is its JIT's
                facade.prepare_all()
    else:   # not built (or disabled): remember nothing, the workers look again
        kernel_aot._loaded = False
        kernel_aot._loaded_builds.clear()


_preload()
