"""Output work in forked children (report/background.py; issue 18, ``track``'s speed): the
same files as the serial run, a child's error raised in the parent as one line, a killed
child named, no child left behind, and the serial path where forking is not wanted."""
from __future__ import annotations

import os
import signal

import pytest

from _flightdata import flight_file
from thermaltrack.errors import InputError
from thermaltrack.report import background
from thermaltrack.report.background import Background, BackgroundError, Worker

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this platform: the serial path only")


def _no_children_left() -> bool:
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return True
    return False


def _value(x):
    return {"pid": os.getpid(), "x": x * 2}


def _fails():
    raise InputError("flight.igc line 7: a bad fix")


def _killed():
    os.kill(os.getpid(), signal.SIGKILL)


def _unpicklable_error():
    class Local(Exception):  # a class pickle cannot find by name
        pass

    raise Local("only the text survives")


def test_a_background_call_returns_its_value_from_another_process():
    job = Background("a sum", _value, 21)
    out = job.result()
    assert out["x"] == 42 and out["pid"] != os.getpid()
    assert job.result() == out  # read again: the same answer, no second wait
    assert _no_children_left()


def test_a_childs_error_is_raised_in_the_parent():
    with pytest.raises(InputError, match="line 7: a bad fix"):
        Background("a fit", _fails).result()
    with pytest.raises(BackgroundError, match="only the text survives"):
        Background("a fit", _unpicklable_error).result()
    with pytest.raises(BackgroundError, match=r"the plot: its process was killed by signal 9 \(SIGKILL\)"):
        Background("the plot", _killed).result()
    assert _no_children_left()


def _setup():
    os.environ["THERMALTRACK_TEST_PREPARED"] = "yes"  # in the child only


def _prepared(k):
    return k, os.environ.get("THERMALTRACK_TEST_PREPARED")


def _bad_setup():
    raise InputError("the setup failed")


def test_a_worker_prepares_then_answers_its_jobs_in_order():
    with Worker("w", _setup) as w:
        for k in range(3):
            w.submit(_prepared, k)
        assert [w.result() for _ in range(3)] == [(k, "yes") for k in range(3)]
        w.submit(_fails)
        with pytest.raises(InputError):
            w.result()
        w.submit(_prepared, 9)  # an error does not end the worker
        assert w.result() == (9, "yes")
    assert "THERMALTRACK_TEST_PREPARED" not in os.environ
    assert _no_children_left()
    with Worker("w", _bad_setup) as w:  # the setup's error is every job's answer
        w.submit(_prepared, 1)
        with pytest.raises(InputError, match="the setup failed"):
            w.result()
    with Worker("the figures") as w:
        w.submit(_killed)
        with pytest.raises(BackgroundError, match="the figures: its process was killed by signal 9"):
            w.result()
        with pytest.raises(BackgroundError, match="closed"):
            w.submit(_prepared, 1)
    assert _no_children_left()


def test_a_worker_closed_while_busy_is_waited_for():
    w = Worker("w")
    w.submit(_value, 1)  # never read: close still reaps it
    w.close()
    w.close()
    assert _no_children_left()


def _two_idle_cpus(monkeypatch):
    """As if on an idle two-core machine (the tests' own load must not pick the path)."""
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(background, "others_running", lambda: (0.0, True))


def test_serial_when_asked_with_one_cpu_or_none_idle(monkeypatch):
    _two_idle_cpus(monkeypatch)
    assert background.available()
    monkeypatch.setenv(background.SERIAL_ENV, "1")
    assert not background.available()
    monkeypatch.setenv(background.SERIAL_ENV, "0")
    assert background.available()
    monkeypatch.setattr(background, "others_running", lambda: (1.0, True))  # one other process running now
    assert background.available()
    monkeypatch.setattr(background, "others_running", lambda: (2.0, True))  # two: both cores busy
    assert not background.available()
    monkeypatch.setattr(background, "others_running", lambda: (1.2, False))  # a load average: a core mostly idle
    assert background.available()
    monkeypatch.setattr(background, "others_running", lambda: (1.6, False))
    assert not background.available()
    monkeypatch.setattr(background, "others_running", lambda: (0.0, True))
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert not background.available()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.delattr(os, "fork")
    assert not background.available()


def test_the_running_count_is_this_machines():
    others, instant = background.others_running()
    assert others >= 0.0
    if os.path.exists("/proc/loadavg"):
        assert instant and others == int(others)  # a count: this process is running, and is not counted


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.flightdata
def test_track_writes_the_same_bytes_in_parallel_and_serially(tmp_path, monkeypatch, capsys):
    from thermaltrack.cli import main

    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    _two_idle_cpus(monkeypatch)  # parallel whatever the machine
    assert background.available()
    assert main(["track", str(igc), "--out", str(tmp_path / "par"), "--quiet"]) == 0
    par_text = capsys.readouterr().out.replace(str(tmp_path / "par"), "OUT")
    assert _no_children_left()
    monkeypatch.setenv(background.SERIAL_ENV, "1")
    assert main(["track", str(igc), "--out", str(tmp_path / "ser"), "--quiet"]) == 0
    assert capsys.readouterr().out.replace(str(tmp_path / "ser"), "OUT") == par_text
    par, ser = _files(tmp_path / "par"), _files(tmp_path / "ser")
    assert {"superlog.csv", "track_energy.png", "altitude_time.png", "altitude_distance.png",
            "track_summary.json", "flight_map.html"} <= set(par)
    assert sorted(par) == sorted(ser)
    for name in par:
        assert par[name] == ser[name], name


@pytest.mark.flightdata
def test_track_without_figures_writes_the_same_bytes_in_parallel_and_serially(tmp_path, monkeypatch, capsys):
    # without figures the superlog and the map page are written by two forked children
    # beside this process's other exports (cli/track.py, _write_outputs)
    from thermaltrack.cli import main

    igc = flight_file("xcsoar_0asljd01.igc")
    _two_idle_cpus(monkeypatch)
    forks = []
    real_fork = background._fork
    monkeypatch.setattr(background, "_fork", lambda: forks.append(1) or real_fork())
    assert main(["track", str(igc), "--out", str(tmp_path / "par"), "--quiet", "--no-figures"]) == 0
    par_text = capsys.readouterr().out.replace(str(tmp_path / "par"), "OUT")
    assert len(forks) == 2 and _no_children_left()
    monkeypatch.setenv(background.SERIAL_ENV, "1")
    assert main(["track", str(igc), "--out", str(tmp_path / "ser"), "--quiet", "--no-figures"]) == 0
    assert len(forks) == 2  # serially: no fork
    assert capsys.readouterr().out.replace(str(tmp_path / "ser"), "OUT") == par_text
    par, ser = _files(tmp_path / "par"), _files(tmp_path / "ser")
    assert {"superlog.csv", "flight_map.html", "map_assets/leaflet.js", "thermals.kml"} <= set(par)
    assert sorted(par) == sorted(ser)
    for name in par:
        assert par[name] == ser[name], name


@pytest.mark.flightdata
def test_a_map_page_error_in_its_child_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    from thermaltrack.report import flight_map, webmap

    def broken(*args, **kwargs):
        raise InputError("the map page cannot be written")

    monkeypatch.setattr(webmap, "write_map", broken)
    monkeypatch.setattr(flight_map, "write_map", broken)  # the child is forked after this
    _two_idle_cpus(monkeypatch)
    from thermaltrack.cli import main

    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    assert main(["track", str(igc), "--out", str(tmp_path), "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["thermaltrack track: error: the map page cannot be written"]
    assert _no_children_left()
    assert (tmp_path / "superlog.csv").stat().st_size > 0  # the other child finished its file
    assert not list(tmp_path.glob(".*.tmp"))  # no half-written file


@pytest.mark.flightdata
@pytest.mark.parametrize("where", ["_plot_altitude_time", "_plot_altitude_distance", "_plot_track_energy"])
def test_a_figure_error_in_a_child_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, where):
    # the worker draws the track's figure, a child of it each altitude figure: an error in
    # any comes back as the serial run's would, and no process is left
    from thermaltrack.cli import main
    from thermaltrack.report import track_figures

    def broken(*args, **kwargs):
        raise InputError(f"{where} cannot draw this")

    monkeypatch.setattr(track_figures, where, broken)  # the children are forked after this
    _two_idle_cpus(monkeypatch)
    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    assert main(["track", str(igc), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"thermaltrack track: error: {where} cannot draw this"]
    assert _no_children_left()
    assert not list(tmp_path.glob(".*.tmp"))  # no half-written file


@pytest.mark.flightdata
def test_several_flights_share_one_figure_worker_and_write_the_serial_bytes(tmp_path, monkeypatch, capsys):
    # a folder of flights: one worker draws every flight's figures, one job each, in order
    from thermaltrack.cli import main

    src = tmp_path / "in"
    src.mkdir()
    for k, name in enumerate(("aerofiles_skytraxx21-2023-04-15.igc", "igc_lib_olsztyn.igc")):
        (src / f"f{k}.igc").write_bytes(flight_file(name).read_bytes())
    _two_idle_cpus(monkeypatch)
    assert main(["track", str(src), "--out", str(tmp_path / "par"), "--quiet"]) == 0
    assert _no_children_left()
    monkeypatch.setenv(background.SERIAL_ENV, "1")
    assert main(["track", str(src), "--out", str(tmp_path / "ser"), "--quiet"]) == 0
    capsys.readouterr()
    par, ser = _files(tmp_path / "par"), _files(tmp_path / "ser")
    assert {"f0/track_energy.png", "f1/track_energy.png", "f1/altitude_distance.png"} <= set(par)
    assert sorted(par) == sorted(ser)
    for name in par:
        assert par[name] == ser[name], name


@pytest.mark.flightdata
def test_a_superlog_error_in_its_child_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    # the superlog is formatted by a forked child and this process (cli/track.py): its
    # error comes back as the serial run's would, and no superlog.csv (whole or part) is left
    from thermaltrack.cli import main
    from thermaltrack.flightlog import superlog

    def broken(table):
        raise InputError("the superlog cannot be formatted")

    monkeypatch.setattr(superlog, "format_superlog_rows", broken)  # the child is forked after this
    _two_idle_cpus(monkeypatch)
    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    assert main(["track", str(igc), "--out", str(tmp_path), "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["thermaltrack track: error: the superlog cannot be formatted"]
    assert _no_children_left()
    assert not (tmp_path / "superlog.csv").exists() and (tmp_path / "thermals.kml").stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp"))
