"""The thermal catalogue: partitioned Parquet datasets (pyarrow), a manifest, exactly once.

Layout under ``DIR/catalogue/``::

    thermals/month=YYYY-MM/part-<batch>.parquet   one row per thermal (flights.THERMAL_COLUMNS)
    flights/month=YYYY-MM/part-<batch>.parquet    one row per flight, failures included
    manifest.jsonl                                one line per committed batch

A batch is committed in two steps: its part files are written (each to a temporary name,
then renamed: a reader never sees half a file), then one manifest line naming its flight
ids and part files is appended and flushed to disk. Only parts the manifest names are
read. A run killed between the steps leaves parts without a manifest line: the next run
deletes them (:meth:`Catalogue.open`) and does those flights again. A manifest line cut
by the kill is ignored, and so is its batch. So every flight id is in exactly one
committed batch, and a resumed run's tables hold the same rows as an uninterrupted one.

The failures table is the flights table's rows with ``status == "failed"`` (the error
names the file and place); :meth:`Catalogue.failures` reads it.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..fileio import write_atomic
from .flights import FLIGHT_COLUMNS, THERMAL_COLUMNS, FlightOutcome

__all__ = ["Catalogue", "thermal_schema", "flight_schema"]


def file_schema(schema):
    """The schema inside a part file: without ``month``, which is the partition (the folder name)."""
    return schema.remove(schema.get_field_index("month"))


def thermal_schema():
    import pyarrow as pa

    ts = pa.timestamp("us", tz="UTC")
    types = {"flight_id": pa.string(), "thermal": pa.int32(), "month": pa.string(), "date": pa.string(),
             "start_utc": ts, "end_utc": ts, "glider_class": pa.string(), "wind_source": pa.string(),
             "strength_status": pa.string(), "radius_status": pa.string(), "centre_status": pa.string(),
             "source_kind": pa.string()}
    return pa.schema([(c, types.get(c, pa.float64())) for c in THERMAL_COLUMNS])


def flight_schema():
    import pyarrow as pa

    types = {"n_fixes": pa.int64(), "n_thermals": pa.int32(), "duration_s": pa.float64(),
             "start_utc": pa.timestamp("us", tz="UTC"), "cells": pa.list_(pa.uint64()),
             "track_lat": pa.list_(pa.float32()), "track_lon": pa.list_(pa.float32())}
    return pa.schema([(c, types.get(c, pa.string())) for c in FLIGHT_COLUMNS])


#: text columns with a value per flight or thermal (ids, file names, errors): no dictionary
_UNIQUE_TEXT = frozenset({"flight_id", "source", "error", "pilot", "registration"})


def _dictionary_columns(schema) -> list[str]:
    """The columns a part file dictionary-encodes: text with few distinct values (a status, a
    glider class). Not numbers, lists or ids, whose dictionaries Arrow builds and then drops
    (128 flights' flights part 5.0 -> 2.6 ms, their thermals part 2.6 -> 1.7 ms; the rows the same)."""
    import pyarrow as pa

    return [f.name for f in schema if f.type == pa.string() and f.name not in _UNIQUE_TEXT]


def _atomic_write_table(table, path: Path) -> None:
    """A part file, on disk before it gets its name (fileio.write_atomic): the manifest line
    that names it comes after, so a crash never leaves a committed batch whose part is empty
    (0.4-4 ms of the client's wall time a part here, 0.1 ms of CPU; its tasks are queued meanwhile)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, use_dictionary=_dictionary_columns(table.schema))
    write_atomic(path, sink.getvalue().to_pybytes())


@dataclass
class Catalogue:
    root: Path
    done: set[str] = field(default_factory=set)       #: committed flight ids
    parts: list[str] = field(default_factory=list)    #: committed part files (relative)
    batches: int = 0
    #: per table ("thermals", "flights"), the columns of the parts this object commits that it
    #: keeps in memory, so that reading them (``thermals(columns)``) needs no file: the map's
    #: outputs read back every part of the run just written (0.13 s of 2,000 flights' outputs)
    keep: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: at most this many bytes kept [B]; past it the kept parts are dropped and read from their
    #: files (a 10,000-flight run keeps 7.3 MB, ~92,000 flights fit: a client's memory stays bounded)
    keep_max_bytes: int = 64 << 20
    _kept: dict[str, Any] = field(default_factory=dict, repr=False)
    _kept_bytes: int = field(default=0, repr=False)

    @property
    def manifest(self) -> Path:
        return self.root / "manifest.jsonl"

    @classmethod
    def open(cls, root: str | os.PathLike[str], keep: dict[str, tuple[str, ...]] | None = None) -> Catalogue:
        """Open (or create) a catalogue; drop what an interrupted run left uncommitted. ``keep``:
        the columns to keep in memory of the parts committed from now on (:attr:`keep`)."""
        cat = cls(Path(root), keep=dict(keep or {}))
        cat.root.mkdir(parents=True, exist_ok=True)
        if cat.manifest.exists():
            raw = cat.manifest.read_bytes()
            good_end = 0
            for line in raw.split(b"\n"):
                if not line.strip():
                    good_end += len(line) + 1
                    continue
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    break   # cut by a kill: that batch never committed
                good_end += len(line) + 1
                cat.done.update(rec["flights"])
                cat.parts.extend(rec["parts"])
                cat.batches += 1
            if good_end < len(raw):
                with open(cat.manifest, "r+b") as fh:
                    fh.truncate(min(good_end, len(raw)))
        keep = set(cat.parts)
        for sub in ("thermals", "flights"):
            for p in (cat.root / sub).rglob("*"):
                rel = p.relative_to(cat.root).as_posix()
                if p.is_file() and rel not in keep:
                    p.unlink()      # an orphan part or a temporary file of a killed run
        return cat

    def commit(self, outcomes: list[FlightOutcome]) -> list[str]:
        """Write one batch (flights not yet committed); returns the flight ids written."""
        import pyarrow as pa

        fresh: dict[str, FlightOutcome] = {}
        for o in outcomes:
            fid = o.flight["flight_id"]
            if fid not in self.done and fid not in fresh:
                fresh[fid] = o
        if not fresh:
            return []
        ids = sorted(fresh)
        batch = hashlib.sha256(",".join(ids).encode()).hexdigest()[:16]
        parts: list[str] = []
        by_month: dict[str, tuple[list[dict[str, Any]], list[dict[str, Any]]]] = {}
        for fid in ids:
            o = fresh[fid]
            f_rows, t_rows = by_month.setdefault(o.flight["month"] or "unknown", ([], []))
            f_rows.append(o.flight)
            t_rows.extend(o.thermals)
        for month, (f_rows, t_rows) in sorted(by_month.items()):
            for sub, rows, schema in (("flights", f_rows, flight_schema()), ("thermals", t_rows, thermal_schema())):
                if not rows:
                    continue
                rel = f"{sub}/month={month}/part-{batch}.parquet"
                fs = file_schema(schema)
                # from_pylist takes each schema column's value from every row (None where a row lacks
                # it) and leaves the other keys (the month, the partition): the rows as they are
                table = pa.Table.from_pylist(rows, schema=fs)
                _atomic_write_table(table, self.root / rel)
                parts.append(rel)
                if sub in self.keep:
                    self._keep(rel, table.select([c for c in fs.names if c in self.keep[sub]]))
        line = json.dumps({"batch": batch, "flights": ids, "parts": parts,
                           "sources": [fresh[i].flight["source"] for i in ids]}) + "\n"
        with open(self.manifest, "ab") as fh:
            fh.write(line.encode())
            fh.flush()
            os.fsync(fh.fileno())
        self.done.update(ids)
        self.parts.extend(parts)
        self.batches += 1
        return ids

    def _keep(self, rel: str, table) -> None:
        self._kept_bytes += table.nbytes
        if self._kept_bytes > self.keep_max_bytes:   # from now on every part is read from its file
            self.keep, self._kept = {}, {}
            return
        self._kept[rel] = table

    def _read(self, sub: str, schema, columns: list[str] | None = None):
        import pyarrow as pa
        import pyarrow.parquet as pq

        if columns is not None:
            unknown = [c for c in columns if c not in schema.names]
            if unknown:
                raise ValueError(f"no column {', '.join(unknown)} in the {sub} table")
            schema = pa.schema([schema.field(c) for c in schema.names if c in columns])
        files = [p for p in self.parts if p.startswith(sub + "/")]
        if not files:
            return schema.empty_table()
        fs = file_schema(schema) if "month" in schema.names else schema
        tables = []
        for p in files:
            # one file, read as it was written (fs): pq.read_table would import pyarrow.dataset
            # (0.16 s) and look the path up as a dataset (5 ms a file, the client's, docs/maps.md);
            # on this thread: arrow's thread pool cost 8x the CPU of the read itself on these small
            # parts (26 flight parts: 0.30 against 0.035 CPU s)
            kept = self._kept.get(p)
            if kept is not None and set(fs.names) <= set(kept.schema.names):
                t = kept.select(fs.names)   # what the file holds: the table it was written from
            else:
                t = pq.ParquetFile(self.root / p).read(columns=fs.names, use_threads=False)
            if not t.schema.equals(fs):
                t = t.cast(fs)
            if "month" in schema.names:
                month = p.split("/")[1].split("=", 1)[1]
                t = t.add_column(schema.get_field_index("month"), "month", pa.array([month] * t.num_rows, pa.string()))
            tables.append(t)
        return pa.concat_tables(tables)

    def thermals(self, columns: list[str] | None = None):
        """Every committed thermal row (a pyarrow Table); only ``columns`` (in the table's order) if given."""
        return self._read("thermals", thermal_schema(), columns)

    def flights(self, columns: list[str] | None = None):
        """Every committed flight row, failures included (a pyarrow Table); only ``columns`` if given."""
        return self._read("flights", flight_schema(), columns)

    def failures(self, flights=None, columns: tuple[str, ...] = ("flight_id", "source", "error")) -> list[dict]:
        """The failed flights' ``columns``, a dict a row (of ``flights``, the flights table already
        read, or read now); without ``pyarrow.compute``, whose import is 0.12 s of the client's CPU."""
        f = (self.flights() if flights is None else flights).select(["status", *columns]).to_pydict()
        return [{c: f[c][i] for c in columns} for i, st in enumerate(f["status"]) if st == "failed"]
