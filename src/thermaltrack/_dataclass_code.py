"""The compiled code of the package's dataclasses' generated methods, kept between runs.

``@dataclass`` writes each generated method (``__init__``, ``__repr__``, ``__eq__``,
``__hash__``, a frozen class's ``__setattr__`` and ``__delattr__``) as Python source and
compiles it, every time the class is defined, in every process: ``thermaltrack track``
defines 57 dataclasses at its start and compiling their 305 methods was 30-40 ms of its
0.25 s (docs/flights.md, "Speed"). Python keeps a module's compiled code in
``__pycache__``; this keeps the dataclasses' code there the same way: the source text
``dataclasses`` writes is the key, its code object (``compile`` of that text, as
``dataclasses``' own ``exec`` would make it) the value, in marshal files named by the
interpreter's cache tag. A text found
there is not compiled again; everything else ``dataclasses`` does (the fields, the
defaults, the checks, the classes' attributes) is unchanged, so every class is what it was
(tests/test_dataclass_code.py compares the methods' code with and without the cache).
One file per module, beside its ``.pyc``
(``flightlog/__pycache__/tracking.dataclasses.cpython-311.bin``), read when the module
defines its first dataclass: a process reads only the code of the modules it imports.

Only the package's own classes are kept (the module defining the class is
``thermaltrack.*``). A module's file is written, like a ``.pyc``, at the exit of a process that
compiled a text it did not have, unless bytecode writing is off
(``PYTHONDONTWRITEBYTECODE``, ``sys.dont_write_bytecode``), with the texts of that
module this process used (so a file holds what its module's classes are now); ``python -m
thermaltrack._compile_dataclasses`` writes them for every module of the package (what
``compileall`` is for ``.pyc`` files: the benchmark and ``make``'s install step run it).
Nothing is installed where ``dataclasses._create_fn`` is not the one this was written
against (its code is checked: another Python version compiles as before), nor with
``THERMALTRACK_NO_DATACLASS_CACHE=1``; an unreadable, foreign or damaged file is ignored.
"""
from __future__ import annotations

import dataclasses
import marshal
import os
import sys

__all__ = ["install", "installed", "save", "build", "cache_file"]

#: what a file starts with: the format, then the interpreter's bytecode magic number
_HEADER = b"thermaltrack-dataclass-code/1\n"

_ORIGINAL = dataclasses._create_fn
#: module name -> {text: code} read from its file (None: no usable file) / used by this process
_loaded: dict[str, dict | None] = {}
_used: dict[str, dict] = {}
#: modules whose file lacks a text this process compiled, -> the file
_missed: dict[str, str] = {}
#: module name -> its cache file (None: not the package's), found once
_paths: dict[str, str | None] = {}
_UNKNOWN = object()
_state = {"installed": False, "atexit": False, "magic": None}


def _magic() -> bytes:
    if _state["magic"] is None:
        try:
            from importlib.util import MAGIC_NUMBER
        except ImportError:  # pragma: no cover - not CPython
            MAGIC_NUMBER = b""
        _state["magic"] = _HEADER + MAGIC_NUMBER
    return _state["magic"]


def cache_file(module_file: str) -> str | None:
    """The cache file of the module whose source is ``module_file`` (it need not exist)."""
    tag = sys.implementation.cache_tag
    if not tag or not module_file.endswith(".py"):
        return None
    folder, name = os.path.split(module_file)
    return os.path.join(folder, "__pycache__", f"{name[:-3]}.dataclasses.{tag}.bin")


def _read(path: str) -> dict | None:
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError:
        return None
    head = _magic()
    if not raw.startswith(head):
        return None
    try:
        codes = marshal.loads(raw[len(head):])
    except (EOFError, ValueError, TypeError):
        return None
    return codes if isinstance(codes, dict) else None  # each value checked when used


def _create_fn(name, args, body, *, globals=None, locals=None, return_type=dataclasses.MISSING):
    """``dataclasses._create_fn`` of Python 3.11, its ``exec`` of the text given the text's
    code from the cache (the same text, the same code)."""
    module = "" if globals is None else globals.get("__name__") or ""
    path = _paths.get(module, _UNKNOWN)
    if path is _UNKNOWN:  # once a module: its cache file, None for a module not the package's
        path = None
        if module == "thermaltrack" or module.startswith("thermaltrack."):
            source = globals.get("__file__")
            path = cache_file(source) if isinstance(source, str) else None
        _paths[module] = path
    if path is None:
        return _ORIGINAL(name, args, body, globals=globals, locals=locals, return_type=return_type)
    # from here on the original's lines, but for the compile
    if locals is None:
        locals = {}
    return_annotation = ''
    if return_type is not dataclasses.MISSING:
        locals['_return_type'] = return_type
        return_annotation = '->_return_type'
    args = ','.join(args)
    body = '\n'.join(f'  {b}' for b in body)
    txt = f' def {name}({args}){return_annotation}:\n{body}'
    local_vars = ', '.join(locals.keys())
    txt = f"def __create_fn__({local_vars}):\n{txt}\n return {name}"
    if module not in _loaded:
        _loaded[module] = _read(path)
    known = _loaded[module]
    code = None if known is None else known.get(txt)
    if type(code) is not _CODE:  # not there (or not code: a damaged file)
        # exec(text) compiles without its caller's __future__ flags (dataclasses has none)
        code = compile(txt, "<string>", "exec", dont_inherit=True)
        _missed[module] = path
        if not _state["atexit"]:
            import atexit

            atexit.register(_save_at_exit)
            _state["atexit"] = True
    _used.setdefault(module, {})[txt] = code
    ns = {}
    exec(code, globals, ns)
    return ns['__create_fn__'](**locals)


_CODE = type(_create_fn.__code__)


def _fingerprint(fn) -> tuple:
    c = fn.__code__
    return (c.co_argcount, c.co_kwonlyargcount, c.co_varnames[:c.co_argcount + c.co_kwonlyargcount],
            c.co_names, tuple(x for x in c.co_consts if isinstance(x, str)),
            len(c.co_code), int.from_bytes(c.co_code, "little") % 1_000_000_007)


#: the ``_create_fn`` the replacement above copies, by its code (CPython 3.11); any other
#: (another version, a patched one): not installed
_KNOWN = {
    (3, 11): (3, 3, ("name", "args", "body", "globals", "locals", "return_type"),
              ("MISSING", "join", "keys", "exec"),
              ("", "_return_type", "->_return_type", ",", "\n", " def ", "(", ")", ":\n", ", ",
               "def __create_fn__(", "):\n", "\n return ", "__create_fn__"), 344, 548084289),
}


def _matches_original() -> bool:
    expected = _KNOWN.get(sys.version_info[:2])
    if expected is None or sys.implementation.name != "cpython":
        return False
    try:
        return _fingerprint(_ORIGINAL) == expected
    except AttributeError:  # pragma: no cover
        return False


def install() -> bool:
    """Put the cached compile in ``dataclasses`` (once; ``thermaltrack/__init__.py`` calls
    it before any of the package's classes is defined). Returns whether it is installed."""
    if _state["installed"]:
        return True
    if os.environ.get("THERMALTRACK_NO_DATACLASS_CACHE") or not _matches_original():
        return False
    dataclasses._create_fn = _create_fn
    _state["installed"] = True
    return True


def installed() -> bool:
    return bool(_state["installed"]) and dataclasses._create_fn is _create_fn


def save(*, force: bool = False) -> list[str]:
    """Write the file of each module that lacked a text this process compiled (``force``:
    of every module that defined a dataclass), with the texts this process used for it,
    atomically (a temporary file, then a rename). Returns the files written: none with
    bytecode writing off (unless ``force``), and, as for a ``.pyc``, silently none where
    the folder is not writable."""
    if not _state["installed"] or (sys.dont_write_bytecode and not force):
        return []
    todo = dict(_missed)
    if force:
        for module in _used:
            source = getattr(sys.modules.get(module), "__file__", None)
            path = cache_file(source) if isinstance(source, str) else None
            if path is not None:
                todo[module] = path
    written = []
    for module, path in todo.items():
        tmp = f"{path}.{os.getpid()}.tmp"
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(tmp, "wb") as fh:
                fh.write(_magic() + marshal.dumps(_used.get(module, {})))
            os.replace(tmp, path)
        except OSError:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            continue
        _missed.pop(module, None)
        _loaded[module] = dict(_used.get(module, {}))
        written.append(path)
    return written


def _save_at_exit() -> None:
    try:
        save()
    except Exception:  # pragma: no cover - an exit must not fail on a cache
        pass


def build() -> tuple[list[str], int, list[str]]:
    """Import every module of the package (``__main__`` modules and those an optional
    package is missing for are skipped) and write their files: ``(files, methods, skipped)``."""
    import importlib
    import pkgutil

    import thermaltrack

    skipped = []
    for info in pkgutil.walk_packages(thermaltrack.__path__, "thermaltrack."):
        if info.name.rsplit(".", 1)[-1] in ("__main__", "_compile_dataclasses"):
            continue
        try:
            importlib.import_module(info.name)
        except Exception as exc:  # a missing optional package: its classes are compiled when used
            skipped.append(f"{info.name} ({type(exc).__name__}: {exc})")
    return save(force=True), sum(len(v) for v in _used.values()), skipped
