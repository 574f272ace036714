"""The map on a Dask cluster (LocalCluster, two workers on loopback): same catalogue; a worker
killed mid-run loses nothing and writes nothing twice."""
from __future__ import annotations

import json

import pytest

pytest.importorskip("distributed")
pytest.importorskip("h3")

from distributed import LocalCluster  # noqa: E402

from thermaltrack.maps.catalogue import Catalogue  # noqa: E402
from thermaltrack.maps.engine import MapConfig, run_map  # noqa: E402
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive  # noqa: E402


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    d = tmp_path_factory.mktemp("archive")
    truth = generate_archive(d, ArchiveConfig(n_flights=12, n_hotspots=6, area_radius_m=9000.0, min_spacing_m=5000.0,
                                              seed=11))
    ref = tmp_path_factory.mktemp("ref")
    run_map([d], ref, MapConfig(batch_size=2))
    return d, truth, ref


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=50) as c:
        yield c


def _rows(out):
    cat = Catalogue.open(out / "catalogue")
    th = cat.thermals().sort_by([("flight_id", "ascending"), ("thermal", "ascending")]).to_pylist()
    fl = cat.flights().sort_by([("flight_id", "ascending")]).to_pylist()
    return th, fl, cat


def test_cluster_gives_the_in_process_catalogue(archive, cluster, tmp_path):
    d, truth, ref = archive
    out = tmp_path / "out"
    r = run_map([d], out, MapConfig(batch_size=2), scheduler=cluster.scheduler_address)
    assert r.n_workers == 2 and r.n_processed == len(truth.flights)
    assert _rows(out)[:2] == _rows(ref)[:2]
    assert json.loads((out / "cells.json").read_text()) == json.loads((ref / "cells.json").read_text())


def test_worker_killed_mid_run_nothing_lost_nothing_twice(archive, cluster, tmp_path):
    d, truth, ref = archive
    out = tmp_path / "out"
    killed = []

    def on_batch(k, client):
        if k == 1 and not killed:
            # kill one worker process outright while the other batches are queued or running on it
            nanny = next(iter(cluster.workers.values()))
            nanny.process.process.kill()
            killed.append(nanny.worker_address)

    r = run_map([d], out, MapConfig(batch_size=1, in_flight=3), scheduler=cluster.scheduler_address, on_batch=on_batch)
    assert killed
    th, fl, cat = _rows(out)
    ids = [f["flight_id"] for f in fl]
    assert len(ids) == len(set(ids)) == len(truth.flights)      # every flight, once
    assert r.n_processed == len(truth.flights) and cat.batches == len(truth.flights)
    manifest = [json.loads(x) for x in (out / "catalogue" / "manifest.jsonl").read_text().splitlines()]
    listed = [f for m in manifest for f in m["flights"]]
    assert sorted(listed) == sorted(ids)
    assert (th, fl) == _rows(ref)[:2]


def _scheduler_log_lengths(dask_scheduler):
    return sorted({bs.recent_message_log.maxlen for bs in dask_scheduler.stream_comms.values()})


def _worker_log_lengths(dask_worker):
    return (dask_worker.batched_stream.recent_message_log.maxlen, dask_worker.state.stimulus_log.maxlen)


def _thread_env():
    import os

    from thermaltrack.maps.engine import WORKER_ENV

    return {k: os.environ.get(k) for k in WORKER_ENV}


def _dask_settings():
    import dask

    from thermaltrack.maps.engine import DASK_CONFIG

    return {k: dask.config.get(k) for k in DASK_CONFIG}


def test_dask_keeps_a_few_messages_not_every_batch(archive, tmp_path):
    # Dask keeps the last 1000 messages of every stream by default, each carrying a batch's
    # bytes: the client's memory grew with the archive (docs/maps.md). The cluster the engine
    # starts and its client keep DASK_LOG_LENGTH.
    from thermaltrack.maps.engine import DASK_LOG_LENGTH, WORKER_ENV

    d, truth, _ = archive
    seen = {}

    def on_batch(k, client):
        if k == 1:
            seen["client"] = client.scheduler_comm.recent_message_log.maxlen
            seen["scheduler"] = client.run_on_scheduler(_scheduler_log_lengths)
            seen["workers"] = sorted({tuple(v) for v in client.run(_worker_log_lengths).values()})
            seen["env"] = list(client.run(_thread_env).values())
            seen["config"] = list(client.run(_dask_settings).values()) + [_dask_settings()]

    r = run_map([d], tmp_path / "out", MapConfig(batch_size=4, trusted=False), workers=2, on_batch=on_batch)
    assert r.n_processed == len(truth.flights)
    assert seen["client"] == DASK_LOG_LENGTH < 100
    assert seen["scheduler"] == [DASK_LOG_LENGTH]
    assert seen["workers"] == [(DASK_LOG_LENGTH, DASK_LOG_LENGTH)]
    # one thread per worker for numba and BLAS too: two workers on two cores, not four threads each
    assert seen["env"] == [{k: "1" for k in WORKER_ENV}] * 2
    # the lean loop settings in both workers and in the client (which runs the scheduler)
    from thermaltrack.maps.engine import DASK_CONFIG

    assert seen["config"] == [DASK_CONFIG] * 3 and DASK_CONFIG["distributed.worker.profile.enabled"] is False
    import dask

    assert dask.config.get("distributed.admin.low-level-log-length") == 1000   # the caller's setting is back


_FRESH = """
import json, sys
from thermaltrack.maps.engine import MapConfig, run_map
r = run_map([sys.argv[1]], sys.argv[2], MapConfig(trusted=False), workers=1)
import dask
print(json.dumps({"processed": r.n_processed, "cleanup": dask.config.get("distributed.scheduler.events-cleanup-delay")}))
"""


def test_a_fresh_process_keeps_dasks_configuration_while_the_cluster_closes(archive, tmp_path):
    # distributed not imported before run_map (as in `thermaltrack map`): its configuration
    # must survive the engine's dask.config.set while the cluster closes in the background
    import os
    import subprocess
    import sys
    from pathlib import Path

    d, truth, _ = archive
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-c", _FRESH, str(d), str(tmp_path / "out")], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "KeyError" not in p.stderr and "Traceback" not in p.stderr, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["processed"] == len(truth.flights) and out["cleanup"]


def test_a_worker_runs_the_pipeline_without_numba(archive, tmp_path):
    # with the kernels built ahead of time (estimation/kernel_aot.py), a worker of the cluster
    # run_map starts never imports numba (nor scipy, which numba's np.linalg pulls in): about
    # 1 CPU s a worker before its first flight (docs/maps.md, "Scale")
    from thermaltrack.estimation import kernel_aot

    try:
        kernel_aot.build()   # a no-op once built for these sources
    except RuntimeError as exc:
        pytest.skip(f"the kernels cannot be compiled ahead of time here: {exc}")
    if kernel_aot.load() is None or kernel_aot.load("map") is None:
        pytest.skip("the kernels built ahead of time are not loadable here (THERMALTRACK_NO_AOT set?)")
    d, truth, ref = archive
    seen = []

    def on_batch(k, client):
        if k == 1:   # a lambda: cloudpickle sends it by value (the workers cannot import this test module)
            seen.append(client.run(lambda: sorted({m.split(".")[0] for m in __import__("sys").modules}
                                                  & {"numba", "scipy", "llvmlite"})))

    out = tmp_path / "out"
    r = run_map([d], out, MapConfig(batch_size=2), workers=1, on_batch=on_batch)
    assert r.n_processed == len(truth.flights) and len(seen) == 1
    (imported,) = seen[0].values()
    assert imported == []
    assert _rows(out)[:2] == _rows(ref)[:2]


_AFTER_PRELOAD = r"""
import json, sys
from pathlib import Path
import thermaltrack.maps.preload
from thermaltrack.estimation import kernel_aot
from thermaltrack.maps.flights import FlightWorkConfig, process_many
before = set(sys.modules)
files = [Path(p) for p in sys.argv[1:]]
out = process_many([(str(p), p.read_bytes()) for p in files], FlightWorkConfig())
print(json.dumps({"built": all(kernel_aot.load(b) is not None for b in kernel_aot.BUILDS),
                  "ok": sum(o.flight["status"] == "ok" for o in out), "new": sorted(set(sys.modules) - before)}))
"""


def test_the_fork_servers_preload_leaves_a_worker_nothing_to_import(archive):
    # the workers are forked from a server that ran maps/preload.py: what their first flight
    # would import still is each worker's first-batch cost (about 50 ms before the list was
    # complete); synthetic and real flights, in a fresh process as the server is
    import os
    import subprocess
    import sys
    from pathlib import Path

    d, truth, _ = archive
    real = sorted((Path(__file__).resolve().parents[2] / "shared" / "flightdata").glob("*.igc"))
    files = sorted(d.glob("*.igc")) + real
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-c", _AFTER_PRELOAD, *map(str, files)], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    if not out["built"]:
        pytest.skip("the kernels built ahead of time are not loadable here: a worker compiles its own")
    assert out["ok"] >= len(truth.flights)
    assert out["new"] == []


def test_a_cluster_that_cannot_start_is_the_runs_error(archive, tmp_path, monkeypatch):
    # the cluster starts in a thread while the client reads the first batches: its error is
    # raised in the caller's thread (not lost, no hang), and nothing is committed
    import distributed

    def refuse(*args, **kwargs):
        raise OSError("no port free on loopback (test)")

    monkeypatch.setattr(distributed, "LocalCluster", refuse)
    d, _, _ = archive
    with pytest.raises(OSError, match="no port free on loopback"):
        run_map([d], tmp_path / "out", MapConfig(batch_size=2), workers=1)
    assert Catalogue.open(tmp_path / "out" / "catalogue").batches == 0
