"""The vectorised IGC reader gives read_igc's (aerofiles') Flight, field for field, and its errors."""
from __future__ import annotations

import numpy as np
import pytest

from _flightdata import IGC_FLIGHTS, flight_file
from thermaltrack.errors import InputError
from thermaltrack.flightlog.igc import read_igc
from thermaltrack.flightlog.igc_fast import read_igc_fast
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive


def _same(a, b) -> None:
    ta, tb = a.telemetry, b.telemetry
    # every position and the velocity from the track (the compiled reader's velocity pass, bit for bit)
    for name in ("time_s", "lat_deg", "lon_deg", "alt_m", "east_m", "north_m", "up_m", "vel_ned_mps"):
        np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name), err_msg=name)
    for name in ("airspeed_mps", "wind_east_mps", "wind_north_mps"):
        x, y = getattr(ta, name), getattr(tb, name)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    for name in ("pressure_alt_m", "engine_on"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert a.start_utc == b.start_utc and a.skipped == b.skipped and a.notes == b.notes and a.meta == b.meta
    assert (a.logged_wind is None) == (b.logged_wind is None)
    if a.logged_wind is not None:
        np.testing.assert_array_equal(a.logged_wind.east_mps, b.logged_wind.east_mps)
        np.testing.assert_array_equal(a.logged_wind.time_s, b.logged_wind.time_s)


def _outcome(reader, path):
    try:
        return reader(path)
    except InputError as exc:
        return str(exc)


def _compare(path) -> None:
    """read_igc against read_igc_fast with each column decoder (numpy, and the compiled one
    thermaltrack map uses)."""
    ref = _outcome(read_igc, path)
    for decoder in ("numpy", "compiled"):
        fast = _outcome(lambda p: read_igc_fast(p, decoder=decoder), path)
        if isinstance(ref, str) or isinstance(fast, str):
            assert ref == fast, decoder
        else:
            _same(ref, fast)


@pytest.mark.flightdata
@pytest.mark.parametrize("name", sorted(IGC_FLIGHTS))
def test_real_flights_same_fixes(name):
    _compare(flight_file(name))


def test_synthetic_archive_same_fixes(tmp_path):
    truth = generate_archive(tmp_path, ArchiveConfig(n_flights=8, seed=3))
    for f in truth.flights:
        _compare(tmp_path / f.path)


def _mutations(lines: list[str], rng: np.random.Generator) -> list[str]:
    """One random corruption of the kind loggers and transfers make."""
    out = list(lines)
    b = [i for i, ln in enumerate(out) if ln.startswith("B")]
    i = int(rng.choice(b))
    kind = int(rng.integers(9))
    ln = out[i]
    if kind == 0:   # a flipped byte anywhere in the record
        k = int(rng.integers(1, len(ln)))
        out[i] = ln[:k] + chr(int(rng.integers(32, 256))) + ln[k + 1:]
    elif kind == 1:  # truncated record
        out[i] = ln[:int(rng.integers(1, len(ln)))]
    elif kind == 2:  # repeated fixes and one from the past
        out.insert(i, ln)
        out.insert(int(rng.choice(b)), out[int(rng.choice(b))])
    elif kind == 3:  # a run of V fixes
        for j in b[b.index(i):b.index(i) + 20]:
            out[j] = out[j][:24] + "V" + out[j][25:]
    elif kind == 4:  # negative (signed) altitudes, as low-lying fields give
        out[i] = ln[:25] + "-0012" + ln[30:]
    elif kind == 5:  # a position jump (corrupted latitude digits)
        out[i] = ln[:7] + "4" + ln[8:]
    elif kind == 6:  # tab or blanks inside / after the record
        out[i] = ln + rng.choice(["\t", "   ", " x"])
    elif kind == 7:  # an out-of-range minute and a bad hemisphere letter
        out[i] = ln[:3] + "7" + ln[4:14] + rng.choice(["X", "S"]) + ln[15:]
    else:            # time going back past midnight by many hours
        out[i] = "B01" + ln[3:]
    return out


@pytest.mark.parametrize("seed", range(40))
def test_corrupted_files_same_fixes_or_same_error(tmp_path, seed):
    rng = np.random.default_rng(seed)
    src = tmp_path / "src"
    truth = generate_archive(src, ArchiveConfig(n_flights=1, seed=seed, hotspots_per_flight=(1, 2)))
    lines = (src / truth.flights[0].path).read_text(encoding="latin-1").splitlines()
    for _ in range(int(rng.integers(1, 6))):
        lines = _mutations(lines, rng)
    p = tmp_path / "bad.igc"
    p.write_bytes(("\r\n".join(lines) + "\r\n").encode("latin-1"))
    _compare(p)


def test_extensions_and_k_records_match(tmp_path):
    # TAS in 5 bytes (LX), ENL in 3; a J/K wind; one record short of its extensions
    head = ["AXXX001 TEST", "HFDTE311223", "I023640TAS4143ENL", "J020810WDI1113WVE"]
    rows = []
    for k in range(60):
        t = 12 * 3600 + 4 * k
        mins = 12.584 + 0.05 * k
        rows.append(f"B{t // 3600:02d}{(t // 60) % 60:02d}{t % 60:02d}46{int(mins):02d}{round((mins % 1) * 1000):03d}N"
                    f"01249706EA{988 + k:05d}{1046 + k:05d}09345{(k * 17) % 1000:03d}")
    rows[7] = rows[7][:38]
    rows.insert(20, "K120130270036")
    p = tmp_path / "ext.igc"
    p.write_text("\n".join(head + rows) + "\n")
    _compare(p)
    fl = read_igc_fast(p)
    assert fl.engine_on is not None and fl.engine_on.sum() > 0
    assert np.nanmedian(fl.telemetry.airspeed_mps) == pytest.approx(93.45 / 3.6)


def test_errors_name_the_file_and_line(tmp_path):
    p = tmp_path / "few.igc"
    p.write_text("AXXX001\nHFDTE010101\n" + "".join(f"B1200{k:02d}4612584N01249706EA0098801046\n" for k in range(5)))
    with pytest.raises(InputError, match=r"few\.igc.*only 5 usable fixes"):
        read_igc_fast(p)
    p.write_text("AXXX001\nHFDTE010101\n" + "".join(f"B1200{k:02d}4612584N01249706EA{988 + k:05d}{1046 + k:05d}\n"
                                                    for k in range(12))
                 + "B12x\n" * 3)
    fl = read_igc_fast(p)
    assert fl.skipped == {"malformed B record": 3} and any("first at line 15" in n for n in fl.notes)


def _b(t: int, lat_min: float, lon_deg: int, lon_min: float, ew: str = "E", alt: int = 1000) -> str:
    return (f"B{(t // 3600) % 24:02d}{(t // 60) % 60:02d}{t % 60:02d}46{int(lat_min):02d}{round((lat_min % 1) * 1000):03d}N"
            f"{lon_deg:03d}{int(lon_min):02d}{round((lon_min % 1) * 1000):03d}{ew}A{alt:05d}{alt + 50:05d}")


def test_k_records_after_midnight_are_dated_on_the_fixes_day(tmp_path):
    # read_igc dates a K record by the B records' day at its place in the file: a K record
    # written after the midnight rollover belongs to the next UTC day
    head = ["AXXX001 TEST", "HFDTE311223", "J020810WDI1113WVE"]
    rows = []
    for k in range(80):
        t = 23 * 3600 + 59 * 60 + 4 * k - 120   # 23:57:00 .. 00:02:16
        rows.append(_b(t, 12.584 + 0.01 * k, 12, 49.706, alt=1000 + k))
        if k in (10, 60):
            rows.append(f"K{(t // 3600) % 24:02d}{(t // 60) % 60:02d}{t % 60:02d}270036")
    p = tmp_path / "midnight.igc"
    p.write_text("\n".join(head + rows) + "\n")
    _compare(p)
    fl = read_igc_fast(p)
    # the two K records are 200 s apart on the fixes' clock, not a day minus 200 s
    assert np.diff(fl.logged_wind.time_s) == pytest.approx([200.0])


def test_antimeridian_is_not_a_position_jump(tmp_path):
    head = ["AXXX001 TEST", "HFDTE010120"]
    rows = [_b(12 * 3600 + 2 * k, 12.0, 179, 59.95, "E", 1000 + k) for k in range(15)]
    rows += [_b(12 * 3600 + 30 + 2 * k, 12.0, 179, 59.95, "W", 1015 + k) for k in range(15)]
    p = tmp_path / "dateline.igc"
    p.write_text("\n".join(head + rows) + "\n")
    _compare(p)
    fl = read_igc_fast(p)
    assert len(fl.telemetry) == 30 and "position jump" not in fl.skipped


@pytest.mark.parametrize("date, ok", [("HFDTE150394", False), ("HFDTEDATE:150395,01", True), ("HFDTE320101", False),
                                      ("HFDTE000000", False)])
def test_dates_as_read_igc(tmp_path, date, ok):
    # read_igc's own HFDTE rules: two-digit years 1995-2094 (94 is in the future), the
    # DATE: form, impossible days, 000000 = no date
    rows = [_b(12 * 3600 + 2 * k, 12.0 + 0.01 * k, 12, 49.706, alt=1000 + k) for k in range(15)]
    p = tmp_path / "date.igc"
    p.write_text("\n".join(["AXXX001 TEST", date] + rows) + "\n")
    _compare(p)
    if ok:
        assert read_igc_fast(p).start_utc.year == 1995


def test_the_column_decoder_is_used(tmp_path, monkeypatch):
    # a clean file never goes through aerofiles' per-line decoder (the point of the reader)
    from aerofiles.igc.reader import LowLevelReader

    truth = generate_archive(tmp_path, ArchiveConfig(n_flights=1, seed=5))
    calls = []
    orig = LowLevelReader.decode_B_record
    monkeypatch.setattr(LowLevelReader, "decode_B_record", staticmethod(lambda line: calls.append(1) or orig(line)))
    for decoder in ("numpy", "compiled"):
        fl = read_igc_fast(tmp_path / truth.flights[0].path, decoder=decoder)
        assert len(fl.telemetry) > 100 and calls == []
    with pytest.raises(ValueError, match="decoder must be"):
        read_igc_fast(tmp_path / truth.flights[0].path, decoder="fortran")


def test_fixes_at_the_jump_limit_decided_as_read_igc(tmp_path):
    # the compiled acceptance skips the cosine when a fix is far within reach (a bound): fixes
    # moving diagonally at 140..160 m/s (the limit is 150 m/s over the interval) are kept or
    # skipped as position jumps exactly as read_igc decides
    head = ["AXXX001 TEST", "HFDTE010120"]
    rows, lat_min, lon_min, t = [], 12.0, 49.0, 12 * 3600
    for k in range(60):
        speed = 140.0 + 20.0 * (k % 21) / 20.0 if k % 2 else 20.0
        step_min = speed * 2.0 / 1852.0 / np.sqrt(2.0)   # metres over 2 s, half north, half east (scaled)
        lat_min += step_min
        lon_min += step_min / np.cos(np.radians(46.2))
        t += 2
        rows.append(_b(t, lat_min, 12, lon_min, alt=1000 + k))
    p = tmp_path / "limit.igc"
    p.write_text("\n".join(head + rows) + "\n")
    _compare(p)
    fl = read_igc_fast(p, decoder="compiled")
    assert 0 < fl.skipped.get("position jump", 0) < 30 and len(fl.telemetry) > 30


@pytest.mark.parametrize("sep, tail", [("\n", True), ("\r\n", True), ("\r", True), ("\n", False), ("\r\n", False),
                                       ("mixed", True)])
def test_line_separators_and_a_last_line_without_one(tmp_path, sep, tail):
    # the compiled scan's line bounds (igc_fast_kernel.line_bounds) against read_igc's lines
    truth = generate_archive(tmp_path / "src", ArchiveConfig(n_flights=1, seed=2))
    lines = (tmp_path / "src" / truth.flights[0].path).read_text(encoding="latin-1").splitlines()
    if sep == "mixed":
        text = "".join(ln + ("\r\n" if k % 3 == 0 else "\n") for k, ln in enumerate(lines))
    else:
        text = sep.join(lines) + (sep if tail else "")
    p = tmp_path / "sep.igc"
    p.write_bytes(text.encode("latin-1"))
    _compare(p)


def test_compiled_byte_scan_counts_as_byte_by_byte():
    # the compiled scan takes 8 bytes at a time where a word is printable text; its counts and
    # newline positions are the byte-by-byte rule's on any bytes, at any alignment
    from thermaltrack.estimation.kernel_aot import compiled
    from thermaltrack.flightlog import igc_fast_kernel
    from thermaltrack.flightlog.igc_fast import _BYTE_CLASS

    kern = compiled("thermaltrack.flightlog.igc_fast_kernel")
    if not kern.NUMBA_AVAILABLE:
        pytest.skip("numba is not installed (the 'fast' extra)")
    rng = np.random.default_rng(7)
    alphabet = np.frombuffer(b"B0123456789NSEW-AV \r\n\t~\x7f\x80\xff\x85\x0b\x0c\x1c\x1d\x1e\x1f\x00", np.uint8)
    line = np.frombuffer(b"B1101355206343N00006198WA0058700558\r\n", np.uint8)
    cases = [np.tile(line, 40), np.zeros(0, np.uint8)]
    for k in range(400):
        n = int(rng.integers(0, 120))
        cases.append(rng.integers(0, 256, n).astype(np.uint8) if k % 2 else rng.choice(alphabet, n))
        noisy = np.tile(line, 3).copy()
        noisy[rng.integers(0, noisy.size, 2)] = rng.choice(alphabet, 2)
        cases.append(noisy)
    for data in cases:
        for off in range(min(9, data.size + 1)):
            d = np.ascontiguousarray(data[off:])
            got = kern.scan_bytes(d, _BYTE_CLASS)
            ref = igc_fast_kernel.scan_bytes_reference(d, _BYTE_CLASS)
            assert got[:4] == ref[:4]
            np.testing.assert_array_equal(got[4], ref[4])
