"""Every subcommand refuses bad arguments before any work: one line on stderr naming the
argument, exit code 2, no traceback (issue 12: 25 of 110 abusive command lines ended in a
traceback, ``track`` after its whole analysis). In process, through the CLI's own parser."""
from __future__ import annotations

import pytest

from _flightdata import flight_file  # noqa: E402

from thermaltrack.cli import main

IGC = str(flight_file("xcsoar_0asljd01.igc"))
LIVE = ["live", "--connect", "udpin:127.0.0.1:14550"]
SIM = ["sim-vehicle", "--listen", "udpin:127.0.0.1:14560"]

BAD = [
    (["closedloop", "--wind", "nan", "0"], "--wind"),
    (["closedloop", "--seed", "-1"], "--seed"),
    (["closedloop", "--seeds", "100000000"], "--seeds"),
    (["closedloop", "--duration", "1e12"], "--duration"),
    (["closedloop", "--duration", "-5"], "--duration"),
    (["closedloop", "--dpi", "100000"], "--dpi"),
    (["closedloop", "--telemetry-hz", "0"], "--telemetry-hz"),
    (["closedloop", "--ceiling", "nan"], "--ceiling"),
    (["openloop", "--seeds", "0"], "--seeds"),
    (["openloop", "--seed", "1.5"], "--seed"),
    (["openloop", "--dpi", "inf"], "--dpi"),
    (["compare", "--seeds", "100000000"], "--seeds"),
    (["compare", "--batch-seeds", "-3"], "--batch-seeds"),
    (["demo", "--seeds", "abc"], "--seeds"),
    (["demo", "--duration", "0"], "--duration"),
    ([*LIVE, "--source-system", "999"], "--source-system"),
    ([*LIVE, "--target-system", "300"], "--target-system"),
    ([*LIVE, "--target-system", "0"], "--target-system"),
    ([*LIVE, "--duration", "-5"], "--duration"),
    ([*LIVE, "--home", "91,0,0"], "--home"),
    ([*LIVE, "--home", "0,181,0"], "--home"),
    ([*LIVE, "--rate", "nan"], "--rate"),
    ([*LIVE, "--fence-radius", "-1"], "--fence-radius"),
    ([*LIVE, "--retries", "-1"], "--retries"),
    ([*LIVE, "--rc-channel", "40"], "--rc-channel"),
    (["live", "--connect", "udpin:127.0.0.1:99999"], "--connect"),
    (["live", "--connect", "tcp:127.0.0.1:0"], "--connect"),
    ([*SIM, "--wstar", "nan"], "--wstar"),
    ([*SIM, "--sysid", "0"], "--sysid"),
    ([*SIM, "--time-scale", "-2"], "--time-scale"),
    ([*SIM, "--wind", "100,0"], "--wind"),
    ([*SIM, "--seed", "-7"], "--seed"),
    (["sim-vehicle", "--listen", "udpout:localhost:70000"], "--listen"),
    (["track", IGC, "--max-input-mb", "-1"], "--max-input-mb"),
]


def _one_line_error(capsys, argv, name):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert name in err and "error" in err, err
    return err


@pytest.mark.parametrize("argv, name", BAD, ids=[" ".join(a[:1] + a[-2:]) for a, _ in BAD])
def test_bad_values_are_one_line_and_exit_2(capsys, argv, name):
    _one_line_error(capsys, argv, name)


def _out_cases(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return [str(f), str(f / "under"), "/proc/1/nowhere"]


@pytest.mark.parametrize("command", ["track", "closedloop", "openloop", "compare", "demo"])
def test_out_that_cannot_be_a_folder_is_refused_before_the_work(capsys, tmp_path, command):
    head = ["track", IGC] if command == "track" else [command]
    for out in _out_cases(tmp_path):
        err = _one_line_error(capsys, [*head, "--out", out], "--out")
        assert "is a file" in err or "cannot write" in err, err


@pytest.mark.parametrize("argv, option", [(LIVE, "--superlog"), (SIM, "--summary")])
def test_output_files_are_checked(capsys, tmp_path, argv, option):
    for bad in (str(tmp_path), str(tmp_path / "f" / "x.csv"), "/proc/1/nowhere/x.csv"):
        (tmp_path / "f").write_text("x")
        _one_line_error(capsys, [*argv, option, bad], option)


def test_the_default_track_folder_is_checked_before_the_analysis(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").write_text("a file where the output folder goes")
    assert main(["track", IGC, "--no-figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a file" in err and "Traceback" not in err


def test_an_output_folder_on_a_filesystem_without_o_tmpfile_is_still_writable(tmp_path, monkeypatch):
    # O_TMPFILE refused with another error than the ones tempfile names (EOPNOTSUPP: a FUSE or
    # network filesystem): the check falls back to a named file, as tempfile does, not "cannot write"
    import errno
    import os

    from thermaltrack.cli import _validate

    real_open = os.open

    def no_tmpfile(path, flags, *args, **kwargs):
        if flags & getattr(os, "O_TMPFILE", 0) == getattr(os, "O_TMPFILE", -1):
            raise OSError(errno.EOPNOTSUPP, "Operation not supported")
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", no_tmpfile)
    assert _validate.out_dir(str(tmp_path)) == str(tmp_path)
    assert _validate.out_dir(str(tmp_path / "new" / "run")) == str(tmp_path / "new" / "run")
