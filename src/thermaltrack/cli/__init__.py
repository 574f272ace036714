"""The ``thermaltrack`` command: one subcommand per job, each in its own module.

Each module in ``SUBCOMMANDS`` exposes ``register(subparsers)`` (adds its parser and sets
``func``) and ``run(args) -> int``. The parser is lazy: ``thermaltrack --help`` lists the
commands from :data:`COMMAND_HELP` and a command's module is imported, and its parser
built, only when that command is chosen (or its ``--help`` asked for), so ``thermaltrack
track`` does not pay for importing ``live`` (pymavlink, scipy.optimize) or ``map`` (dask).
``build_parser(lazy=False)`` builds every command's parser at once, as the modules
register them (tests/test_cli_lazy.py: the same help and options both ways).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Iterator
from typing import NoReturn

from ..errors import OPTIONAL_PACKAGES, MissingExtraError, ThermaltrackError

__all__ = ["main", "entry", "build_parser", "SUBCOMMANDS", "COMMAND_HELP"]

#: subcommand modules under ``thermaltrack.cli``, in the order ``--help`` lists them
SUBCOMMANDS: list[str] = ["openloop", "closedloop", "wind", "compare", "demo", "live", "sim_vehicle", "track", "aircraft", "map",
                          "mission"]

#: each command's one-line help in ``thermaltrack --help``, without importing its module; the
#: same text as the module's ``add_parser(help=...)`` (tests/test_cli_lazy.py)
COMMAND_HELP: dict[str, str] = {
    "openloop": "open-loop tracking experiment (thesis section 4.1, Table 4.2)",
    "closedloop": "closed-loop soaring experiment (thesis section 4.4, Tables 4.3-4.4)",
    "wind": "closed loop in wind: no drift vs autopilot wind vs estimated wind (docs/wind.md)",
    "compare": "UKF vs EKF vs batch least squares on identical samples (thesis section 4.2)",
    "demo": "run the experiments on their defaults and write an index page",
    "live": "MAVLink companion: track thermals live and command the orbit",
    "sim-vehicle": "simulated ArduPlane-style glider speaking MAVLink (for testing live)",
    "track": "find thermals in a recorded flight (IGC, .bin, .tlog, superlog.csv)",
    "aircraft": "simulated aircraft: list, measure a JSBSim polar, energy-rate budget",
    "map": "thermal hotspot map from many flights (IGC archives, folders, zip/tar)",
    "mission": "many thermals: a cross-country task or endurance with a thermal memory",
}


def _terminal_columns() -> int:
    """``shutil.get_terminal_size().columns`` (COLUMNS, else the terminal of standard
    output, else 80), what argparse's formatter asks for, without shutil's import (which
    imports bz2, lzma and zlib: 2-3 ms of ``thermaltrack track``'s start, where argparse
    makes a formatter for each option it adds)."""
    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns > 0:
        return columns
    try:
        size = os.get_terminal_size(sys.__stdout__.fileno())
    except (AttributeError, ValueError, OSError):
        return 80
    return size.columns or 80


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every command's help: each option's default shown (unless its help already says it,
    or it has none), and plain text: reStructuredText's double backticks are dropped."""

    def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 24, width: int | None = None):
        if width is None:  # as argparse's: the terminal's width less 2
            width = _terminal_columns() - 2
        super().__init__(prog, indent_increment, max_help_position, width)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or "default" in text.lower() or action.default in (None, argparse.SUPPRESS, False):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            text += " (default: %(default)s)"
        return text

    def format_help(self) -> str:
        return super().format_help().replace("``", "")


class Parser(argparse.ArgumentParser):
    """A parser whose errors are one line: ``thermaltrack X: error: argument --seed: ...``,
    exit code 2 (argparse's usage block is in ``--help``)."""

    def error(self, message: str) -> "NoReturn":  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _SubParsers:
    """``add_subparsers()``'s action with every command's parser made with :class:`HelpFormatter`."""

    def __init__(self, action: argparse._SubParsersAction):
        self._action = action

    def add_parser(self, name: str, **kwargs) -> argparse.ArgumentParser:
        kwargs["formatter_class"] = HelpFormatter  # one look for every command
        return self._action.add_parser(name, **kwargs)

    def discard(self, name: str) -> None:
        """Forget command ``name``'s parser (one its ``register`` left half made)."""
        self._action._name_parser_map.pop(name, None)
        self._action._choices_actions[:] = [a for a in self._action._choices_actions if a.dest != name]


class _LazyParsers(dict):
    """The subparsers' name -> parser map (argparse's ``_name_parser_map`` and ``choices``)
    with each parser built on its first look-up: argparse looks up only the chosen command.
    A dict (code that walks ``choices`` expects one) whose every read goes through
    :meth:`__getitem__` (``__iter__`` overridden, so ``dict(choices)`` does too)."""

    def __init__(self, build: Callable[[str], None]):
        super().__init__()
        self._build = build

    def __getitem__(self, name: str) -> argparse.ArgumentParser:
        parser = super().__getitem__(name)  # KeyError for an unknown command, as argparse expects
        if parser is None:
            self._build(name)
            parser = super().__getitem__(name)
        return parser

    def get(self, name, default=None):
        return self[name] if name in self else default

    def __iter__(self) -> Iterator[str]:
        return iter(list(self.keys()))

    def values(self):
        return [self[k] for k in self.keys()]

    def items(self):
        return [(k, self[k]) for k in self.keys()]


class _LazySubParsers:
    """What a module's ``register`` is given when its command is chosen: ``add_parser``
    makes the parser as argparse's would (prog, :class:`HelpFormatter`), under the name the
    listing already has; the listing's help is :data:`COMMAND_HELP`'s."""

    def __init__(self, action: argparse._SubParsersAction, parsers: _LazyParsers):
        self._action, self._parsers = action, parsers

    def add_parser(self, name: str, **kwargs) -> argparse.ArgumentParser:
        kwargs.pop("help", None)
        kwargs.setdefault("prog", f"{self._action._prog_prefix} {name}")
        kwargs["formatter_class"] = HelpFormatter
        parser = self._action._parser_class(**kwargs)
        self._parsers[name] = parser
        return parser

    def discard(self, name: str) -> None:
        """Nothing to forget: the stand-in's ``add_parser`` replaces the half-made parser."""


def _command_module(name: str):
    """The module of command ``name`` (a module name of SUBCOMMANDS), or the
    :class:`MissingExtraError` of the optional package it needs."""
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:  # an optional extra is missing
        if exc.name and exc.name.startswith(__name__):
            raise
        return MissingExtraError(exc.name, f"thermaltrack {name.replace('_', '-')}")


def _register(sub, name: str) -> None:
    """Command ``name``'s parser into ``sub``, or a stand-in that says which extra it needs:
    a missing optional package may show when its module is imported or only when
    ``register`` imports what the options' defaults come from (``live``: the commander)."""
    module = _command_module(name)
    if not isinstance(module, MissingExtraError):
        try:
            module.register(sub)
            return
        except ModuleNotFoundError as exc:
            top = (exc.name or "").split(".")[0]
            if top not in OPTIONAL_PACKAGES:
                raise  # not a missing extra: a bug to surface
            module = MissingExtraError(top, f"thermaltrack {name.replace('_', '-')}")
            sub.discard(name.replace("_", "-"))
    _add_stand_in(sub, name, module)


def _add_stand_in(sub, name: str, err: MissingExtraError) -> None:
    stand_in = sub.add_parser(name.replace("_", "-"), help=f"(unavailable: {err})")
    run = _unavailable(err)
    stand_in.set_defaults(func=run)

    def take_everything(args=None, namespace=None):  # the command cannot run: its options do not matter
        ns = namespace if namespace is not None else argparse.Namespace()
        ns.func = run
        return ns, []

    stand_in.parse_known_args = take_everything  # argparse's REMAINDER refuses a leading --option


def build_parser(lazy: bool = True) -> argparse.ArgumentParser:
    """The ``thermaltrack`` parser; ``lazy`` (the default): each command's parser is built
    when the command is chosen (module docstring), else all of them now."""
    from .. import __version__

    parser = Parser(
        prog="thermaltrack",
        formatter_class=HelpFormatter,
        description="Find and track atmospheric thermals with an Unscented Kalman Filter (Hazard 2010).",
    )
    parser.add_argument("--version", action="version", version=f"thermaltrack {__version__}")
    action = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    if not lazy:
        sub = _SubParsers(action)
        for name in SUBCOMMANDS:
            _register(sub, name)
        return parser
    modules = {name.replace("_", "-"): name for name in SUBCOMMANDS}

    def build(command: str) -> None:
        _register(_LazySubParsers(action, parsers), modules[command])

    parsers = _LazyParsers(build)
    action._name_parser_map = action.choices = parsers
    for command in modules:
        parsers[command] = None
        action._choices_actions.append(action._ChoicesPseudoAction(command, (), COMMAND_HELP[command]))
    return parser


def _unavailable(err: MissingExtraError):
    def run(args: argparse.Namespace) -> int:
        raise err

    return run


#: OpenBLAS's threads for a command run: one (unless the caller set it). The commands' linear
#: algebra is 4 x 4 and 2 x 2 matrices, where BLAS threads only cost their start: numpy's
#: import takes about half the CPU time with one (docs/flights.md, "Speed")
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1"}


#: commands whose module has ``prestart(argv)``: work started before the arguments are
#: parsed (``track``: its figure worker), returning what releases it or None
PRESTART = ("track",)


def main(argv: list[str] | None = None) -> int:
    if "numpy" not in sys.modules:  # it reads them when it is imported
        for key, value in BLAS_THREADS.items():
            os.environ.setdefault(key, value)
    argv = sys.argv[1:] if argv is None else list(argv)
    release = None
    if argv and argv[0] in PRESTART:
        release = importlib.import_module(f"{__name__}.{argv[0]}").prestart(argv[1:])
    try:
        return _main(argv)
    finally:
        if release is not None:
            release()


def entry() -> "NoReturn":
    """The program: ``python -m thermaltrack`` and the ``thermaltrack`` script. Runs
    :func:`main` on ``sys.argv`` and ends the process with its exit code, without the
    interpreter's teardown when nothing is left to do (:func:`end_process`)."""
    end_process(main())


def end_process(code: int) -> "NoReturn":
    """End the process with exit code ``code`` as the interpreter's exit would, less its
    teardown: freeing every module's objects one by one (numpy's, the parser's, ours) is
    40-60 ms of ``thermaltrack track``'s 0.3 s (docs/flights.md, "Speed") and writes
    nothing (every output file is complete when written: atomic writes; every forked child
    has been waited for). What the exit does that matters still happens, in its order:
    non-daemon threads are waited for (else: the plain exit), the ``atexit`` handlers run
    (logging's, matplotlib's, tqdm's), standard output and error are flushed. The plain
    exit when a profiler or tracer is attached (``python -m cProfile``, coverage: they
    write their results at exit) or a flush fails (a closed pipe: the exit reports it as
    Python does)."""
    import threading

    if (sys.getprofile() is not None or sys.gettrace() is not None
            or any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread())):
        sys.exit(code)
    import atexit

    run_exit_functions = getattr(atexit, "_run_exitfuncs", None)
    if run_exit_functions is None:  # pragma: no cover - not CPython
        sys.exit(code)
    run_exit_functions()  # and forgets them: the plain exit below would not run them twice
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except BaseException:
        sys.exit(code)
    os._exit(code)


def _main(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from ..progress import announce_compilation

    try:
        with announce_compilation(quiet=bool(getattr(args, "quiet", False))):  # the kernels' first compilation
            return int(args.func(args) or 0)
    except ThermaltrackError as exc:
        print(f"thermaltrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # an optional package imported when the command runs
        top = (exc.name or "").split(".")[0]
        if top not in OPTIONAL_PACKAGES:
            raise  # not a missing extra: a bug to surface
        print(f"thermaltrack {args.command}: error: {MissingExtraError(top, f'thermaltrack {args.command}')}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"thermaltrack {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`thermaltrack track f.igc | head`): stop quietly
        if sys.stdout is sys.__stdout__:  # the process's own: no second error at exit's flush
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    entry()
