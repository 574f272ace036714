"""Superlog (Appendix A.1 16-column log): writer, flushing, round trip, bad files."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thermaltrack.errors import InputError
from thermaltrack.flightlog.superlog import (
    SUPERLOG_COLUMNS,
    SuperlogRow,
    SuperlogWriter,
    looks_like_superlog,
    read_superlog,
    write_superlog,
)


def _row(k: int) -> SuperlogRow:
    P = np.diag([0.5, 40.0, 900.0 + k, 1000.0 + k])
    return SuperlogRow.from_filter(
        time_s=1.3e9 + 0.05 * k, soaring_latch=k % 2, thermal_lat_deg=35.0 + 1e-6 * k,
        thermal_lon_deg=-120.0, state=[2.5 + 0.01 * k, 120.0, 10.0, 20.0], covariance=P,
        w_hat_mps=math.sin(k) if k != 3 else float("nan"), alt_m=800.0 + k, airspeed_mps=15.0,
        lat_deg=35.001, lon_deg=-120.002,
    )


def test_column_order_is_appendix_a1():
    assert len(SUPERLOG_COLUMNS) == 16
    assert SUPERLOG_COLUMNS[0] == "time_s" and SUPERLOG_COLUMNS[1] == "soaring_latch"
    assert SUPERLOG_COLUMNS[6] == "w_hat_mps" and SUPERLOG_COLUMNS[11] == "cov_trace"
    assert SUPERLOG_COLUMNS[14:] == ("lat_deg", "lon_deg")


def test_from_filter_maps_covariance_like_the_thesis():
    r = _row(0)
    # ukf_cov(4) (north) is column 8, ukf_cov(3) (east) column 9, trace = sum of the diagonal
    assert r.cov_north_m2 == 1000.0 and r.cov_east_m2 == 900.0
    assert r.cov_strength_m2ps2 == 0.5 and r.cov_radius_m2 == 40.0
    assert r.cov_trace == pytest.approx(0.5 + 40 + 900 + 1000)


def test_round_trip_is_exact(tmp_path):
    rows = [_row(k) for k in range(50)]
    path = tmp_path / "superlog.csv"
    with SuperlogWriter(path) as log:
        for r in rows:
            log.write(r)
    back = read_superlog(path)
    assert len(back) == 50 and back.time_is_epoch
    for k in (0, 7, 49):
        assert back.row(k) == rows[k]
    assert math.isnan(back.w_hat_mps[3])


def test_writer_flushes_within_interval_even_when_the_stream_pauses(tmp_path):
    now = [0.0]
    path = tmp_path / "live.csv"
    w = SuperlogWriter(path, flush_interval_s=1.0, clock=lambda: now[0])
    w.write(_row(0))                      # inside the interval: buffered, timer armed
    now[0] = 1.5
    w.write(_row(1))                      # interval passed: this write flushes
    assert path.read_text().count("\n") == 3
    w.close()
    # a lone row reaches the file without further writes: the one-shot timer flushes it
    # (wait on the timer's own thread, not on the wall clock)
    path2 = tmp_path / "pause.csv"
    w2 = SuperlogWriter(path2, flush_interval_s=0.2)
    w2.write(_row(0))
    assert path2.read_text().count("\n") == 1  # still buffered
    timer = w2._timer
    assert timer is not None
    timer.join(timeout=30.0)
    assert path2.read_text().count("\n") == 2
    w2.close()


def test_write_superlog_atomic_and_headerless_read(tmp_path):
    path = write_superlog(tmp_path / "s.csv", [_row(k) for k in range(5)])
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    body = "\n".join(path.read_text().splitlines()[1:]) + "\n"
    (tmp_path / "nohead.csv").write_text(body)
    assert looks_like_superlog(body.encode()) and looks_like_superlog(path.read_bytes())
    assert len(read_superlog(tmp_path / "nohead.csv")) == 5


@pytest.mark.parametrize("mutate, where", [
    (lambda lines: lines[:3] + [lines[3][: len(lines[3]) // 2]], "line 4"),          # truncated row
    (lambda lines: lines[:2] + [lines[2].replace("0.5", "x0.5", 1)] + lines[3:], "line 3"),
    (lambda lines: [lines[0], lines[2], lines[1]] + lines[3:], "line 3"),              # time backwards
    (lambda lines: ["time,foo"] + lines[1:], "line 1"),
])
def test_bad_superlog_names_file_and_line(tmp_path, mutate, where):
    good = write_superlog(tmp_path / "good.csv", [_row(k) for k in range(6)])
    lines = good.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(mutate(lines)) + "\n")
    with pytest.raises(InputError) as ei:
        read_superlog(bad)
    assert str(bad) in str(ei.value) and where in str(ei.value)


def test_wrong_row_length_refused(tmp_path):
    with SuperlogWriter(tmp_path / "x.csv") as w, pytest.raises(InputError):
        w.write([1.0] * 15)


def test_the_table_text_is_the_writers_and_its_blocks_make_it(tmp_path):
    # format_superlog_table (a whole run at once) writes what SuperlogWriter writes row by
    # row, special values included; the lines of consecutive blocks put together are the
    # table's (thermaltrack track formats two blocks in two processes)
    from thermaltrack.flightlog.superlog import SUPERLOG_ALL_COLUMNS, format_superlog_rows, format_superlog_table

    rng = np.random.default_rng(7)
    table = rng.normal(size=(40, len(SUPERLOG_ALL_COLUMNS))) * 10.0 ** rng.integers(-8, 18, size=(40, 1))
    table[3, 6], table[5, 2], table[6, 4], table[8, 0], table[9, 9] = np.nan, np.inf, -np.inf, -0.0, 1e16
    table[10, :] = [1e-5, 0.0001, 123456789012345678.0, 2.0, 0.1, 1 / 3] * 3
    path = tmp_path / "rowwise.csv"
    with SuperlogWriter(path) as log:
        for row in table.tolist():
            log.write(row)
    text = format_superlog_table(table)
    assert text == path.read_text()
    head = ",".join(SUPERLOG_ALL_COLUMNS) + "\n"
    for k in (0, 1, 17, 39, 40):
        assert head + format_superlog_rows(table[:k]) + format_superlog_rows(table[k:]) == text
    assert format_superlog_table(table[:0]) == head
    assert format_superlog_table(table[:, :16]).splitlines()[1].endswith(",nan,nan")
