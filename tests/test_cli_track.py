"""``thermaltrack track``: outputs, table, superlog replay, exit codes."""
from __future__ import annotations

import csv

import pytest

from _flightdata import flight_file
from thermaltrack.cli import SUBCOMMANDS, main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def test_registered():
    assert "track" in SUBCOMMANDS


@pytest.mark.flightdata
def test_track_igc_writes_everything_and_replays_its_superlog(tmp_path, capsys):
    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    out = tmp_path / "out"
    assert main(["track", str(igc), "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    for name in ("thermals.csv", "thermals.geojson", "thermals.kml", "thermals.cup", "superlog.csv",
                 "track_energy.png", "altitude_time.png", "altitude_distance.png", "track_summary.json"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(out / "thermals.csv")))
    assert rows and "paraglider" in text and "circling climbs > 0.5 m/s matched" in text
    assert text.count("\n") >= len(rows) + 3          # the table: header + one line per thermal
    # replay the superlog the run wrote: its logged w_hat, the same thermals
    out2 = tmp_path / "replay"
    assert main(["track", str(out / "superlog.csv"), "--out", str(out2), "--quiet", "--no-figures"]) == 0
    replay = list(csv.DictReader(open(out2 / "thermals.csv")))
    assert "superlog replay" in capsys.readouterr().out
    assert len(replay) == len(rows)
    for a, b in zip(rows, replay):
        assert abs(float(a["lat"]) - float(b["lat"])) < 0.003 and a["start_utc"] == b["start_utc"]


@pytest.mark.flightdata
def test_polar_option_and_bad_polar(tmp_path, capsys):
    igc = flight_file("aerofiles_skytraxx21-2023-04-15.igc")
    assert main(["track", str(igc), "--polar", "paraglider-en-b", "--out", str(tmp_path), "--quiet", "--no-figures"]) == 0
    assert "paraglider EN B" in capsys.readouterr().out
    assert main(["track", str(igc), "--polar", "jumbo", "--out", str(tmp_path), "--quiet", "--no-figures"]) == 2
    assert "unknown polar" in capsys.readouterr().err


def test_missing_file_exit_2(tmp_path, capsys):
    assert main(["track", str(tmp_path / "nope.igc"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "nope.igc" in err and "Traceback" not in err


def test_polar_list_and_help_name_every_preset(capsys):
    from thermaltrack.sensing.polar_presets import polar_names

    assert main(["track", "--polar", "LIST"]) == 0
    out = capsys.readouterr().out
    for name in polar_names():
        assert name in out
    with pytest.raises(SystemExit):
        main(["track", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert all(name in helptext for name in polar_names())
    assert main(["track"]) == 2
    assert "FILE" in capsys.readouterr().err
