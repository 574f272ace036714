"""The kernels a single recorded flight runs, compiled ahead of time and loaded without numba.

Why. A single filter over a whole recorded flight costs about 1 ms in the compiled loop
(5,000 steps), but a new process pays about 0.8 CPU s before it runs: ``import numba``
(0.24 s), numba's CPU target (0.4 s, of which 0.16 s is the scipy.linalg import of its
``np.linalg`` support) and the kernels module's decorators (0.18 s), measured in
docs/performance.md ("One flight from a cold start"). ``thermaltrack track`` runs one
filter per flight in a fresh process, so that start is most of its time. The same
functions (:func:`.kernels._make_run_one`'s loop, per model) compiled by numba's AOT
compiler (``numba.pycc``) into a plain extension module load in under a millisecond, and
need neither numba nor scipy at run time.

What. :func:`build` compiles the filter's one-filter loops (Wharington and Gedeon) and the
offline stage's kernels (:mod:`.offline_kernels`: the per-climb fit, the RTS backward
pass, the climbs' and the segments' passes, which ``track``'s trusted thermals run) for this machine's CPU
(``target_cpu="host"``, as numba's JIT does) into ``__pycache__/`` beside this file, named
by a key of the kernels' sources, numba's version and the Python ABI, so any change to
them needs a new build (and until then the JIT runs, as before). :func:`load` returns
the module, or None when it is not built, is stale, or ``THERMALTRACK_NO_AOT=1`` is set;
:func:`run_one` is :func:`.kernels.run_filters` for one filter on it and
:func:`offline_kernels` stands in for :mod:`.offline_kernels`, the same bits
(tests/test_kernel_aot.py). The streaming and batched entries stay JIT-compiled.

Build: ``python -m thermaltrack.estimation.kernel_aot`` (``make venv`` and ``make bench``
run it; it needs numba and a C compiler, about 20-60 s). numba marks ``numba.pycc``
"pending deprecation" (since 0.57; it works in 0.68): if a release drops it the build
says so and the JIT stays the path.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from .kernel_layout import _MODEL, MODEL_CODES, _wind_inputs

try:  # the interpreter's own SHA-256, the same digest: hashlib's import loads OpenSSL, 3 ms of
    from _sha256 import sha256  # `thermaltrack track`'s start (docs/flights.md, "Speed")
except ImportError:  # pragma: no cover - not CPython 3.11
    from hashlib import sha256

__all__ = ["build", "load", "run_one", "offline_kernels", "module_path"]

#: the extension's module name (its ``PyInit_`` symbol); the file name carries the key
MODULE_NAME = "_thermaltrack_kernels"
#: the kernels' inputs whose change needs a new build (numba freezes their constants)
_SOURCES = ("kernels.py", "kernel_layout.py", "kernel_aot.py", "offline_kernels.py", "offline_passes.py", "numpy_twins.py", "contract.py",
            "thermal_step.py", "../constants.py", "../models/filter_models.py")
#: the exported loop's signature: p, s, e, n, z, dt, we, wn, windy, keep, and the outputs
_SIGNATURE = ("void(f8[:], f8[:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], b1, i8, "
              "f8[:,:,:], f8[:,:,:,:], f8[:,:], b1[:,:], b1[:,:])")
_EXPORTS = ("run_one_wharington", "run_one_gedeon")  # by the model code _MODEL: 0, 1
#: offline_kernels' two entries, as numba's JIT types them there, with any array layout
_OFFLINE_SIGNATURES = {
    "map_fit": "Tuple((f8, f8, b1))(i8, f8[:], f8[:], f8[:], f8[:,:], f8[:], f8[:,:], f8, f8[:], f8[:], i8, f8[:], "
               "f8[:], f8[:,:])",
    "rts_backward": "f8[:,:](f8[:,:], f8[:,:,:], f8[:,:], f8[:,:], b1[:], b1[:], f8[:,:], f8[:,:,:], f8[:,:,:])",
    # the climbs' and the segments' passes (flightlog/climbs.py, flightlog/segments.py)
    "climb_runs": "i8(f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8, f8[:], i8[:,:])",
    "climb_pieces": "i8(f8[:], f8[:], f8[:], f8[:], f8[:], i8[:,:], f8, f8, f8, f8, f8, f8[:,:])",
    "centred_median": "f8[:](f8[:], i8, f8[:])",
    "ground_pass": "b1[:](f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8, b1[:])",
    "segment_rows": "i8(f8[:], f8[:], b1[:], f8, f8, f8, f8, f8[:,:])",
    "rts_pieces_means": "f8[:,:](f8[:,:], f8[:,:,:], f8[:,:], f8[:,:], i8[:,:], f8[:,:])",
    # the trusted stage's fits of a flight's climbs in one call, and its smoother from the filter's history
    "fit_climbs": "i8(i8, f8[:], f8[:], f8[:], i8[:,:], f8[:,:,:], i8[:], f8[:,:], f8[:,:,:], f8, f8[:], f8[:], i8, "
                  "f8[:], f8[:,:], f8[:,:,:], f8[:,:])",
    "rts_pieces_frame": "f8[:,:](f8[:,:], f8[:,:,:], f8[:], f8[:], f8[:], f8[:], i8, i8[:,:], f8[:,:], f8[:,:])",
    "thermal_stats": "f8[:,:](f8[:], f8[:], i8[:,:], f8[:,:])",
}

_loaded: ModuleType | None | bool = False  # False: not looked for yet
_offline: _OfflineKernels | None = None


def _numba_id() -> str:
    """The installed numba, without importing it (importlib.metadata costs 10 ms): its
    package file's path, size and time; "" when numba is not installed."""
    spec = importlib.util.find_spec("numba")
    if spec is None or not spec.origin:
        return ""
    st = os.stat(spec.origin)
    return f"{spec.origin} {st.st_size} {st.st_mtime_ns}"


def module_path() -> Path | None:
    """Where this build of the kernels lives (None without numba installed)."""
    nb = _numba_id()
    if not nb:
        return None
    here = Path(__file__).resolve().parent
    h = sha256(f"{nb} {sys.version} {sys.platform}".encode())
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return here / "__pycache__" / f"kernels_{h.hexdigest()[:16]}{suffix}"


def load() -> ModuleType | None:
    """The compiled module when it is built for these sources, else None (looked up once)."""
    global _loaded
    if _loaded is not False:
        return _loaded  # type: ignore[return-value]
    _loaded = None
    if os.environ.get("THERMALTRACK_NO_AOT", "") not in ("", "0"):
        return None
    path = module_path()
    if path is None or not path.exists():
        return None
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # pragma: no cover
        return None
    try:
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError:  # a broken or foreign file: the JIT path stays
        return None
    _loaded = module
    return module


#: Steps of one filter's run above which the JIT's loop pays for numba's start: the built
#: loop runs slower (ThermalUKF.run, one filter, T = 200,000, best of 7 in 3 interleaved
#: rounds on an idle machine: 0.20-0.28 against 0.12-0.13 us a step, 2026-12-15), and the
#: start it saves is about 0.8 CPU s, so the two break even near 0.8 s / 0.08 us = 10^7 steps.
JIT_PAYS_ABOVE_STEPS = 10_000_000


def use_for_run(n_steps: int) -> bool:
    """Whether a one-filter run of ``n_steps`` should take the built loop: only while this
    process has not started the JIT kernels (then their start is paid, and their loop is
    faster) and the run is short enough for the start to be most of its cost."""
    return "thermaltrack.estimation.kernels" not in sys.modules and n_steps < JIT_PAYS_ABOVE_STEPS


def run_one(module: ModuleType, p: NDArray, S: NDArray, east_m: NDArray, north_m: NDArray, w_hat_mps: NDArray,
            dt_s: NDArray, wind_east_mps: NDArray | None = None,
            wind_north_mps: NDArray | None = None) -> dict[str, NDArray]:  # fmt: skip
    """:func:`.kernels.run_filters` with ``keep="all"`` for one filter row ``S [1, WIDTH]``
    (inputs ``[T, 1]`` float64, ``dt_s`` valid) on the compiled ``module``."""
    T, M = east_m.shape
    if M != 1:
        raise ValueError(f"run_one runs one filter, got inputs for {M}")
    out = {
        "state": np.empty((T, 1, 4)),
        "covariance": np.empty((T, 1, 4, 4)),
        "innovation_mps": np.empty((T, 1)),
        "soft_reset": np.empty((T, 1), dtype=np.bool_),
        "skipped": np.empty((T, 1), dtype=np.bool_),
    }
    we, wn, windy = _wind_inputs(wind_east_mps, wind_north_mps, (T, 1))
    fn = getattr(module, _EXPORTS[int(p[_MODEL] != 0.0)])
    f8 = [np.asarray(a, dtype=np.float64) for a in (east_m, north_m, w_hat_mps, dt_s, we, wn)]
    fn(np.asarray(p, dtype=np.float64), S[0], *f8, bool(windy), 2,
       out["state"], out["covariance"], out["innovation_mps"], out["soft_reset"], out["skipped"])  # fmt: skip
    return out


class _OfflineKernels:
    """:mod:`.offline_kernels`' interface (``NUMBA_AVAILABLE``, ``MODEL_CODES`` and the
    entries of ``_OFFLINE_SIGNATURES``: ``map_fit``, ``rts_backward``, ``climb_pieces``, ...)
    on the built module."""

    NUMBA_AVAILABLE = True

    def __init__(self, module: ModuleType):
        self.module = module
        self.MODEL_CODES = MODEL_CODES
        for name in _OFFLINE_SIGNATURES:
            setattr(self, name, getattr(module, name))


def offline_kernels():
    """What the offline stage calls its compiled kernels through: the ahead-of-time build
    when there is one (no numba start), else :mod:`.offline_kernels` itself (JIT)."""
    global _offline
    module = load()
    if module is not None:
        if _offline is None or _offline.module is not module:
            _offline = _OfflineKernels(module)
        return _offline
    from . import offline_kernels as ok

    return ok


def build(verbose: bool = False) -> Path:
    """Compile the one-filter loops into :func:`module_path` (atomically; a no-op when
    it is there). Raises ``RuntimeError`` naming what is missing."""
    global _loaded
    path = module_path()
    if path is None:
        raise RuntimeError("numba is not installed: the kernels cannot be compiled ahead of time")
    if path.exists():
        return path
    import tempfile
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        try:
            from numba.pycc import CC
        except ImportError as exc:
            raise RuntimeError(f"this numba has no ahead-of-time compiler (numba.pycc): {exc}") from None
        from . import kernels

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp_dir = tempfile.TemporaryDirectory(dir=path.parent, prefix=".aot-")
        except OSError as exc:  # an installed package's folder we may not write
            raise RuntimeError(f"cannot write the build into {path.parent} ({exc.strerror})") from None
        with tmp_dir as tmp:
            cc = CC(MODULE_NAME)
            cc.output_dir = tmp
            cc.output_file = path.name
            cc.target_cpu = "host"  # as numba's JIT: this machine's vector units and FMA
            cc.verbose = verbose
            for name, fn in zip(_EXPORTS, kernels._RUN_ONE):
                cc.export(name, _SIGNATURE)(fn.py_func)
            from . import offline_kernels as ok

            for name, sig in _OFFLINE_SIGNATURES.items():
                cc.export(name, sig)(getattr(ok, name).py_func)
            try:
                cc.compile()
            except Exception as exc:  # a compiler missing, or numba refusing
                raise RuntimeError(f"ahead-of-time compilation failed: {type(exc).__name__}: {exc}") from None
            os.replace(Path(tmp) / path.name, path)  # atomic: a concurrent build or load sees all or nothing
    _loaded = False
    return path


def main(argv: list[str] | None = None) -> int:
    try:
        path = build(verbose="-v" in (argv if argv is not None else sys.argv[1:]))
    except RuntimeError as exc:
        print(f"thermaltrack kernels: {exc}; the JIT-compiled kernels stay the path", file=sys.stderr)
        return 1
    print(f"thermaltrack kernels: compiled ahead of time in {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
