"""PEP 562 lazy exports for the package ``__init__`` files: a name is imported from its
module when first used, so importing a package (or any module in it) does not import
every sibling module. Why: ``thermaltrack track`` starts a new process per run, and the
eager ``__init__`` imports were a third of its start (docs/flights.md, "Speed")."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from types import ModuleType


def lazy_exports(package: str, names: dict[str, str], public: list[str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package``: ``names`` maps each public name to the
    module it lives in, relative to the package (``".estimation.thermal_ukf"``); a name
    that is a submodule maps to itself (``"presets": ".presets"``)."""

    def __getattr__(name: str):
        where = names.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(where, package)
        value = module if where.rsplit(".", 1)[-1] == name else getattr(module, name)
        setattr(importlib.import_module(package), name, value)  # the next access is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(importlib.import_module(package))) | set(public))

    return __getattr__, __dir__


def import_without(name: str, optional: tuple[str, ...]) -> ModuleType:
    """``importlib.import_module(name)`` as if the ``optional`` modules (which ``name``
    imports in a ``try: ... except ImportError``, for features the caller does not use)
    were not installed; afterwards they import as usual. Those already imported are left
    as they are."""
    blocked = [m for m in optional if m not in sys.modules]
    for m in blocked:
        sys.modules[m] = None  # type: ignore[assignment]  # the import system's "not found"
    try:
        return importlib.import_module(name)
    finally:
        for m in blocked:
            if sys.modules.get(m, False) is None:
                del sys.modules[m]


def defer_package_init(package: str) -> None:
    """Let ``package``'s submodules be imported without running the package's own
    ``__init__`` (when it is installed and not imported yet): the ``__init__`` runs on the
    first look-up of a name the submodules have not set (a PEP 562 module ``__getattr__``),
    so ``import package; package.Name`` and ``from package import Name`` work as before.
    For a package whose ``__init__`` imports every format it has (aerofiles': OpenAir with
    dateutil's parser, Welt2000, XCSoar, FLARM) when a reader needs one (IGC): 15-25 ms of
    ``thermaltrack track``'s start (docs/flights.md, "Speed")."""
    if package in sys.modules:
        return
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return
    if spec is None or spec.loader is None or spec.submodule_search_locations is None:
        return  # not installed, or not a package
    module = importlib.util.module_from_spec(spec)

    def __getattr__(name: str):
        if module.__dict__.get("__getattr__") is __getattr__:
            del module.__dict__["__getattr__"]   # once: the package's own names from now on
            spec.loader.exec_module(module)      # the package's __init__ (its submodules already loaded are reused)
        try:
            return module.__dict__[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None

    module.__getattr__ = __getattr__  # type: ignore[attr-defined]
    sys.modules[package] = module
