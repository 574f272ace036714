"""PEP 562 lazy exports for the package ``__init__`` files: a name is imported from its
module when first used, so importing a package (or any module in it) does not import
every sibling module. Why: ``thermaltrack track`` starts a new process per run, and the
eager ``__init__`` imports were a third of its start (docs/flights.md, "Speed")."""
from __future__ import annotations

import importlib
from collections.abc import Callable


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
