"""The ``thermaltrack`` parser is lazy (issue 18, speed): a command's module is imported
only when that command is chosen, and the lazy parser is the full one, option for option."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from thermaltrack.cli import COMMAND_HELP, SUBCOMMANDS, build_parser

SRC = str(Path(__file__).resolve().parents[1] / "src")


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _options(p: argparse.ArgumentParser) -> list[tuple]:
    return [(tuple(a.option_strings), a.dest, repr(a.default), repr(a.choices), a.nargs, a.help, a.required)
            for a in p._actions]


def test_the_listing_is_the_full_parsers():
    assert build_parser().format_help() == build_parser(lazy=False).format_help()
    assert list(COMMAND_HELP) == [name.replace("_", "-") for name in SUBCOMMANDS]


@pytest.mark.parametrize("name", list(COMMAND_HELP))
def test_each_command_has_the_same_help_and_options(name):
    lazy, full = build_parser(), build_parser(lazy=False)
    a, b = _commands(lazy)[name], _commands(full)[name]
    assert a.prog == b.prog == f"thermaltrack {name}"
    assert a.format_help() == b.format_help()
    assert _options(a) == _options(b)
    assert a.get_default("func") is b.get_default("func") is not None  # the same run function


def test_an_unknown_command_is_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["trak"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice: 'trak'" in err[0] and "'track'" in err[0]


def test_track_parses_without_the_heavy_packages():
    # a new process: what `thermaltrack track FILE --no-figures` has imported once its
    # arguments are parsed and the package is loaded (none of these is needed for that)
    code = ("import sys\nfrom thermaltrack.cli import build_parser\n"
            "args = build_parser().parse_args(['track', 'f.igc', '--no-figures'])\n"
            "import thermaltrack\n"
            "print(' '.join(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'scipy', 'numba', 'matplotlib', 'pymavlink', 'dask', 'distributed', 'pyarrow', 'h3', 'jsbsim'})))\n")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC), capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == ""


def test_the_package_names_load_when_used():
    import thermaltrack

    assert thermaltrack.ThermalUKF.__name__ == "ThermalUKF"
    assert thermaltrack.presets.TABLE_4_1.name
    assert set(thermaltrack.__all__) <= set(dir(thermaltrack))
    with pytest.raises(AttributeError):
        thermaltrack.no_such_name  # noqa: B018


def test_a_reader_that_goes_away_is_not_a_traceback(tmp_path):
    # `thermaltrack track DIR --json | head -1`: six flights' documents (about 18 kB each)
    # overfill the pipe, so writes after the reader has gone fail (EPIPE) every time
    from _flightdata import flight_file

    for k in range(6):
        (tmp_path / f"f{k}.igc").write_bytes(flight_file("xcsoar_0asljd01.igc").read_bytes())  # copies: not one file
    p = subprocess.Popen([sys.executable, "-m", "thermaltrack", "track", str(tmp_path), "--json", "--no-figures",
                          "--quiet", "--out", str(tmp_path / "out")], env=dict(os.environ, PYTHONPATH=SRC),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline().startswith(b"{")
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 0
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def _modules_after_track(tmp_path, *extra: str, serial: bool) -> set[str]:
    """The modules a new process has imported after ``thermaltrack track`` on a shared flight."""
    from _flightdata import flight_file

    code = ("import sys\nfrom thermaltrack.cli import main\n"
            f"rc = main(['track', {str(flight_file('xcsoar_0asljd01.igc'))!r}, '--out', {str(tmp_path)!r}, '--quiet', "
            f"*{list(extra)!r}])\n"
            "print(rc)\nprint(' '.join(sorted(sys.modules)))\n")
    env = dict(os.environ, PYTHONPATH=SRC, MPLBACKEND="Agg")
    env.pop("THERMALTRACK_SERIAL", None)
    if serial:
        env["THERMALTRACK_SERIAL"] = "1"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()
    assert out[-2].strip() == "0"
    return set(out[-1].split())


@pytest.mark.flightdata
def test_track_runs_without_what_it_does_not_use(tmp_path):
    # issue 18's speed: importlib.resources' readers with zipfile (the map's assets are
    # files beside the module; 7 ms), and the heavy packages; with figures, the figures'
    # worker imports matplotlib, not this process
    mods = _modules_after_track(tmp_path / "a", "--no-figures", serial=True)
    assert not mods & {"matplotlib", "pymavlink", "dask", "pyarrow", "h3", "jsbsim"}
    # nor what the libraries it uses import for features it does not use: dateutil's parser
    # (pymap3d's str2dt, aerofiles' OpenAir reader: geo.py, flightlog/__init__.py), aerofiles'
    # other formats, OpenSSL's hashlib (the kernels' key: estimation/kernel_aot.py), numpy.ma
    # (np.median, np.unique, np.isin import it: _numeric.py), html's entity table (report/io.py),
    # tempfile and shutil with bz2 and lzma (fileio.py, cli/_validate.py; argparse's formatter:
    # cli/__init__.py), signal (report/background.py, for a killed child), strptime's module
    # (aerofiles decodes the HFDTE date and the C records' dates with it: flightlog/igc.py
    # gives it neither, their results are not read)
    assert not mods & {"dateutil.parser", "dateutil.tz", "aerofiles.openair", "aerofiles.welt2000",
                       "aerofiles.xcsoar", "aerofiles.flarmcfg", "hashlib", "_hashlib", "numpy.ma", "html.entities",
                       "tempfile", "shutil", "bz2", "lzma", "signal", "_strptime"}
    assert {"pymap3d", "aerofiles.igc.reader", "aerofiles.seeyou"} <= mods  # they did their work
    if "numba" not in mods:  # the kernels built ahead of time (tests/test_kernel_aot.py); numba imports zipfile
        assert not mods & {"zipfile", "importlib.readers"}
    assert "thermaltrack.flightlog.pipeline" in mods  # it did run
    from thermaltrack.report import background

    if background.available():  # the machine has an idle second core now: the parallel path
        mods = _modules_after_track(tmp_path / "b", serial=False)
        assert "matplotlib" not in mods and (tmp_path / "b" / "track_energy.png").stat().st_size > 0
    mods = _modules_after_track(tmp_path / "c", serial=True)  # serially, this process draws
    assert "matplotlib" in mods and (tmp_path / "c" / "track_energy.png").stat().st_size > 0


def test_the_deferred_packages_still_give_every_name(tmp_path):
    # a new process: the track path's import state, then every use the libraries document
    code = ("import sys\nimport thermaltrack.flightlog, thermaltrack.geo\n"
            "from aerofiles.igc.reader import Reader\n"
            "assert 'aerofiles.openair' not in sys.modules and 'dateutil.parser' not in sys.modules\n"
            "import aerofiles, pymap3d\n"
            "from aerofiles import OpenAirReader, SeeYouWriter\n"
            "print(aerofiles.IGCWriter.__name__, OpenAirReader.__module__, SeeYouWriter.__module__)\n"
            "print(pymap3d.str2dt('2020-05-06T07:08:09').isoformat())\n"
            "import dateutil.parser\nprint(dateutil.parser.parse('2021-01-02').date())\n"
            "try:\n    aerofiles.no_such_name\nexcept AttributeError as e:\n    print('AttributeError')\n")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC), capture_output=True,
                         text=True, check=True).stdout.split("\n")
    assert out[:4] == ["Writer aerofiles.openair.reader aerofiles.seeyou.writer", "2020-05-06T07:08:09",
                       "2021-01-02", "AttributeError"]


def test_import_without_leaves_the_module_importable():
    from thermaltrack._lazy import import_without

    sys.modules.pop("tests_no_such_optional", None)
    json_mod = import_without("json", ("tests_no_such_optional", "json"))  # json already imported: left alone
    assert json_mod.dumps([1]) == "[1]" and "tests_no_such_optional" not in sys.modules


def test_the_program_ends_without_teardown_but_with_its_exit_work(tmp_path):
    # thermaltrack's entry ends the process with os._exit after the atexit handlers and a
    # flush of its output (cli/__init__.py, end_process): the output is all there, the
    # handlers ran, the exit code is the command's
    code = ("import atexit, sys\nfrom thermaltrack.cli import end_process\n"
            f"atexit.register(lambda: open({str(tmp_path / 'ran')!r}, 'w').write('yes'))\n"
            "sys.stdout.write('x' * 100000)\nend_process(3)\n")
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC), capture_output=True)
    assert r.returncode == 3 and r.stdout == b"x" * 100000
    assert (tmp_path / "ran").read_text() == "yes"
    # a non-daemon thread still running: the plain exit, which waits for it (the thread
    # waits for a line this test sends once the process is at its end)
    code = ("import threading, sys\nfrom thermaltrack.cli import end_process\n"
            "t = threading.Thread(target=lambda: print('thread got', sys.stdin.readline().strip(), flush=True))\n"
            "t.start()\nprint('ending', flush=True)\nend_process(0)\n")
    p = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC), stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline() == "ending\n"
    out, _ = p.communicate("go\n", timeout=60)
    assert p.returncode == 0 and out == "thread got go\n"


@pytest.mark.parametrize("columns", [None, "", "abc", "0", "-3", "57", "200"])
def test_the_help_width_is_shutils(monkeypatch, columns):
    # cli/__init__.py asks for the terminal's width as shutil.get_terminal_size does (COLUMNS,
    # else standard output's terminal, else 80), without importing shutil
    import shutil

    from thermaltrack.cli import _terminal_columns

    if columns is None:
        monkeypatch.delenv("COLUMNS", raising=False)
    else:
        monkeypatch.setenv("COLUMNS", columns)
    assert _terminal_columns() == shutil.get_terminal_size().columns
