"""Bad input: one clear line naming the file and the record, exit code 2, or a counted skip."""
from __future__ import annotations

import numpy as np
import pytest

from _flightdata import BIN, flight_file
from thermaltrack.cli import main
from thermaltrack.errors import InputError
from thermaltrack.flightlog.igc import read_igc
from thermaltrack.flightlog.load import load_flight

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
IGC = "igc_lib_napret.igc"


def _cli_error(path, capsys) -> str:
    rc = main(["track", str(path), "--out", str(path.parent / "out"), "--quiet", "--no-figures"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert str(path) in err
    return err


@pytest.mark.flightdata
def test_truncated_igc_mid_record_is_a_counted_skip(tmp_path):
    raw = flight_file(IGC).read_bytes()
    cut = raw[: len(raw) // 2]
    cut = cut[: cut.rindex(b"\n") + 20]            # stop 20 bytes into a B record
    p = tmp_path / "cut.igc"
    p.write_bytes(cut)
    fl = read_igc(p)
    assert fl.skipped == {"malformed B record": 1}
    assert any("malformed B record" in n and "line" in n for n in fl.notes)


@pytest.mark.flightdata
def test_flipped_bytes_never_give_a_silent_wrong_fix(tmp_path):
    lines = flight_file(IGC).read_text().splitlines()
    b_idx = [k for k, ln in enumerate(lines) if ln.startswith("B")]
    k = b_idx[1000]
    ln = lines[k]
    lines[k] = ln[:8] + ("9" if ln[8] != "9" else "1") + ln[9:]   # latitude degrees digit: a 100 km jump
    k2 = b_idx[2000]
    lines[k2] = lines[k2][:10] + "X" + lines[k2][11:]             # not a digit at all
    k3 = b_idx[3000]
    lines[k3] = lines[k3][:12] + "\x00" + lines[k3][13:]          # a NUL byte inside a record
    p = tmp_path / "flip.igc"
    p.write_text("\n".join(lines) + "\n")
    fl = read_igc(p)
    assert fl.skipped == {"position jump": 1, "malformed B record": 2}
    assert np.max(np.abs(np.diff(fl.telemetry.lat_deg))) < 0.01


@pytest.mark.flightdata
def test_igc_without_date_header(tmp_path, capsys):
    text = "\n".join(ln for ln in flight_file(IGC).read_text().splitlines() if not ln.startswith("HFDTE"))
    p = tmp_path / "nodate.igc"
    p.write_text(text + "\n")
    with pytest.raises(InputError, match="HFDTE"):
        read_igc(p)
    assert "HFDTE" in _cli_error(p, capsys)
    fl = read_igc(p, require_date=False)          # the documented fallback
    assert fl.start_utc is None and any("HFDTE" in n for n in fl.notes)


@pytest.mark.parametrize("payload, what", [
    (bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)), "not a flight log"),
    (b"", "empty file"),
    (b"just some notes\nnot a log at all\n", "not a flight log"),
    (b"\x89PNG\r\n\x1a\n" + bytes(200), "not a flight log"),
])
def test_not_a_log(tmp_path, capsys, payload, what):
    p = tmp_path / "thing.igc"
    p.write_bytes(payload)
    with pytest.raises(InputError, match=what):
        load_flight(p)
    _cli_error(p, capsys)


def test_igc_header_only_or_too_few_fixes(tmp_path, capsys):
    p = tmp_path / "hdr.igc"
    p.write_text("AXXX001\nHFDTE010101\nB123\n")
    assert "not a flight log" in _cli_error(p, capsys)
    rows = [f"B1200{k:02d}4612584N01249706EA0098801046" for k in range(5)]
    p2 = tmp_path / "few.igc"
    p2.write_text("AXXX001\nHFDTE010101\n" + "\n".join(rows) + "\n")
    assert "only 5 usable fixes" in _cli_error(p2, capsys)


@pytest.mark.flightdata
def test_bin_truncated_and_byte_flipped(tmp_path, capsys):
    raw = flight_file(BIN).read_bytes()
    p = tmp_path / "cut.bin"
    p.write_bytes(raw[:3000])                     # FMT and PARM only: no position
    with pytest.raises(InputError, match="position"):
        load_flight(p)
    _cli_error(p, capsys)
    rng = np.random.default_rng(7)
    flipped = bytearray(raw)
    for k in rng.integers(20000, len(raw), 300):
        flipped[k] ^= 0xFF
    p2 = tmp_path / "flip.bin"
    p2.write_bytes(bytes(flipped))
    try:
        fl = load_flight(p2)
    except InputError as exc:
        assert str(p2) in str(exc)
    else:  # pymavlink resyncs past bad blocks: whatever survives must be in range (validated Telemetry)
        assert len(fl.telemetry) >= 2


@pytest.mark.flightdata
def test_bin_without_airspeed_is_a_clear_error_at_the_cli(tmp_path, capsys):
    p = tmp_path / "ground.bin"
    p.write_bytes(flight_file(BIN).read_bytes())
    fl = load_flight(p)
    assert fl.telemetry.airspeed_mps is None
    assert any("no airspeed" in n for n in fl.notes)         # documented fallback: no-airspeed path
    err = _cli_error(p, capsys)                              # 1 s on the ground: nothing to track
    assert "nothing to track" in err


@pytest.mark.parametrize("reader", ["read_igc", "read_mavlink", "read_superlog", "sniff_kind", "load_flight"])
def test_every_reader_names_a_missing_file_or_a_directory(tmp_path, reader):
    import thermaltrack.flightlog as fl
    from thermaltrack.errors import InputError

    fn = getattr(fl, reader)
    for target, why in ((tmp_path / "nope.igc", "cannot read"), (tmp_path, "is a directory")):
        with pytest.raises(InputError, match=why) as info:
            fn(target)
        assert str(target) in str(info.value)
