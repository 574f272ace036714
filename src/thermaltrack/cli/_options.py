"""Command-line options generated from a configuration dataclass's field metadata.

A field documented with :func:`thermaltrack.config_meta.param` (units, range, help, the
option's stable name) becomes an argparse option whose default is the field's default (or
a given instance's value), whose type checks the range (one-line error, exit code 2) and
whose help carries the units. :func:`from_args` builds the dataclass back from the parsed
arguments. No default is written in the CLI: change it in the dataclass and the option,
its ``--help`` and docs/parameters.md follow. Any subcommand can use it (``track`` and
``map`` included: ``add_options(p, SomeConfig)``, then ``from_args(SomeConfig, args)``).
"""
from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Collection, Mapping
from typing import Any

from ..config_meta import Param, params

__all__ = ["add_options", "from_args", "option_type", "generated_field", "add_output_options", "add_command"]


def add_command(subparsers: Any, name: str, help: str, module_doc: str | None) -> argparse.ArgumentParser:
    """The subcommand ``name``'s parser: ``help`` in the command list, and as its ``--help``
    description the second paragraph of its module's docstring (the first is the summary line)."""
    return subparsers.add_parser(name, help=help, description=module_doc.split("\n\n")[1] if module_doc else None)


def add_output_options(parser: Any, default_out: str, *, progress: bool = True) -> None:
    """``--out DIR`` (the command's output folder, checked writable) and, for a command with a
    progress bar, ``--quiet``: the same two options, words and checks in every experiment command."""
    from . import _validate as V

    parser.add_argument("--out", type=V.out_dir, default=default_out, help=f"output directory (default {default_out})")
    if progress:
        parser.add_argument("--quiet", action="store_true", help="no progress bar (it shows only on a terminal)")


def option_type(p: Param):
    """The argparse ``type=`` of a documented number: the text to a number in the field's range, or
    ``argparse.ArgumentTypeError`` with the same words as the dataclass's own check."""

    def parse(text: str) -> float | int:
        try:
            v: float | int = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {p.describe()}, got {text!r}") from None
        why = p.problem(v)
        if why is not None:
            raise argparse.ArgumentTypeError(f"{why}, got {text!r}")
        return int(v) if p.integer else v

    parse.__name__ = "integer" if p.integer else "number"  # argparse names the type in some messages
    return parse


def _list_type(p: Param, *, choices: tuple[str, ...] | None, text: bool):
    """Comma-separated values, each one checked as the field's range (or ``choices``) says."""
    number = None if text else option_type(p)
    allowed = choices if choices is not None else p.choices

    def parse(arg: str) -> tuple:
        items = [v.strip() for v in arg.split(",") if v.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"needs at least one value, got {arg!r}")
        if text:
            bad = [v for v in items if allowed is not None and v not in allowed]
            if bad:
                raise argparse.ArgumentTypeError(f"{bad[0]!r} is not one of {', '.join(allowed)}")
            return tuple(items)
        return tuple(number(v) for v in items)

    parse.__name__ = "list"
    return parse


def _choice_type(allowed: tuple[str, ...]):
    """A name among ``allowed``, in any case (``table_4_1`` is ``TABLE_4_1``); argparse names the choices."""
    by_lower = {c.lower(): c for c in allowed}

    def parse(text: str) -> str:
        return by_lower.get(text.strip().lower(), text)

    parse.__name__ = "choice"
    return parse


def _is_text(f: dataclasses.Field, default: Any) -> bool:
    return isinstance(default, str) or f.type in ("str", str)


def _is_bool(f: dataclasses.Field, default: Any) -> bool:
    return isinstance(default, bool) or f.type in ("bool", bool)


def generated_field(action: argparse.Action) -> str | None:
    """``"Class.field"`` when the option was made by :func:`add_options` (tests check that no literal
    default stands beside a documented field)."""
    return getattr(action, "thermaltrack_field", None)


def add_options(parser: Any, cls: Any, *, base: Any = None, dest_prefix: str = "", only: Collection[str] | None = None,
                exclude: Collection[str] = (), options: Mapping[str, str] | None = None,
                choices: Mapping[str, tuple[str, ...]] | None = None, help_prefix: str = "") -> list[argparse.Action]:
    """Add an option for every documented field of ``cls`` that has one (``Param.option``).

    base : an instance whose values are the defaults (default: the class's own defaults)
    dest_prefix : prefix of each option's ``dest`` (the field name), to keep two classes apart
    only, exclude : field names to take, or to leave out
    options : field name -> option name, where this command names it differently
    choices : field name -> the choices this command offers (a subset of the field's)
    help_prefix : text put before each help (``"automatic rule: "``)
    """
    made = []
    names = dict(options or {})
    for f, p in params(cls):
        option = names.get(f.name, p.option)
        if option is None or (only is not None and f.name not in only) or f.name in exclude:
            continue
        default = getattr(base, f.name) if base is not None else f.default
        unit = f" [{p.units}]" if p.units else ""
        text = f"{help_prefix}{p.help}{unit}"
        if default is None:
            text += f" (default: {p.none_means})"
        kw: dict[str, Any] = {"dest": dest_prefix + f.name, "default": default, "help": text}
        if isinstance(default, tuple):  # a list parameter: comma-separated values
            kw["type"] = _list_type(p, choices=(choices or {}).get(f.name), text=isinstance(default[0], str))
            kw["metavar"] = "A,B,..."
            kw["help"] = text + f" (default: {','.join(str(v) for v in default)})"
        elif _is_bool(f, default):
            kw["action"] = "store_false" if default else "store_true"
        elif p.choices is not None:
            kw["choices"] = tuple((choices or {}).get(f.name, p.choices))
            if not set(kw["choices"]) <= set(p.choices):
                raise ValueError(f"{cls.__name__}.{f.name}: choices {kw['choices']} not among {p.choices}")
            kw["type"] = _choice_type(kw["choices"])
        elif _is_text(f, default):
            kw["metavar"] = "NAME"
        else:
            kw["type"] = option_type(p)
            kw["metavar"] = p.units.upper() if p.units else "N"
        action = parser.add_argument(option, **kw)
        action.thermaltrack_field = f"{cls.__name__}.{f.name}"
        made.append(action)
    return made


def from_args(cls: Any, args: argparse.Namespace, *, base: Any = None, dest_prefix: str = "", **changes: Any) -> Any:
    """``cls`` (or ``base`` with changes) from the options :func:`add_options` made, plus ``changes``."""
    values = {f.name: getattr(args, dest_prefix + f.name) for f, _ in params(cls)
              if hasattr(args, dest_prefix + f.name) and f.name not in changes}
    values.update(changes)
    return cls(**values) if base is None else dataclasses.replace(base, **values)
