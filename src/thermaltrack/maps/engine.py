"""``thermaltrack map``'s engine: inputs -> catalogue (exactly once) -> hotspots -> files.

The client (this process) walks the inputs, reads each log's bytes and hashes them (the
flight id), skips ids the catalogue already holds or this run has already queued (a file
given twice, or renamed), and hands batches of ``(name, bytes)`` to the executor:

* ``workers=0``: in this process, one batch after the other;
* ``workers=N``: a ``distributed.LocalCluster`` of N single-threaded worker processes
  listening on loopback only;
* ``scheduler="tcp://host:port"``: an existing Dask distributed cluster (its workers need
  thermaltrack installed; they get the bytes, not paths, so they need no shared disk).

At most ``in_flight`` batches per worker are out at a time, so memory stays flat however
large the archive. Dask itself keeps the last ``distributed.admin.low-level-log-length``
messages of every stream (1000 by default) for debugging: the client's update-graph
messages, the scheduler's compute-task messages to the workers and the workers' stimulus
logs, each carrying a batch's bytes (8 flights, ~0.4 MB). That was the client's memory
growing by ~45 KB a flight (issue 15; tracemalloc: the client's ``BatchedSend.recent_message_log``
held every update-graph message); the cluster we start and the client run with
:data:`DASK_LOG_LENGTH` instead. A cluster started elsewhere (``--scheduler``) keeps its own
setting: start its scheduler and workers with ``DASK_DISTRIBUTED__ADMIN__LOW_LEVEL_LOG_LENGTH=8``. Each finished batch is committed by the client alone
(:meth:`.catalogue.Catalogue.commit`): a batch that Dask runs twice -- its worker died and
it was rescheduled -- is still written once, and a killed run resumes where its manifest
ends. When every batch is in, the cells and hotspots are computed from the whole catalogue
and the output files are written (docs/maps.md).
"""
from __future__ import annotations

import itertools
import json
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ThermaltrackError
from ..fileio import deferred_sync, write_atomic
from .catalogue import Catalogue
from .flights import ByReference, FlightOutcome, FlightWorkConfig, Hashed, process_many
from .hotspots import FLIGHT_COLUMNS_USED, THERMAL_COLUMNS_USED, CellStats, HotspotConfig, compute_cells
from .inputs import InputItem, expand_inputs, flight_id

__all__ = ["MapConfig", "MapRun", "run_map", "process_batch", "write_outputs", "auto_batch_size", "tail_batch_size",
           "DASK_LOG_LENGTH", "DASK_CONFIG", "WORKER_ENV", "BATCH_SIZE_BOUNDS", "BYTES_BATCH_MAX"]

#: messages each Dask stream keeps for debugging in the cluster the engine starts (module docstring)
DASK_LOG_LENGTH = 8
#: Dask's settings for the client and the cluster the engine starts (docs/maps.md, *Scale*): the
#: stream logs short; the event loops' health tick every second, not every 20 ms (in the client,
#: which runs the scheduler, and in every worker and nanny); no statistical profiler sampling the
#: workers' task thread every 10 ms; no work stealing (a handful of equal tasks queued on the
#: scheduler has nothing to steal); the system monitor every 2 s; the workers' and nannies'
#: memory checks every second, not every 100 ms (idle, a worker process then takes 3 ms of CPU a
#: second instead of 7, the client with its nanny 5.5 instead of 10.5: docs/maps.md)
DASK_CONFIG = {
    "distributed.admin.low-level-log-length": DASK_LOG_LENGTH,
    "distributed.worker.multiprocessing-method": "forkserver",   # FORKSERVER_PRELOAD
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.profile.enabled": False,
    "distributed.scheduler.work-stealing": False,
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: the environment of the workers the engine starts: one thread each for BLAS, OpenMP and
#: numba (Dask's nanny sets the first three already; numba's threading layer would start a
#: thread per core in each worker process)
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
#: the workers the engine starts are forked from one fork server (multiprocessing's
#: ``forkserver``), which imports these once: distributed, numpy and the per-flight pipeline
#: with its kernels built ahead of time (:mod:`.preload`). With Dask's default (``spawn``)
#: each worker imported them itself, about 0.65 CPU s a worker before its first flight, and
#: took about 0.6 s to exit at the cluster's close (docs/maps.md, "Scale")
FORKSERVER_PRELOAD = ("distributed", "numpy", "thermaltrack.maps.preload")
#: batches per worker the automatic batch size aims at (the shrinking last batches, below, keep
#: the workers finishing together), and its bounds [flights]: up to 128 flights when the workers
#: read the files themselves or the run is in-process (a task and its commit cost the client
#: about 12 ms of CPU, 5 of them the commit's two Parquet parts and fsynced manifest line, the
#: rest the task's messages and result in its event loop: docs/maps.md), 64 when the bytes go
#: through the scheduler (a batch's bytes, ~3 MB, in one message)
BATCHES_PER_WORKER = 8
BATCH_SIZE_BOUNDS = (8, 128)
BYTES_BATCH_MAX = 64
#: towards the end, a batch is at most the inputs left over this many batches per worker
TAIL_BATCHES_PER_WORKER = 2


def auto_batch_size(n_inputs: int, n_workers: int, max_size: int = BATCH_SIZE_BOUNDS[1]) -> int:
    """Flights per task: ``n_inputs / (BATCHES_PER_WORKER * workers)`` within BATCH_SIZE_BOUNDS
    (at most ``max_size``: :data:`BYTES_BATCH_MAX` when the bytes travel with the task).

    Bigger tasks cost the client and the scheduler less per flight (one task, one commit of
    Parquet parts and one manifest line per batch: about 17 ms of the client's CPU each,
    docs/maps.md); enough of them per worker keep the last ones from idling a worker long.
    """
    lo, hi = BATCH_SIZE_BOUNDS[0], min(BATCH_SIZE_BOUNDS[1], max_size)
    return int(min(max(-(-n_inputs // (BATCHES_PER_WORKER * max(n_workers, 1))), lo), hi))


@dataclass(frozen=True)
class MapConfig:
    resolution: int = 7             #: H3 resolution of the map's cells
    min_thermals: int = 5           #: a hotspot has at least this many thermals
    sigma: float = 4.0              #: ... and this many Poisson deviations above the background
    batch_size: int = 0             #: flights per task; 0: chosen from the archive and the workers (auto_batch_size)
    in_flight: int = 3              #: batches queued per worker
    keep_names: bool = False        #: store pilot names and registrations
    trusted: bool = True            #: trusted thermals (smoother + fit) rather than the filter's records
    tracks: bool = False            #: draw the flights' tracks on the HTML map
    max_tracks: int = 500
    n_best: int = 50                #: hotspots in the CUP file


@dataclass
class MapRun:
    """What a run did (``summary.json``)."""

    out_dir: str
    n_inputs: int = 0
    n_processed: int = 0            #: flights run through the pipeline by this run
    n_already_done: int = 0         #: skipped: in the catalogue from an earlier run
    n_duplicates: int = 0           #: skipped: same content as another input of this run
    n_failed: int = 0               #: of the processed, failures (rows in the failures table)
    n_fixes: int = 0                #: fixes of the processed flights
    elapsed_s: float = 0.0
    pipeline_s: float = 0.0         #: the workers' time inside the per-flight pipeline (wall)
    pipeline_cpu_s: float = 0.0     #: the workers' CPU inside it (their task threads' CPU time)
    batch_size: int = 0             #: flights per task used (automatic: the first, largest batch)
    first_commit_s: float = 0.0     #: from the start to the first committed batch (cluster start, warm-up)
    first_commit_fixes: int = 0     #: fixes of the first committed batch
    last_commit_s: float = 0.0      #: from the start to the last committed batch
    outputs_s: float = 0.0          #: the cells, hotspots and output files from the whole catalogue, and the
    #: wait for the cluster's close that runs beside them (what the run takes after its last batch)
    n_workers: int = 0
    executor: str = "in-process"
    n_cells: int = 0
    n_hotspots: int = 0
    outputs: dict[str, str] = field(default_factory=dict)


def process_batch(batch: list[tuple[str, Any]], cfg: FlightWorkConfig) -> tuple[list[FlightOutcome], float, float]:
    """Run on a worker: every flight of the batch; returns the outcomes, the time taken [s] and
    the CPU time the task's thread took [s] (what a run's CPU outside the pipeline is measured
    against: the benchmark's end-to-end rows)."""
    t0, c0 = time.perf_counter(), time.thread_time()
    out = process_many(batch, cfg)
    return out, time.perf_counter() - t0, time.thread_time() - c0


def tail_batch_size(size: int, remaining: int, n_workers: int) -> int:
    """The next automatic batch when ``remaining`` inputs are left: ``size``, but no more than
    ``remaining / (TAIL_BATCHES_PER_WORKER * workers)`` (at least the smallest automatic
    batch): the last batches are small, so no worker idles long while another finishes
    (guided self-scheduling, Polychronopoulos and Kuck 1987). One worker has no other to wait
    for: its batches keep their size to the end (fewer tasks and commits)."""
    if n_workers <= 1:
        return int(size)
    return int(min(size, max(-(-remaining // (TAIL_BATCHES_PER_WORKER * max(n_workers, 1))), BATCH_SIZE_BOUNDS[0])))


def _batches(items: list[InputItem], cat: Catalogue, run: MapRun, size: int | Callable[[int], int],
             on_skip: Callable[[], None], by_reference: bool = False) -> Iterator[list[tuple[str, Any]]]:
    """Batches of (name, bytes) of the inputs not yet done; ``size`` a number of flights or,
    given the inputs left, the next batch's. ``by_reference``: plain files go as
    :class:`.flights.ByReference` (path and content hash), for workers on this machine."""
    seen: set[str] = set()
    batch: list[tuple[str, bytes | str]] = []
    size_of = size if callable(size) else (lambda _remaining: size)
    limit = size_of(len(items))
    for k, item in enumerate(items):
        try:
            data = item.read_bytes()
        except ThermaltrackError as exc:   # an unreadable input is a failure row, not the end
            batch.append((item.name, str(exc)))
            continue
        fid = flight_id(data)
        if fid in cat.done:
            run.n_already_done += 1
            on_skip()
            continue
        if fid in seen:
            run.n_duplicates += 1
            on_skip()
            continue
        seen.add(fid)
        batch.append((item.name, ByReference(item, fid) if by_reference and item.kind == "file" else Hashed(data, fid)))
        if len(batch) >= limit:
            yield batch
            batch = []
            limit = size_of(len(items) - k - 1)
    if batch:
        yield batch


class _Progress:
    def __init__(self, total: int, quiet: bool):
        self.bar = None
        self.failed = 0
        if not quiet:
            from tqdm import tqdm

            # disable=None: no bar when stderr is not a terminal (pipes, CI logs)
            self.bar = tqdm(total=total, unit="flight", disable=None, smoothing=0.1, dynamic_ncols=True)

    def update(self, n: int, failed: int = 0) -> None:
        self.failed += failed
        if self.bar is not None:
            self.bar.update(n)
            if failed:
                self.bar.set_postfix(failures=self.failed, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_map(inputs: list[str | os.PathLike[str]], out_dir: str | os.PathLike[str], cfg: MapConfig = MapConfig(), *,
            workers: int = 0, scheduler: str | None = None, quiet: bool = True,
            on_batch: Callable[[int, Any], None] | None = None) -> MapRun:
    """Build (or resume) the catalogue and the map for ``inputs`` into ``out_dir`` (module docstring).

    ``on_batch(k, client)`` is called after the k-th committed batch (k = 1, 2...) with the
    Dask client (None in-process): for callers that watch a run (tests kill a worker there).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if scheduler is None and workers > 0:
        # first: the fork server imports the pipeline while this process walks the inputs and
        # imports distributed itself (a new process: about 0.4 s each, on two cores side by side)
        _start_forkserver()
    items = expand_inputs(inputs)
    run = MapRun(out_dir=str(out), n_inputs=len(items))
    cat = Catalogue.open(out / "catalogue", keep=_output_columns(cfg))
    wcfg = FlightWorkConfig(keep_names=cfg.keep_names, trusted=cfg.trusted)
    prog = _Progress(len(items), quiet)
    todo = items

    def batches(n_workers: int, by_reference: bool = False, bytes_travel: bool = False) -> Iterator[list[tuple[str, Any]]]:
        run.batch_size = cfg.batch_size or auto_batch_size(len(todo), n_workers,
                                                           BYTES_BATCH_MAX if bytes_travel else BATCH_SIZE_BOUNDS[1])
        size = run.batch_size if cfg.batch_size else (lambda left: tail_batch_size(run.batch_size, left, n_workers))
        return _batches(todo, cat, run, size, lambda: prog.update(1), by_reference)

    k = 0

    def commit(result: tuple[list[FlightOutcome], float, float], client: Any) -> None:
        nonlocal k
        outcomes, dt, cpu = result
        written = set(cat.commit(outcomes))
        new = [o for o in outcomes if o.flight["flight_id"] in written]
        failed = sum(o.flight["status"] != "ok" for o in new)
        run.n_processed += len(new)
        run.n_failed += failed
        run.n_fixes += sum(o.n_fixes for o in new)
        run.pipeline_s += dt
        run.pipeline_cpu_s += cpu
        prog.update(len(outcomes), failed)
        k += 1
        run.last_commit_s = time.perf_counter() - t0
        if k == 1:
            run.first_commit_s, run.first_commit_fixes = run.last_commit_s, run.n_fixes
        if on_batch is not None:
            on_batch(k, client)

    closing = None
    try:
        if scheduler is None and workers <= 0:
            for b in batches(1):
                commit(process_batch(b, wcfg), None)
        else:
            closing = _run_dask(batches, wcfg, cfg, run, commit, workers=workers, scheduler=scheduler)
    finally:
        prog.close()
    t_out = time.perf_counter()
    try:
        # while the cluster closes (its workers' shutdown takes a while); each file's fsync and
        # rename beside the next one's formatting (fileio.deferred_sync)
        with deferred_sync():
            write_outputs(cat, out, cfg, run)
    finally:
        if closing is not None:
            closing.join()
    run.outputs_s = time.perf_counter() - t_out
    run.elapsed_s = time.perf_counter() - t0
    _atomic_json(out / "summary.json", asdict(run))
    return run


def _run_dask(batches: Callable[..., Iterator], wcfg: FlightWorkConfig, cfg: MapConfig, run: MapRun, commit, *,
              workers: int, scheduler: str | None):
    """The batches on a Dask cluster; returns the (started) thread that closes the client and
    the cluster the engine started, for the caller to join."""
    import dask
    import distributed  # noqa: F401 - before dask.config.set (below)

    # distributed registers its configuration's defaults when imported; imported inside the
    # `with`, they would be an insertion that the block's exit removes whole ("distributed"
    # gone from dask's configuration while the cluster closes in the background: KeyError)
    # every BatchedSend, scheduler log and worker stimulus log made from here on keeps this
    # many messages, not 1000 batches' bytes (module docstring); LocalCluster's nannies pass
    # the configuration to the worker processes they start
    with dask.config.set(DASK_CONFIG):
        return _run_dask_cluster(batches, wcfg, cfg, run, commit, workers=workers, scheduler=scheduler)


def _run_dask_cluster(batches: Callable[..., Iterator], wcfg: FlightWorkConfig, cfg: MapConfig, run: MapRun, commit, *,
                      workers: int, scheduler: str | None):
    from distributed import Client, as_completed

    cluster = None
    first: list = []
    if scheduler is None:
        # the cluster we started shares this disk: its workers read the files themselves (the
        # bytes through the scheduler cost the client more CPU than the reading, docs/maps.md)
        todo = batches(workers, by_reference=True)
        limit = max(1, cfg.in_flight * workers)
        cluster, client, first = _start_local_cluster(workers, todo, limit)
        run.executor = f"LocalCluster({workers} workers, loopback)"
    else:
        client = Client(scheduler)
        run.executor = f"Dask cluster at {scheduler}"

    def close() -> None:
        client.close()
        if cluster is not None:
            cluster.close()

    try:
        run.n_workers = len(client.scheduler_info()["workers"])
        if cluster is None:
            todo = batches(run.n_workers, bytes_travel=True)
            limit = max(1, cfg.in_flight * max(run.n_workers, 1))
        ac = as_completed()
        pending = 0
        exhausted = False

        def top_up() -> None:
            nonlocal pending, exhausted
            while not exhausted and pending < limit:
                b = first.pop(0) if first else next(todo, None)
                if b is None:
                    exhausted = True
                    return
                ac.add(client.submit(process_batch, b, wcfg, pure=False, retries=2))
                pending += 1

        top_up()
        while pending:
            fut = next(ac)
            pending -= 1
            commit(fut.result(), client)
            fut.release()
            top_up()
    except BaseException:
        close()
        raise
    closing = threading.Thread(target=close, name="thermaltrack-map-close", daemon=True)
    closing.start()
    return closing


def _start_local_cluster(workers: int, todo: Iterator, n_first: int) -> tuple[Any, Any, list]:
    """The cluster ``map`` starts, its client, and the first ``n_first`` batches of ``todo``.

    The scheduler runs in this process (LocalCluster's default); single-threaded workers,
    their libraries single-threaded too (WORKER_ENV), forked from the fork server run_map
    started first, which has the pipeline loaded (FORKSERVER_PRELOAD). The cluster starts in
    a thread while this one reads and hashes the first batches: its start is mostly waiting
    for the fork server's imports and the workers' registration (about 0.5 s and 0.04 CPU s),
    and the batches are then there for every worker at once."""
    from distributed import Client, LocalCluster

    started: dict[str, Any] = {}

    def start() -> None:
        try:
            started["cluster"] = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                              host="127.0.0.1", dashboard_address=None, silence_logs=40,
                                              env=dict(WORKER_ENV))
            started["client"] = Client(started["cluster"])
        except BaseException as exc:  # noqa: BLE001 - raised again in the caller's thread
            started["error"] = exc

    starter = threading.Thread(target=start, name="thermaltrack-map-cluster-start", daemon=True)
    starter.start()
    try:
        first = list(itertools.islice(todo, n_first))
    except BaseException:
        starter.join()
        _close_started(started)
        raise
    starter.join()
    if "error" in started:
        _close_started(started)
        raise started["error"]
    return started["cluster"], started["client"], first


def _close_started(started: dict[str, Any]) -> None:
    """Close what a cluster start that is not going on made (its client, its cluster)."""
    for key in ("client", "cluster"):
        if started.get(key) is not None:
            started[key].close()


def _start_forkserver() -> None:
    """Start (once a process) the fork server the workers are forked from, with
    :data:`FORKSERVER_PRELOAD` imported and :data:`WORKER_ENV` in its environment (BLAS reads
    its thread count when numpy loads, in the server: the worker's own environment comes too late)."""
    import multiprocessing
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(FORKSERVER_PRELOAD))
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        forkserver.ensure_running()   # returns at once: the server imports while this process goes on
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    import distributed.utils as du

    # distributed's get_mp_context() would set its own list (it imports pandas, 0.4 s, to see
    # whether it can): ours is set, so it keeps it
    du._forkserver_preload_set = True


def _atomic_json(path: Path, obj: Any) -> None:
    write_atomic(path, json.dumps(obj, indent=1, default=str) + "\n")


def _output_columns(cfg: MapConfig) -> dict[str, tuple[str, ...]]:
    """The catalogue's columns the outputs read: the cells', the failures table's and, with
    ``tracks``, the flights' thinned tracks (most of the flights table's bytes otherwise unread)."""
    return {"thermals": THERMAL_COLUMNS_USED,
            "flights": tuple(dict.fromkeys(FLIGHT_COLUMNS_USED + ("source", "error")
                                           + (("track_lat", "track_lon") if cfg.tracks else ())))}


def write_outputs(cat: Catalogue, out: Path, cfg: MapConfig, run: MapRun | None = None) -> list[CellStats]:
    """Cells and hotspots from the whole catalogue, and every output file."""
    from ..report.webmap import MapLayers, write_map
    from .outputs import cells_geojson, write_cup, write_geojson, write_geoparquet, write_kml

    # only the columns the cells, the failures table and the tracks use (the flights' thinned
    # tracks are most of that table's bytes)
    cols = _output_columns(cfg)
    thermals, flights = cat.thermals(list(cols["thermals"])), cat.flights(list(cols["flights"]))
    cells = compute_cells(thermals, flights, HotspotConfig(resolution=cfg.resolution, min_thermals=cfg.min_thermals,
                                                           sigma=cfg.sigma))
    files = {
        "geojson": write_geojson(out / "cells.geojson", cells),
        "geoparquet": write_geoparquet(out / "cells.parquet", cells),
        "kml": write_kml(out / "cells.kml", cells),
        "cup": write_cup(out / "hotspots.cup", cells, n_best=cfg.n_best),
    }
    fails = cat.failures(flights)
    import csv
    import io

    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(["flight_id", "source", "error"])
    for r in fails:
        w.writerow([r["flight_id"], r["source"], r["error"]])
    files["failures"] = write_atomic(out / "failures.csv", buf.getvalue())
    hot = [s for s in cells if s.hotspot]
    n_ok = flights.num_rows - len(fails)
    layers = MapLayers(
        cells=cells_geojson(cells), color_by=("probability", "climb_median_mps", "n_thermals", "strength_median_mps"),
        popup_fields=(("h3", "cell"), ("hotspot", "hotspot"), ("n_thermals", "thermals"), ("n_passes", "passes"),
                      ("probability", "P(thermal | pass)"), ("climb_median_mps", "climb median [m/s]"),
                      ("climb_p90_mps", "climb p90 [m/s]"), ("strength_median_mps", "W median [m/s]"),
                      ("base_median_m", "base median [m]"), ("top_median_m", "top median [m]")),
        points=[{"lat": s.lat_deg, "lon": s.lon_deg, "label": f"hotspot {i + 1}", "color": "#c00",
                 "popup": {"P": round(s.probability, 2), "thermals": s.n_thermals, "climb": round(s.climb_median_mps, 1)}}
                for i, s in enumerate(hot[:cfg.n_best])],
        title="thermal hotspots",
        subtitle=f"{n_ok} flights, {thermals.num_rows} thermals, {len(cells)} cells (H3 res {cfg.resolution}), "
                 f"{len(hot)} hotspots")
    if cfg.tracks:
        for lat, lon in _tracks(flights, cfg.max_tracks):
            layers.lines.append({"coords": [[a, b] for a, b in zip(lat, lon)], "color": "#1f5fbf"})
    files["html"] = write_map(out, layers, name="map")
    if run is not None:
        run.n_cells = len(cells)
        run.n_hotspots = len(hot)
        run.outputs = {k: str(v) for k, v in files.items()}
    _atomic_json(out / "cells.json", [c.as_dict() for c in cells])
    return cells


def _tracks(flights, limit: int) -> list[tuple[list[float], list[float]]]:
    f = flights.select(["status", "track_lat", "track_lon"]).to_pydict()
    out = []
    for st, la, lo in zip(f["status"], f["track_lat"], f["track_lon"]):
        if st == "ok" and la:
            out.append((la, lo))
        if len(out) >= limit:
            break
    return out
