"""The kernels a single recorded flight runs, compiled ahead of time and loaded without numba.

Why. A single filter over a whole recorded flight costs about 1 ms in the compiled loop
(5,000 steps), but a new process pays about 0.8 CPU s before it runs: ``import numba``
(0.24 s), numba's CPU target (0.4 s, of which 0.16 s is the scipy.linalg import of its
``np.linalg`` support) and the kernels module's decorators (0.18 s), measured in
docs/performance.md ("One flight from a cold start"). ``thermaltrack track`` runs one
filter per flight in a fresh process, so that start is most of its time. The same
functions (:func:`.kernels._make_run_one`'s loop, per model) compiled by numba's AOT
compiler (``numba.pycc``) into a plain extension module load in under a millisecond, and
need neither numba nor scipy at run time. The same holds for ``thermaltrack map``'s workers:
each one paid about 1 CPU s (importing numba and scipy.linalg, loading the cached kernels)
before its first flight, a sixth of an 8 s two-worker run (docs/maps.md); with every kernel
of the per-flight pipeline built, a worker never imports numba.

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

The map's kernels (:data:`MAP_MODULES`: the IGC reader's column pass, the front of the chain,
the filter's record cutting) are a second build, ``_thermaltrack_map_kernels``, keyed by
their own sources, so a change there leaves ``track``'s build valid. **Where the
signatures live**: each kernel module keeps, beside its kernels, ``AOT_SIGNATURES``, a dict
of the entries Python calls to numba signature strings, with C-contiguous arrays
(``f8[::1]``) as numba's JIT types the arrays the pipeline passes; this module's
:data:`MAP_MODULES` and :data:`FILTER_MODULES` are the one list that finds them all. A
module that adds or changes a kernel changes its table, rebuilds
(``python -m thermaltrack.estimation.kernel_aot``) and runs tests/test_kernel_aot.py.
:func:`compiled` is what callers obtain a kernel module through: the built entries, or the
module itself (the JIT) when the build is missing or stale. A built entry checks its
arguments against its signature (numba's ahead-of-time wrapper does not: a strided or an
int64 array where ``f8[::1]`` was built is read as raw memory, a silent wrong number) and
hands any call that does not match to the JIT's function, which compiles it, as the
dispatcher would (:data:`FALLBACKS` counts them). The build compiles each entry with its
own JIT options (``error_model="numpy"``: IEEE division, no ``ZeroDivisionError``;
``nogil``; ``fastmath``), which numba's ahead-of-time compiler otherwise leaves at its defaults.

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

__all__ = ["build", "load", "run_one", "offline_kernels", "module_path", "compiled", "run_one_loops",
           "MAP_MODULES", "FILTER_MODULES", "FALLBACKS"]

#: the extension's module name (its ``PyInit_`` symbol); the file name carries the key
MODULE_NAME = "_thermaltrack_kernels"
#: the filter build's inputs whose change needs a new build (numba freezes their constants)
_SOURCES = ("kernels.py", "kernel_layout.py", "kernel_aot.py", "offline_kernels.py", "offline_passes.py", "numpy_twins.py", "contract.py",
            "thermal_step.py", "../constants.py", "../models/filter_models.py")
#: the exported loop's signature: p, s, e, n, z, dt, we, wn, windy, keep, and the outputs
_SIGNATURE = ("void(f8[:], f8[:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], f8[:,:], b1, i8, "
              "f8[:,:,:], f8[:,:,:,:], f8[:,:], b1[:,:], b1[:,:])")
_EXPORTS = ("run_one_wharington", "run_one_gedeon")  # by the model code _MODEL: 0, 1
#: the kernel modules of ``track``'s build (with the one-filter loops): each one's ``AOT_SIGNATURES``
FILTER_MODULES = ("thermaltrack.estimation.offline_kernels", "thermaltrack.estimation.offline_passes")
#: the kernel modules of the map's per-flight pipeline, a build of their own (``AOT_SIGNATURES`` in each)
MAP_MODULES = ("thermaltrack.flightlog.igc_fast_kernel", "thermaltrack.flightlog.front_kernels",
               "thermaltrack.flightlog.front_passes", "thermaltrack.flightlog.track_kernels")
#: the map build's inputs (its modules and what their kernels call: numpy_twins, offline_passes)
_MAP_SOURCES = ("kernel_aot.py", "numpy_twins.py", "offline_passes.py", "../flightlog/igc_fast_kernel.py",
                "../flightlog/front_kernels.py", "../flightlog/front_passes.py", "../flightlog/track_kernels.py")


class _Build:
    """One extension module: its ``PyInit_`` name, the sources its key covers, its kernel
    modules, and whether it carries the one-filter loops."""

    def __init__(self, name: str, sources: tuple[str, ...], modules: tuple[str, ...], filters: bool):
        self.name, self.sources, self.modules, self.filters = name, sources, modules, filters


BUILDS = {"filter": _Build(MODULE_NAME, _SOURCES, FILTER_MODULES, True),
          "map": _Build("_thermaltrack_map_kernels", _MAP_SOURCES, MAP_MODULES, False)}
_BUILD_OF = {m: k for k, b in BUILDS.items() for m in b.modules}

_loaded: ModuleType | None | bool = False  # False: not looked for yet (the filter build)
_loaded_builds: dict[str, ModuleType | None] = {}  # the other builds, once looked for
_facades: dict[str, object] = {}  # compiled(): per kernel module, its built entries or the module
_specs: dict[str, dict | None] = {}  # per build, its argument specs (JSON beside it)
_offline: _OfflineKernels | None = None
_run_one_loops: tuple | None = None  # (the filter build, its checked one-filter loops)
#: calls a built entry handed to the JIT because their arguments did not match its signature
FALLBACKS: dict[str, int] = {}


def _numba_id() -> str:
    """The installed numba, without importing it (importlib.metadata costs 10 ms): its
    package file's path, size and time; "" when numba is not installed."""
    spec = importlib.util.find_spec("numba")
    if spec is None or not spec.origin:
        return ""
    st = os.stat(spec.origin)
    return f"{spec.origin} {st.st_size} {st.st_mtime_ns}"


def module_path(build: str = "filter") -> Path | None:
    """Where this ``build`` (``"filter"``, ``"map"``) of the kernels lives (None without numba installed)."""
    nb = _numba_id()
    if not nb:
        return None
    b = BUILDS[build]
    here = Path(__file__).resolve().parent
    h = sha256(f"{nb} {sys.version} {sys.platform}".encode())
    for name in b.sources:
        h.update((here / name).read_bytes())
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    prefix = "kernels" if build == "filter" else f"{build}_kernels"
    return here / "__pycache__" / f"{prefix}_{h.hexdigest()[:16]}{suffix}"


_paths: dict[str, Path | None] = {}  # module_path per build, for this process (hashing the sources costs ~1 ms)


def _path_of(build: str) -> Path | None:
    if build not in _paths:
        _paths[build] = module_path(build)
    return _paths[build]


def _specs_path(path: Path) -> Path:
    """The build's argument specs (JSON, written before the module: a module means its specs are there)."""
    return path.with_name(path.name.split(".", 1)[0] + ".json")


def load(build: str = "filter") -> ModuleType | None:
    """The compiled module of ``build`` when it is built for these sources, else None (looked up once)."""
    global _loaded
    if build == "filter":
        if _loaded is not False:
            return _loaded  # type: ignore[return-value]
        _loaded = module = _load(build)
        return module
    if build not in _loaded_builds:
        _loaded_builds[build] = _load(build)
    return _loaded_builds[build]


def _load(build: str) -> ModuleType | None:
    if os.environ.get("THERMALTRACK_NO_AOT", "") not in ("", "0"):
        return None
    path = _path_of(build)
    if path is None or not path.exists():
        return None
    spec = importlib.util.spec_from_file_location(BUILDS[build].name, path)
    if spec is None or spec.loader is None:  # pragma: no cover
        return None
    try:
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError:  # a broken or foreign file: the JIT path stays
        return None
    return module


#: Steps of one filter's run above which the JIT's loop pays for numba's start: the built
#: loop ran slower (ThermalUKF.run, one filter, T = 200,000, best of 7 in 3 interleaved
#: rounds on an idle machine: 0.20-0.28 against 0.12-0.13 us a step, 2026-12-15), and the
#: start it saves is about 0.8 CPU s, so the two break even near 0.8 s / 0.08 us = 10^7 steps.
#: That build had numba.pycc's default error model ("python": a check before each division);
#: built with the JIT's own options the loop is the JIT's speed (the archive's filter runs,
#: 33,757 steps of 20 flights, 3 rounds, load 4: 98-103 against 96 ns a step, 2026-12-15).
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


class _Built:
    """A kernel module's interface on a build: ``NUMBA_AVAILABLE``, each entry of its
    ``AOT_SIGNATURES`` as the built function behind its argument check, and anything else
    (a constant, an entry not built) from the module itself, imported then (numba with it)."""

    NUMBA_AVAILABLE = True

    def __init__(self, modules: tuple[str, ...], built: ModuleType, specs: dict[str, dict]):
        self._modules = modules
        self.module = built
        self._specs = specs

    def __getattr__(self, name: str):
        import importlib

        if name.startswith("__") or name in ("_specs", "_modules", "module"):   # copy, pickle: not entries
            raise AttributeError(name)
        for modname in self._modules:   # an entry's check made on its first use (``track`` uses a few)
            spec = self._specs[modname].get(name)
            if spec is not None:
                f = _checked(getattr(self.module, spec["symbol"]), spec["args"], modname, name)
                setattr(self, name, f)
                return f
        for modname in self._modules:
            mod = importlib.import_module(modname)
            if hasattr(mod, name):
                return getattr(mod, name)
        raise AttributeError(f"{self._modules[0]} has no {name!r}")


    def prepare_all(self) -> None:
        """Make every entry's argument check now, not at its first call (``thermaltrack map``'s
        fork server, :mod:`thermaltrack.maps.preload`: each worker forked from it then starts
        with them made, about 7 ms of its first flight)."""
        for modname in self._modules:
            for name in self._specs[modname]:
                getattr(self, name)


_OfflineKernels = _Built  # the name tests and older callers know


#: Python types a built entry takes for each scalar kind without handing the call to the JIT
_SCALARS = {"f": (float, int, np.float64, np.float32, np.int64, np.int32), "i": (int, np.int64, np.int32, np.intp),
            "b": (bool, np.bool_)}


def _checked(fn, args: list, modname: str, fname: str, jit=None):
    """``fn`` (a built entry) behind a check of its arguments against the signature it was
    built for (``args``: per argument ``[dtype, ndim, layout]`` for an array, ``[kind]`` for a
    scalar); a call that does not match goes to the module's JIT function (numba imported
    then; ``jit()`` returns it when it is not ``modname.fname``), which compiles it for those
    types, as the dispatcher would have."""
    names = [f"a{i}" for i in range(len(args))]
    conds, env = [], {"_fn": fn, "_nd": np.ndarray}
    for i, spec in enumerate(args):
        a = names[i]
        if len(spec) == 3:
            dtype, ndim, layout = spec
            env[f"_d{i}"] = np.dtype(dtype)
            # ``is`` first: numpy's own dtype objects; the arrays a built entry returns carry equal copies
            c = f"type({a}) is _nd and ({a}.dtype is _d{i} or {a}.dtype == _d{i}) and {a}.ndim == {ndim}"
            if layout == "C":
                c += f" and {a}.flags.c_contiguous"
            conds.append(c)
        else:
            env[f"_s{i}"] = _SCALARS[spec[0]]
            conds.append(f"type({a}) in _s{i}")
    key = f"{modname}.{fname}"

    def fallback(*a):
        import importlib

        FALLBACKS[key] = FALLBACKS.get(key, 0) + 1
        return (jit() if jit is not None else getattr(importlib.import_module(modname), fname))(*a)

    env["_fallback"] = fallback
    sig = ", ".join(names)
    src = (f"def {fname}({sig}):\n    if {' and '.join(conds) or 'True'}:\n        return _fn({sig})\n"
           f"    return _fallback({sig})\n")
    exec(src, env)  # one generated check a kernel: a Python loop over the arguments costs a few us a call
    f = env[fname]
    f.__doc__ = f"{key}, built ahead of time (estimation/kernel_aot.py)."
    return f


def _build_specs(build: str) -> dict[str, dict] | None:
    """The argument specs the ``build`` was made with (its JSON), None when missing or unreadable."""
    import json

    if build in _specs:
        return _specs[build]
    path = _path_of(build)
    try:
        doc = json.loads(_specs_path(path).read_text())
        specs = {**doc["modules"], **({"run_one": doc["run_one"]} if "run_one" in doc else {})}
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        specs = None
    _specs[build] = specs
    return specs


def compiled(modname: str):
    """What a caller obtains the kernel module ``modname`` (one of :data:`MAP_MODULES` or
    :data:`FILTER_MODULES`) through: its built entries when its build is there and current
    (no numba import), else the module itself (numba's JIT)."""
    ns = _facades.get(modname)
    if ns is None:
        ns = _facade((modname,))
        _facades[modname] = ns
    return ns


def _facade(modnames: tuple[str, ...]):
    import importlib

    build = _BUILD_OF[modnames[0]]
    built = load(build)
    specs = _build_specs(build) if built is not None else None
    if built is None or specs is None or any(m not in specs for m in modnames):
        return importlib.import_module(modnames[0])
    return _Built(modnames, built, specs)


def offline_kernels():
    """What the offline stage calls its compiled kernels through: the ahead-of-time build
    when there is one (no numba start), else :mod:`.offline_kernels` itself (JIT), whose
    interface carries :mod:`.offline_passes`' entries too."""
    global _offline
    module = load()
    if module is not None:
        if _offline is None or _offline.module is not module:
            f = _facade(FILTER_MODULES)
            if isinstance(f, _Built):
                f.MODEL_CODES = MODEL_CODES
                _offline = f
            else:
                _offline = None
        if _offline is not None:
            return _offline
    from . import offline_kernels as ok

    return ok


def run_one_loops() -> tuple:
    """The one-filter loops (Wharington, Gedeon), :data:`.kernels._RUN_ONE`'s: built when the
    filter build is there (no numba start; their arguments checked, a call that does not
    match goes to the JIT's loop), else the JIT's (the archive path's
    :func:`thermaltrack.flightlog.track_compiled.run_compiled`)."""
    global _run_one_loops
    module = load()
    if module is not None:
        if _run_one_loops is None or _run_one_loops[0] is not module:
            def jit(i):
                def get():
                    from . import kernels

                    return kernels._RUN_ONE[i]

                return get

            args = (_build_specs("filter") or {}).get("run_one")
            loops = tuple(getattr(module, name) if args is None else   # a build of before the checks
                          _checked(getattr(module, name), args, "thermaltrack.estimation.kernels", name, jit(i))
                          for i, name in enumerate(_EXPORTS))
            _run_one_loops = (module, loops)
        return _run_one_loops[1]
    from . import kernels

    return kernels._RUN_ONE


def _arg_spec(t) -> list:
    """numba type -> the check's spec: ``[dtype, ndim, layout]`` of an array, ``[kind]`` of a scalar."""
    from numba.core import types

    if isinstance(t, types.Array):
        return [str(np.dtype(str(t.dtype))), t.ndim, t.layout]
    if isinstance(t, types.Boolean):
        return ["b"]
    if isinstance(t, types.Integer):
        return ["i"]
    if isinstance(t, types.Float):
        return ["f"]
    raise RuntimeError(f"kernel_aot: no check for an argument of type {t}")


def _compile_with_own_options(options_of: dict):
    """numba.pycc compiles every entry with one default ``Flags`` (``error_model="python"``: a
    float division by zero raises; no ``nogil``); this wraps its ``compile_extra`` so each
    entry gets its own JIT options, the same code as the JIT's."""
    import numba.pycc.compiler as pcc

    real = pcc.compile_extra

    def compile_extra(typingctx, targetctx, func, args, return_type, flags, locals, **kw):
        disp = options_of.get(func)
        if disp is not None:
            own = flags.copy()
            disp.targetdescr.options.parse_as_flags(own, disp.targetoptions)
            own.no_compile, own.no_cpython_wrapper, own.no_cfunc_wrapper = (
                flags.no_compile, flags.no_cpython_wrapper, flags.no_cfunc_wrapper)
            flags = own
        return real(typingctx, targetctx, func, args, return_type, flags, locals, **kw)

    pcc.compile_extra = compile_extra
    return lambda: setattr(pcc, "compile_extra", real)


def build(verbose: bool = False, which: tuple[str, ...] = ("filter", "map")) -> Path:
    """Compile the builds ``which`` (the one-filter loops and the offline stage's kernels;
    the map's) into :func:`module_path` (atomically; a no-op for one that is there). Returns
    the filter build's path. Raises ``RuntimeError`` naming what is missing."""
    global _loaded
    first = None
    for name in which:
        path = _build_one(name, verbose)
        first = first or path
    _loaded = False
    _loaded_builds.clear()
    _facades.clear()
    _paths.clear()
    _specs.clear()
    return first


def _build_one(name: str, verbose: bool) -> Path:
    import importlib
    import json

    path = module_path(name)
    if path is None:
        raise RuntimeError("numba is not installed: the kernels cannot be compiled ahead of time")
    if path.exists() and _specs_path(path).exists():
        return path
    import tempfile
    import warnings

    b = BUILDS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        try:
            from numba.core import sigutils
            from numba.pycc import CC
        except ImportError as exc:
            raise RuntimeError(f"this numba has no ahead-of-time compiler (numba.pycc): {exc}") from None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp_dir = tempfile.TemporaryDirectory(dir=path.parent, prefix=".aot-")
        except OSError as exc:  # an installed package's folder we may not write
            raise RuntimeError(f"cannot write the build into {path.parent} ({exc.strerror})") from None
        with tmp_dir as tmp:
            cc = CC(b.name)
            cc.output_dir = tmp
            cc.output_file = path.name
            cc.target_cpu = "host"  # as numba's JIT: this machine's vector units and FMA
            cc.verbose = verbose
            options_of = {}
            extra = {}
            if b.filters:
                from . import kernels

                for sym, fn in zip(_EXPORTS, kernels._RUN_ONE):
                    cc.export(sym, _SIGNATURE)(fn.py_func)
                    options_of[fn.py_func] = fn   # error_model="numpy", as the JIT's (0.20-0.28 us a step without)
                extra["run_one"] = [_arg_spec(t) for t in sigutils.normalize_signature(_SIGNATURE)[0]]
            specs: dict[str, dict] = {}
            for modname in b.modules:
                mod = importlib.import_module(modname)
                table = getattr(mod, "AOT_SIGNATURES", None)
                if not isinstance(table, dict):
                    raise RuntimeError(f"{modname} has no AOT_SIGNATURES table")
                specs[modname] = {}
                for fname, sig in table.items():
                    disp = getattr(mod, fname, None)
                    if disp is None or not hasattr(disp, "py_func"):
                        raise RuntimeError(f"{modname}.{fname} in AOT_SIGNATURES is not a compiled kernel")
                    # the filter build's names as before (map_fit, ...); the map's by module
                    sym = fname if name == "filter" else f"{modname.rsplit('.', 1)[1]}__{fname}"
                    args, _ = sigutils.normalize_signature(sig)
                    specs[modname][fname] = {"symbol": sym, "signature": sig, "args": [_arg_spec(t) for t in args]}
                    cc.export(sym, sig)(disp.py_func)
                    options_of[disp.py_func] = disp
            undo = _compile_with_own_options(options_of)
            try:
                cc.compile()
            except Exception as exc:  # a compiler missing, or numba refusing
                raise RuntimeError(f"ahead-of-time compilation of the {name} build failed: {type(exc).__name__}: {exc}") from None
            finally:
                undo()
            spec_tmp = Path(tmp) / "specs.json"
            spec_tmp.write_text(json.dumps({"build": name, "modules": specs, **extra}, indent=0) + "\n")
            os.replace(spec_tmp, _specs_path(path))  # the specs first: a module there means its specs are
            os.replace(Path(tmp) / path.name, path)  # atomic: a concurrent build or load sees all or nothing
    return path


def main(argv: list[str] | None = None) -> int:
    try:
        build(verbose="-v" in (argv if argv is not None else sys.argv[1:]))
    except RuntimeError as exc:
        print(f"thermaltrack kernels: {exc}; the JIT-compiled kernels stay the path", file=sys.stderr)
        return 1
    for name in BUILDS:
        print(f"thermaltrack kernels: the {name} build compiled ahead of time in {module_path(name)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
