"""thermaltrack map: catalogue, exactly-once resume, inputs, outputs read back, hotspots against truth."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tarfile
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("h3")
pytest.importorskip("pyarrow")

import h3.api.numpy_int as h3n  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from thermaltrack.cli import main  # noqa: E402
from thermaltrack.maps.catalogue import Catalogue  # noqa: E402
from thermaltrack.maps.engine import MapConfig, run_map  # noqa: E402
from thermaltrack.maps.flights import THERMAL_COLUMNS  # noqa: E402
from thermaltrack.maps.h3cells import parent_cells, points_to_cells, track_cells  # noqa: E402
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive  # noqa: E402

SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    d = tmp_path_factory.mktemp("archive")
    truth = generate_archive(d, ArchiveConfig(n_flights=10, n_hotspots=6, area_radius_m=9000.0, min_spacing_m=5000.0,
                                              seed=5))
    return d, truth


def _outcomes(arch):
    from thermaltrack.maps.flights import process_many

    return process_many([(str(p), p.read_bytes()) for p in sorted(arch.glob("*.igc"))])


def _sorted(table, keys):
    return table.sort_by([(k, "ascending") for k in keys]).to_pylist()


def test_parent_cells_equal_h3():
    rng = np.random.default_rng(0)
    c = points_to_cells(rng.uniform(-85, 85, 500), rng.uniform(-180, 180, 500), 8)
    for r in (0, 4, 7, 8):
        assert np.array_equal(parent_cells(c, r), np.array([h3n.cell_to_parent(int(x), r) for x in c], np.uint64))


def test_track_cells_cover_the_track():
    # a straight 20 km track: every fix's cell (at 1 s, 30 m apart) is among the thinned pass cells
    lat = np.linspace(47.0, 47.18, 600)
    lon = np.linspace(11.0, 11.05, 600)
    cells = set(track_cells(lat, lon, 8))
    every = set(points_to_cells(lat, lon, 8).tolist())
    assert len(every - cells) <= 0.1 * len(every)   # a corner crossed between two thinned points at most


def test_list_column_gives_each_rows_cells_in_order():
    # the flights' cells read from Arrow's offsets: chunks, a slice, an empty value, no rows
    import pyarrow as pa

    from thermaltrack.maps.hotspots import _list_column

    t = pa.list_(pa.uint64())
    for col, lens, vals in ((pa.chunked_array([pa.array([[1, 2], [], [3]], t), pa.array([[4], None, [5, 6]], t)]),
                             [2, 0, 1, 1, 0, 2], [1, 2, 3, 4, 5, 6]),
                            (pa.chunked_array([pa.array([[1, 2], [7], [3, 9]], t).slice(1)]), [1, 2], [7, 3, 9]),
                            (pa.chunked_array([], t), [], [])):
        n, v = _list_column(col)
        assert n.tolist() == lens and v.tolist() == vals and v.dtype == np.uint64


def test_catalogue_reads_chosen_columns_as_the_whole_tables_select(archive, tmp_path):
    # the map's outputs read only the columns they use (the flights' tracks are most of the bytes)
    arch, _ = archive
    out = tmp_path / "out"
    run_map([arch], out, MapConfig(batch_size=3))
    cat = Catalogue.open(out / "catalogue")
    whole_t, whole_f = cat.thermals(), cat.flights()
    for cols in (["flight_id", "month", "climb_mps"], ["ground_lat_deg", "flight_id"]):
        part = cat.thermals(cols)
        assert part.schema.names == [c for c in whole_t.schema.names if c in cols]
        assert part.to_pylist() == whole_t.select(part.schema.names).to_pylist()
    part = cat.flights(["cells", "status", "flight_id"])
    assert part.to_pylist() == whole_f.select(["flight_id", "status", "cells"]).to_pylist()
    with pytest.raises(ValueError, match="no column trak_lat in the flights table"):
        cat.flights(["flight_id", "trak_lat"])
    # the run's outputs came from the parts it kept in memory: the same as from the files
    from thermaltrack.maps.engine import write_outputs

    again = tmp_path / "again"
    again.mkdir()
    write_outputs(cat, again, MapConfig())
    assert (again / "cells.json").read_text() == (out / "cells.json").read_text()
    assert (again / "failures.csv").read_text() == (out / "failures.csv").read_text()
    kept = Catalogue.open(tmp_path / "kept", keep={"thermals": ("flight_id", "climb_mps"), "flights": ("cells",)})
    kept.commit([o for o in _outcomes(arch)])
    files = Catalogue.open(tmp_path / "kept")
    assert kept.thermals(["climb_mps", "flight_id"]).to_pylist() == files.thermals(["climb_mps", "flight_id"]).to_pylist()
    assert kept.flights(["cells"]).to_pylist() == files.flights(["cells"]).to_pylist()
    assert kept.flights(["cells", "source"]).to_pylist() == files.flights(["cells", "source"]).to_pylist()
    # past its bound nothing is kept (a client's memory bounded on any archive); read from the files
    small = Catalogue.open(tmp_path / "small", keep={"thermals": ("flight_id", "climb_mps")})
    small.keep_max_bytes = 100
    small.commit(_outcomes(arch))
    assert small._kept == {} and small.keep == {}
    assert small.thermals(["climb_mps"]).to_pylist() == files.thermals(["climb_mps"]).to_pylist()


def test_catalogue_columns_privacy_and_ids(archive, tmp_path):
    arch, truth = archive
    out = tmp_path / "out"
    r = run_map([arch], out, MapConfig(min_thermals=2))
    assert r.n_processed == len(truth.flights) and r.n_failed == 0
    cat = Catalogue.open(out / "catalogue")
    th = cat.thermals()
    assert set(THERMAL_COLUMNS) <= set(th.schema.names) and th.num_rows > 10
    fl = cat.flights()
    ids = {hashlib.sha256((arch / f.path).read_bytes()).hexdigest()[:16] for f in truth.flights}
    assert set(fl["flight_id"].to_pylist()) == ids
    # no pilot name or registration anywhere in the catalogue's files
    blob = b"".join(p.read_bytes() for p in (out / "catalogue").rglob("*.parquet"))
    assert b"Pilot Number" not in blob and b"D-000" not in blob
    assert all(v is None for v in fl["pilot"].to_pylist())
    # partitioned by month, readable as a hive dataset
    import pyarrow.dataset as ds

    d = ds.dataset(out / "catalogue" / "thermals", partitioning="hive", format="parquet")
    assert d.count_rows() == th.num_rows
    assert all(p.parent.name.startswith("month=2024-05") for p in (out / "catalogue" / "thermals").rglob("*.parquet"))
    # with --keep-names they are stored
    out2 = tmp_path / "named"
    run_map([arch / truth.flights[0].path], out2, MapConfig(keep_names=True))
    row = Catalogue.open(out2 / "catalogue").flights().to_pylist()[0]
    assert row["pilot"] == "Pilot Number0" and row["registration"] == "D-0000"


def test_duplicates_renames_archives_and_failures(archive, tmp_path):
    arch, truth = archive
    src = tmp_path / "in"
    src.mkdir()
    f0, f1 = (arch / truth.flights[k].path for k in (0, 1))
    shutil.copy(f0, src / "renamed.igc")
    with zipfile.ZipFile(src / "a.zip", "w") as z:
        z.write(f0, "x/one.igc")
        z.write(f1, "x/two.igc")
    with tarfile.open(src / "b.tar.gz", "w:gz") as t:
        t.add(f1, "two_again.igc")
    (src / "garbage.igc").write_bytes(b"\x00\x01binary" * 100)
    lines = f1.read_text().splitlines()
    (src / "cut.igc").write_text("\n".join(lines[:9]) + "\n")   # header and 3 fixes only
    out = tmp_path / "out"
    r = run_map([f0, str(src / "*.igc"), src], out, MapConfig())
    assert r.n_processed == 4                  # f0, f1, garbage, cut: once each
    assert r.n_failed == 2 and r.n_duplicates == r.n_inputs - 4
    fails = Catalogue.open(out / "catalogue").failures()
    msgs = sorted(f["error"] for f in fails)
    assert any("garbage.igc" in m and "not a flight log" in m for m in msgs)
    assert any("cut.igc" in m and "usable fixes" in m for m in msgs)
    assert (out / "failures.csv").read_text().count("\n") == 3
    # a second run with the same inputs does nothing new
    r2 = run_map([src], out, MapConfig())
    assert r2.n_processed == 0 and r2.n_already_done == r2.n_inputs == 6


_KILLER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {src!r})
    from thermaltrack.maps.engine import MapConfig, run_map
    def on_batch(k, client):
        if k == 2:
            os.kill(os.getpid(), signal.SIGKILL)   # mid-run, between two batches' work
    run_map([{arch!r}], {out!r}, MapConfig(batch_size=2), on_batch=on_batch)
""")


def test_killed_run_resumes_to_the_same_catalogue(archive, tmp_path):
    arch, truth = archive
    ref = tmp_path / "ref"
    run_map([arch], ref, MapConfig(batch_size=3))
    out = tmp_path / "out"
    code = _KILLER.format(src=str(SRC), arch=str(arch), out=str(out))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert p.returncode == -9, p.stderr
    cat = Catalogue.open(out / "catalogue")
    assert cat.batches == 2 and len(cat.done) == 4
    # what a kill in the middle of a commit leaves: an orphan part and half a manifest line
    orphan = out / "catalogue" / "thermals" / "month=2024-05" / "part-deadbeef.parquet"
    shutil.copy(next((ref / "catalogue" / "thermals").rglob("*.parquet")), orphan)
    with open(out / "catalogue" / "manifest.jsonl", "ab") as fh:
        fh.write(b'{"batch": "cut", "flights": ["aa')
    r = run_map([arch], out, MapConfig(batch_size=3))
    assert not orphan.exists()
    assert r.n_already_done == 4 and r.n_processed == len(truth.flights) - 4
    a, b = Catalogue.open(ref / "catalogue"), Catalogue.open(out / "catalogue")
    assert _sorted(a.thermals(), ["flight_id", "thermal"]) == _sorted(b.thermals(), ["flight_id", "thermal"])
    assert _sorted(a.flights(), ["flight_id"]) == _sorted(b.flights(), ["flight_id"])
    assert json.loads((ref / "cells.json").read_text()) == json.loads((out / "cells.json").read_text())


def test_outputs_read_back(archive, tmp_path):
    arch, _ = archive
    out = tmp_path / "out"
    run_map([arch], out, MapConfig(min_thermals=2, sigma=0.0))
    cells = json.loads((out / "cells.json").read_text())
    assert cells and any(c["hotspot"] for c in cells)
    gj = json.loads((out / "cells.geojson").read_text())
    assert len(gj["features"]) == len(cells)
    for f in gj["features"]:
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and len(ring) >= 7
        lat, lon = h3n.cell_to_latlng(f["properties"]["cell"])
        assert abs(np.mean([p[0] for p in ring[:-1]]) - lon) < 0.05 and abs(np.mean([p[1] for p in ring[:-1]]) - lat) < 0.05
    # GeoParquet: the geo metadata and WKB polygons equal to the GeoJSON rings
    t = pq.read_table(out / "cells.parquet")
    geo = json.loads(t.schema.metadata[b"geo"])
    assert geo["primary_column"] == "geometry" and geo["columns"]["geometry"]["encoding"] == "WKB"
    import struct

    wkb = t["geometry"][0].as_py()
    order, gtype, nrings, npts = struct.unpack_from("<BIII", wkb)
    assert (order, gtype, nrings) == (1, 3, 1)
    pts = [struct.unpack_from("<dd", wkb, 13 + 16 * k) for k in range(npts)]
    feat = next(f for f in gj["features"] if f["properties"]["h3"] == t["h3"][0].as_py())
    np.testing.assert_allclose(pts, feat["geometry"]["coordinates"][0])
    # KML parses, one placemark per cell
    root = ET.parse(out / "cells.kml").getroot()
    assert len(root.findall(".//{http://www.opengis.net/kml/2.2}Placemark")) == len(cells)
    # CUP read back by aerofiles: the hotspots' centres to the format's 0.001 arc-minute
    from aerofiles.seeyou import Reader

    with open(out / "hotspots.cup") as fh:
        wps = Reader().read(fh)["waypoints"]
    hot = [c for c in cells if c["hotspot"]]
    assert len(wps) == min(len(hot), 50)
    for w, c in zip(wps, hot):
        assert abs(w["latitude"] - c["lat_deg"]) < 2e-5 and abs(w["longitude"] - c["lon_deg"]) < 2e-5
    # the page and its assets, no network reference
    page = (out / "map.html").read_text()
    assert "https://" not in page.split('<script id="tt-data"')[0]
    assert (out / "map_assets" / "leaflet.js").stat().st_size > 100_000
    assert (out / "map_assets" / "LICENSE.leaflet").exists()


def test_cli_map_and_its_errors(archive, tmp_path, capsys):
    arch, truth = archive
    out = tmp_path / "cli"
    assert main(["map", str(arch / truth.flights[0].path), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    assert (out / "map.html").exists() and json.loads((out / "summary.json").read_text())["n_processed"] == 1
    assert main(["map", str(tmp_path / "missing"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "missing: no such file or folder" in err and "Traceback" not in err
    assert main(["map", str(arch), "--out", str(out), "--resolution", "12"]) == 2


def test_automatic_batch_size_aims_at_8_tasks_per_worker_within_8_to_128(archive, tmp_path):
    from thermaltrack.maps.engine import BATCHES_PER_WORKER, BYTES_BATCH_MAX, auto_batch_size

    assert BATCHES_PER_WORKER == 8
    assert auto_batch_size(300, 2) == 19 and auto_batch_size(2000, 2) == 125 and auto_batch_size(2000, 1) == 128
    assert auto_batch_size(10, 2) == 8 and auto_batch_size(10**6, 4) == 128 and auto_batch_size(0, 0) == 8
    # the bytes through the scheduler (a cluster elsewhere): at most 64 flights a task
    assert BYTES_BATCH_MAX == 64 and auto_batch_size(2000, 1, BYTES_BATCH_MAX) == 64
    arch, truth = archive
    r = run_map([arch], tmp_path / "out", MapConfig())
    assert r.batch_size == 8 and json.loads((tmp_path / "out" / "summary.json").read_text())["batch_size"] == 8
    assert 0 < r.first_commit_s <= r.last_commit_s < r.elapsed_s and r.outputs_s > 0
    assert main(["map", str(arch), "--out", str(tmp_path / "cli"), "--batch-size", "-1", "--quiet"]) == 2
    # the last batches shrink (at most the inputs left over 2 batches a worker, at least 8)
    from thermaltrack.maps.engine import tail_batch_size

    assert [tail_batch_size(63, left, 2) for left in (2000, 504, 400, 100, 60, 3)] == [63, 63, 63, 25, 15, 8]
    # ... but not for one worker, which waits for no other
    assert [tail_batch_size(125, left, 1) for left in (2000, 200, 60, 3)] == [125, 125, 125, 125]


def test_demo_maps_section(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--sections", "maps"]) == 0
    md = (tmp_path / "index.md").read_text()
    assert "maps/map/map.html" in md and (tmp_path / "maps" / "map" / "map.html").is_file()
    found = next(line for line in md.splitlines() if "synthetic hotspots found" in line)
    n, of = (int(x) for x in found.split("|")[2].strip().split(" of "))
    assert of == 5 and n >= 4     # 24 flights over 5 hotspots: at least 4 found (cell or neighbour)


@pytest.mark.flightdata
def test_catalogue_carries_the_trusted_centres_status(tmp_path):
    """napret's first thermal: its centre is "bounded by the circles" (docs/flights.md; the same
    status `thermaltrack track`'s exports write, test_trusted_thermals.py); the map's thermal row
    says so too, through the Parquet catalogue, and the filter's records have no such status."""
    from _flightdata import flight_file

    from thermaltrack.flightlog.load import load_flight
    from thermaltrack.flightlog.pipeline import analyse_flight

    src = flight_file("igc_lib_napret.igc")
    want = [th.centre_status for th in analyse_flight(load_flight(src)).offline.thermals]
    assert want[0] == "bounded by the circles" and set(want[1:]) == {"fitted"}
    run_map([src], tmp_path / "trusted", MapConfig(min_thermals=1))
    rows = _sorted(Catalogue.open(tmp_path / "trusted" / "catalogue").thermals(), ["thermal"])
    assert [r["centre_status"] for r in rows] == want
    run_map([src], tmp_path / "filter", MapConfig(min_thermals=1, trusted=False))
    rows = Catalogue.open(tmp_path / "filter" / "catalogue").thermals().to_pylist()
    assert rows and {r["centre_status"] for r in rows} == {None}
