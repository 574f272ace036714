"""Parameters documented once: units, range and help carried by the configuration dataclasses.

After ArduPilot's ``@Param`` documentation (each parameter with a display name, a
description, its units and its range, written beside the parameter in the source and
turned into the ground station's and the wiki's tables), a field of a configuration
dataclass says what it is::

    @dataclass(frozen=True)
    class SafetyLimits:
        fence_radius_m: float = param(1500.0, "the orbit circle must stay within this distance of home",
                                      units="m", lo=0.0, lo_open=True, option="--fence-radius")

and from that one place come

* the range check of the dataclass itself (:func:`check_ranges`, called in ``__post_init__``:
  one line, ``SafetyLimits.fence_radius_m must be a number > 0 [m], got -5.0``);
* the command-line options, their defaults, help and range checks
  (:func:`thermaltrack.cli._options.add_options`): no default is written twice;
* the parameter tables of ``docs/parameters.md`` (:func:`parameters_markdown`;
  ``python -m thermaltrack.config_meta docs/parameters.md`` writes it, a test fails when
  it is stale).

Cross-field rules (``min_alt_m < max_alt_m``, a hysteresis) stay in ``__post_init__``.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import sys
from dataclasses import dataclass
from typing import Any

from .errors import ConfigurationError

__all__ = ["Param", "param", "params", "param_of", "check_ranges", "markdown_table", "parameters_markdown",
           "DOCUMENTED", "META_KEY"]

#: the key of :class:`Param` in a dataclass field's ``metadata``
META_KEY = "thermaltrack.param"


@dataclass(frozen=True)
class Param:
    """What one configuration field is (ArduPilot's ``@Param``: description, units, range).

    help : one sentence, what the parameter does (the option's help, the table's text)
    units : SI units as written in the docs (``"m"``, ``"s"``, ``"m/s"``, ``"Hz"``, ``"us"``), ``""`` none
    lo, hi : the range (``None``: unbounded on that side); ``lo_open``/``hi_open`` exclude the bound
    integer : the value is an integer
    allow_inf : ``+inf`` is a value (``inf``: no limit)
    choices : the allowed values of a text parameter
    option : the command-line option (stable name, e.g. ``"--fence-radius"``; a bool with
        default True as ``"--no-..."``); ``None``: not on the command line
    none_means : ``None`` is a value and means this (e.g. "the aircraft's current height")
    """

    help: str
    units: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] | None = None
    option: str | None = None
    none_means: str | None = None

    def describe(self) -> str:
        """The range in words: ``a number > 0``, ``an integer >= 1 and <= 18``, ``one of cw, ccw``."""
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        fmt = (lambda x: str(int(x))) if self.integer else (lambda x: f"{x:g}")
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {fmt(self.lo)}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {fmt(self.hi)}")
        text = ("an integer" if self.integer else "a number") + (" " + " and ".join(parts) if parts else "")
        if self.allow_inf:
            text += " (or inf)"
        return text

    def range_text(self) -> str:
        """The range as the docs' table shows it: ``(0, 3600]``, ``1..18``, ``cw, ccw``, ``> 0``."""
        if self.choices is not None:
            return ", ".join(self.choices)
        if self.lo is None and self.hi is None:
            return "any" + (" or inf" if self.allow_inf else "")
        if self.integer and self.lo is not None and self.hi is not None and not (self.lo_open or self.hi_open):
            return f"{int(self.lo)}..{int(self.hi)}"
        if self.lo is not None and self.hi is not None:
            return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}" + (", inf" if self.allow_inf else "")
        return f"{'<' if self.hi_open else '<='} {self.hi:g}"

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is out of range (``None``: it is fine)."""
        if value is None:
            return None if self.none_means is not None else "must be given"
        if isinstance(value, (tuple, list)):  # a list parameter: every element in the range, at least one
            if not value:
                return "must have at least one value"
            for v in value:
                why = self.problem(v)
                if why is not None:
                    return f"(every value) {why}"
            return None
        if self.choices is not None:
            return None if value in self.choices else f"must be {self.describe()}"
        if isinstance(value, str):  # a name (a preset, a polar): checked where it is looked up
            return None if (self.lo is None and self.hi is None) else f"must be {self.describe()}"
        if isinstance(value, bool):
            return None if (self.lo is None and self.hi is None) else f"must be {self.describe()}"
        try:
            v = float(value)
        except (TypeError, ValueError):
            return f"must be {self.describe()}"
        if math.isnan(v) or (math.isinf(v) and not (self.allow_inf and v > 0)):
            return f"must be {self.describe()}"
        if self.integer and v != int(v):
            return f"must be {self.describe()}"
        if ((self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo))
                or (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))):
            return f"must be {self.describe()}"
        return None


def param(default: Any, help: str, *, units: str = "", lo: float | None = None, hi: float | None = None,
          lo_open: bool = False, hi_open: bool = False, integer: bool = False, allow_inf: bool = False,
          choices: tuple[str, ...] | None = None, option: str | None = None, none_means: str | None = None) -> Any:
    """A dataclass field with its default and its :class:`Param` (see the module docstring)."""
    meta = Param(help, units, lo, hi, lo_open, hi_open, integer, allow_inf,
                 None if choices is None else tuple(choices), option, none_means)
    if default is None and none_means is None:
        raise TypeError(f"param {help!r}: a default of None needs none_means")
    return dataclasses.field(default=default, metadata={META_KEY: meta})


def param_of(f: dataclasses.Field) -> Param | None:
    """The :class:`Param` of a dataclass field, or ``None``."""
    return f.metadata.get(META_KEY)


def params(cls: Any) -> list[tuple[dataclasses.Field, Param]]:
    """The documented fields of a dataclass (class or instance), in order."""
    return [(f, p) for f in dataclasses.fields(cls) if (p := param_of(f)) is not None]


def check_ranges(obj: Any) -> None:
    """Raise :class:`ConfigurationError` (one line) for the first documented field out of its range."""
    for f, p in params(obj):
        value = getattr(obj, f.name)
        why = p.problem(value)
        if why is not None:
            unit = f" [{p.units}]" if p.units else ""
            raise ConfigurationError(f"{type(obj).__name__}.{f.name} {why}{unit}, got {value!r}")


def _default_text(value: Any, p: Param) -> str:
    if isinstance(value, (tuple, list)):
        return ",".join(_default_text(v, p) for v in value)
    if value is None:
        return f"None ({p.none_means})"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:g}"
    return str(value)


def markdown_table(cls: Any) -> str:
    """The parameter table of one dataclass: name, option, default, units, range, description."""
    rows = ["| parameter | option | default | units | range | description |", "|---|---|---|---|---|---|"]
    for f, p in params(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        cells = [f"`{f.name}`", f"`{p.option}`" if p.option else "", _default_text(default, p), p.units or "-",
                 p.range_text(), p.help]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


#: The documented configuration classes, ``module:Class``, in the order of docs/parameters.md.
DOCUMENTED: tuple[str, ...] = (
    "thermaltrack.link.mavlink_companion:LiveConfig",
    "thermaltrack.link.commander:SafetyLimits",
    "thermaltrack.link.commander:CommanderConfig",
    "thermaltrack.control.soaring:AutoSoaringParams",
    "thermaltrack.control.soaring:OrbitParams",
    "thermaltrack.link.sim_vehicle:SimVehicleConfig",
    "thermaltrack.sim.closedloop:ClosedLoopConfig",
    "thermaltrack.sim.wind_experiment:WindExperimentConfig",
    "thermaltrack.experiments:OpenLoopExperiment",
    "thermaltrack.experiments:CompareExperiment",
    "thermaltrack.sim.mission_loop:MissionRunConfig",
    "thermaltrack.control.mission:MissionParams",
    "thermaltrack.sensing.wind:WindTriangleConfig",
    "thermaltrack.sensing.wind:CirclingWindConfig",
    "thermaltrack.sensing.wind:ThermalDriftConfig",
)


def _load(path: str) -> Any:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def parameters_markdown() -> str:
    """The text of ``docs/parameters.md``: one table per class of :data:`DOCUMENTED`."""
    out = ["# Parameters", "",
           "<!-- generated by `python -m thermaltrack.config_meta docs/parameters.md` from the dataclasses' field "
           "metadata (thermaltrack.config_meta); do not edit by hand: tests/test_config_meta.py fails when it is "
           "stale -->", "",
           "Every configuration parameter below is written once, in its dataclass, with its units, range and "
           "description (after ArduPilot's `@Param` documentation). The command-line options, their defaults and "
           "range checks, the dataclass's own check and these tables all come from there. A value out of its "
           "range is a one-line error, from the command line and from the library alike.", "",
           "A field is documented with `param(default, help, units=..., lo=..., hi=..., option=...)` "
           "(`thermaltrack.config_meta`); any command turns a class's fields into options with "
           "`thermaltrack.cli._options` (used by live, sim-vehicle, closedloop, wind, openloop, compare, mission):", "",
           "```python",
           "import argparse",
           "from thermaltrack.cli._options import add_options, from_args",
           "from thermaltrack.link.commander import SafetyLimits",
           "",
           "p = argparse.ArgumentParser()",
           "add_options(p, SafetyLimits)          # --fence-radius M, --min-alt M, --max-alt M: defaults from the class",
           "limits = from_args(SafetyLimits, p.parse_args([\"--fence-radius\", \"900\"]))",
           "assert limits == SafetyLimits(fence_radius_m=900.0)",
           "```", ""]
    for path in DOCUMENTED:
        cls = _load(path)
        doc = (cls.__doc__ or "").strip().splitlines()
        out += [f"## `{cls.__name__}`", "", f"`{path.replace(':', '.')}`: {doc[0] if doc else ''}", "",
                markdown_table(cls), ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """``python -m thermaltrack.config_meta PATH``: write the parameter tables to PATH (atomically)."""
    from .fileio import write_atomic

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m thermaltrack.config_meta docs/parameters.md", file=sys.stderr)
        return 2
    write_atomic(argv[0], parameters_markdown())
    print(f"wrote {argv[0]}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
