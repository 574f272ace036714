"""The thermal-map engine's numbers (docs/maps.md): reader, per-flight pipeline, end to end,
one worker against two, memory over a long run, hotspots found against the synthetic truth.

Run through ``benchmarks/run.py --archive`` (``make bench`` runs it with the default sizes).
"""
from __future__ import annotations

import glob
import json
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np

from thermaltrack.flightlog.igc import read_igc
from thermaltrack.flightlog.igc_fast import read_igc_fast
from thermaltrack.maps.engine import MapConfig, run_map
from thermaltrack.maps.flights import FlightWorkConfig, process_bytes, process_many
from thermaltrack.maps.synthetic import ArchiveConfig, generate_archive

FLIGHTDATA = Path(os.environ.get("THERMALTRACK_FLIGHTDATA", Path(__file__).resolve().parents[2] / "shared" / "flightdata"))


def archive(root: Path, n_flights: int, n_hotspots: int = 20, seed: int = 1,
            hotspots_per_flight: tuple[int, int] = (4, 8)) -> tuple[Path, dict]:
    """A synthetic archive in ``root`` (reused when its truth.json has the same configuration)."""
    d = root / f"archive_{n_flights}_{n_hotspots}_{seed}_{hotspots_per_flight[0]}-{hotspots_per_flight[1]}"
    truth = d / "truth.json"
    if truth.exists():
        return d, json.loads(truth.read_text())
    if d.exists():
        shutil.rmtree(d)
    generate_archive(d, ArchiveConfig(n_flights=n_flights, n_hotspots=n_hotspots, seed=seed,
                                      hotspots_per_flight=hotspots_per_flight))
    return d, json.loads(truth.read_text())


#: the issue's throughput target, end to end, per core [fixes/s]
TARGET_FIXES_PER_S_PER_CORE = 500_000
#: 1-worker and 2-worker runs back to back, this many times (the rows are the median pair)
ENGINE_ROUNDS = 3


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def reader_rows(files: list[Path], runs: int = 3) -> list[dict]:
    """Both IGC readers on the same files in the same run, interleaved (best of ``runs``; CPU and wall)."""
    fns = (("aerofiles (flightlog.igc.read_igc)", read_igc), ("vectorised (flightlog.igc_fast.read_igc_fast)", read_igc_fast),
           ("vectorised, compiled column pass (read_igc_fast(decoder='compiled'), map's)",
            lambda p: read_igc_fast(p, decoder="compiled")))
    for _, fn in fns[1:]:
        fn(files[0])   # numba's kernels loaded before the timing
    best = {name: (np.inf, np.inf) for name, _ in fns}
    n = {}
    load0 = _load()
    for _ in range(runs):
        for name, fn in fns:
            c0, t0 = time.process_time(), time.perf_counter()
            n[name] = sum(len(fn(p).telemetry) for p in files)
            best[name] = (min(best[name][0], time.perf_counter() - t0), min(best[name][1], time.process_time() - c0))
    rows = []
    for name, _ in fns:
        wall, cpu = best[name]
        rows.append({"name": f"IGC reader, {name}", "files": len(files), "fixes": n[name], "seconds": wall,
                     "cpu_seconds": cpu, "us_per_fix": wall / n[name] * 1e6, "cpu_us_per_fix": cpu / n[name] * 1e6,
                     "fixes_per_s": n[name] / wall, "fixes_per_cpu_s": n[name] / cpu, "load_start": load0,
                     "load_end": _load()})
    for r in rows[1:]:
        r["speedup_vs_aerofiles_cpu"] = rows[0]["cpu_seconds"] / r["cpu_seconds"]
    return rows


def _time_pipeline(paths: list[str], trusted: bool) -> dict:
    """On a worker: the per-flight pipeline over the files, CPU and wall (the first flight loads the kernels).

    CPU is the task thread's (``time.thread_time``): the worker process's own threads (event
    loop, heartbeats) are not the pipeline's; ``process_cpu_seconds`` has them too.
    """
    data = [(p, Path(p).read_bytes()) for p in paths]
    cfg = FlightWorkConfig(trusted=trusted)
    process_bytes(*data[0], cfg)
    c0, p0, t0 = time.thread_time(), time.process_time(), time.perf_counter()
    # in tasks of up to 64 flights, as the engine's workers run them (process_many: a batch's
    # ground sources in one conversion)
    n = sum(o.n_fixes for k in range(0, len(data), 64) for o in process_many(data[k:k + 64], cfg))
    return {"fixes": n, "seconds": time.perf_counter() - t0, "cpu_seconds": time.thread_time() - c0,
            "process_cpu_seconds": time.process_time() - p0}


def pipeline_rows(files: list[Path]) -> list[dict]:
    """The per-flight pipeline (read, energy rate, filter, thermals, cells, rows) on one core: in one Dask
    worker process, so BLAS runs single-threaded as in the engine's workers (Dask's nanny sets
    OPENBLAS_NUM_THREADS=1); with trusted thermals and with ``--thermals filter``."""
    from distributed import Client, LocalCluster

    rows = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        for trusted in (True, False):
            load0 = _load()
            r = client.submit(_time_pipeline, [str(p) for p in files], trusted, pure=False).result()
            per_cpu = r["fixes"] / r["cpu_seconds"]
            rows.append({"name": f"per-flight pipeline, one core ({'trusted thermals' if trusted else '--thermals filter'})",
                         "files": len(files), "fixes": r["fixes"], "seconds": r["seconds"],
                         "cpu_seconds": r["cpu_seconds"], "process_cpu_seconds": r["process_cpu_seconds"],
                         "us_per_fix": r["seconds"] / r["fixes"] * 1e6,
                         "cpu_us_per_fix": r["cpu_seconds"] / r["fixes"] * 1e6,
                         "fixes_per_s": r["fixes"] / r["seconds"], "fixes_per_cpu_s": per_cpu,
                         "of_target": per_cpu / TARGET_FIXES_PER_S_PER_CORE, "load_start": load0, "load_end": _load()})
    return rows


class PeriodicSampler:
    """Calls :meth:`sample` on entry, every ``every_s`` in a thread, and on exit (a context
    manager); :class:`RssSampler` here and ``tools/map_memory.py``'s sampler say what a sample is."""

    def __init__(self, every_s: float):
        import psutil

        self.proc = psutil.Process()
        self.every = every_s
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def sample(self) -> None:
        raise NotImplementedError

    def _after_sample(self) -> None:
        """What the thread does after each periodic sample (nothing by default)."""

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            self.sample()
            self._after_sample()

    def __enter__(self):
        self.sample()
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.sample()


class RssSampler(PeriodicSampler):
    """Peak and trace of the resident memory of this process and its children (the workers)."""

    dump_to: Path | None = None

    def __init__(self, every_s: float = 2.0):
        super().__init__(every_s)
        self.trace: list[tuple[float, float, float]] = []   # t, client MB, workers MB
        self.child_cpu: dict[int, float] = {}                # CPU seconds per child process since the sampler began
        self._cpu_before: dict[int, float] | None = None     # a child's CPU when first seen, if it ran before

    def sample(self) -> None:
        own = self.proc.memory_info().rss
        kids = 0
        first = self._cpu_before is None
        if first:
            self._cpu_before = {}
        for c in self.proc.children(recursive=True):
            try:
                kids += c.memory_info().rss
                ct = c.cpu_times()
                if first:   # a child of an earlier run (a fork server): only what it does from now on
                    self._cpu_before[c.pid] = ct.user + ct.system
                self.child_cpu[c.pid] = ct.user + ct.system - self._cpu_before.get(c.pid, 0.0)
            except Exception:  # noqa: BLE001 - a worker that just died
                pass
        self.trace.append((time.perf_counter() - self.t0, own / 2**20, kids / 2**20))

    def _after_sample(self) -> None:
        if self.dump_to is not None and len(self.trace) % 15 == 0:
            self.dump_to.write_text(json.dumps(self.trace))   # a run stopped early keeps its trace


def engine_row(inputs: list, out: Path, workers: int, label: str, *, fresh: bool = True,
               trace_file: Path | None = None) -> tuple[dict, dict]:
    """One run_map; ``fresh=False`` resumes the catalogue in ``out`` (rows then count this run's flights)."""
    if fresh and out.exists():
        shutil.rmtree(out)
    load0 = _load()
    c0 = time.process_time()
    with RssSampler(every_s=1.0) as mem:
        if trace_file is not None:
            mem.dump_to = trace_file
        # a sample after each committed batch too: the worker processes exit at the close,
        # and the CPU they spent after the sampler's last tick would be lost (forked workers exit
        # within ~30 ms: sampled every second only, a 6 s two-worker run lost up to a second)
        r = run_map(inputs, out, MapConfig(), workers=workers, on_batch=lambda k, client: mem.sample())
    client_cpu = time.process_time() - c0
    _stop_forkserver()
    workers_cpu = sum(mem.child_cpu.values())   # CPU of the worker processes (sampled every second)
    tr = np.array(mem.trace)
    n = len(tr)
    q = max(n // 4, 1)
    steady = max(r.last_commit_s - r.first_commit_s, 1e-9)
    row = {"name": f"end to end, {label}", "files": r.n_processed, "fixes": r.n_fixes, "seconds": r.elapsed_s,
           "batch_size": r.batch_size, "first_commit_s": r.first_commit_s, "last_commit_s": r.last_commit_s,
           "outputs_s": r.outputs_s, "steady_fixes_per_s": (r.n_fixes - r.first_commit_fixes) / steady,
           "us_per_fix": r.elapsed_s / max(r.n_fixes, 1) * 1e6, "fixes_per_s": r.n_fixes / r.elapsed_s,
           "fixes_per_s_per_worker": r.n_fixes / r.elapsed_s / max(workers, 1),
           "pipeline_fixes_per_s_per_core": r.n_fixes / max(r.pipeline_cpu_s, 1e-9), "failed": r.n_failed,
           "already_done": r.n_already_done,
           "client_peak_mb": float(tr[:, 1].max()), "workers_peak_mb": float(tr[:, 2].max()),
           "total_mb_first_quarter": float((tr[:q, 1] + tr[:q, 2]).max()),
           "total_mb_last_quarter": float((tr[-q:, 1] + tr[-q:, 2]).max()), "memory_samples": n,
           "client_cpu_seconds": client_cpu, "workers_cpu_seconds": workers_cpu,
           "cores_obtained": (client_cpu + workers_cpu) / r.elapsed_s,
           "fixes_per_cpu_s": r.n_fixes / max(client_cpu + workers_cpu, 1e-9),
           # end to end per core against the target: all the run's CPU per fix, and where it went
           "end_to_end_of_target": r.n_fixes / max(client_cpu + workers_cpu, 1e-9) / TARGET_FIXES_PER_S_PER_CORE,
           "pipeline_cpu_seconds": r.pipeline_cpu_s,
           "cpu_us_per_fix_client": client_cpu / max(r.n_fixes, 1) * 1e6,
           "cpu_us_per_fix_pipeline": r.pipeline_cpu_s / max(r.n_fixes, 1) * 1e6,
           "cpu_us_per_fix_workers_outside_pipeline": (workers_cpu - r.pipeline_cpu_s) / max(r.n_fixes, 1) * 1e6,
           "load_start": load0, "load_end": _load()}
    return row, {"trace": tr.tolist(), "run": r.__dict__}


def one_core_row(inputs: list, out: Path, label: str) -> dict:
    """``thermaltrack map INPUTS --out OUT --workers 0`` in a new process, as a user runs it on
    one core: the CLI's start and imports, reading, the pipeline, the catalogue, the hotspots
    and every output file. Wall time, and the process's CPU (user + system, from ``wait4``)."""
    import subprocess
    import sys

    if out.exists():
        shutil.rmtree(out)
    load0 = _load()
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "thermaltrack", "map", *map(str, inputs), "--out", str(out),
                             "--workers", "0", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"thermaltrack map --workers 0 failed: {err.decode(errors='replace')[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    cpu = usage.ru_utime + usage.ru_stime
    n = summary["n_fixes"]
    return {"name": f"end to end, {label}", "files": summary["n_processed"], "fixes": n, "seconds": wall,
            "cpu_seconds": cpu, "us_per_fix": wall / max(n, 1) * 1e6, "fixes_per_s": n / wall,
            "cpu_us_per_fix": cpu / max(n, 1) * 1e6, "fixes_per_cpu_s": n / max(cpu, 1e-9),
            "end_to_end_of_target": n / max(cpu, 1e-9) / TARGET_FIXES_PER_S_PER_CORE,
            "run_s": summary["elapsed_s"], "pipeline_cpu_seconds": summary["pipeline_cpu_s"],
            "outputs_s": summary["outputs_s"], "load_start": load0, "load_end": _load()}


def _stop_forkserver() -> None:
    """Stop the fork server the engine's workers came from (maps/engine.py), so that the next
    run starts its own as ``thermaltrack map`` does in a new process (its imports, about 0.55
    CPU s, counted in each run, not only in the first). ``_stop`` is multiprocessing's own
    (3.8+, used by its tests); without it the server stays and later runs reuse it."""
    from multiprocessing import forkserver

    stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)
    if stop is not None:
        stop()


def stage_table(files: list[Path], repeat: int = 3) -> dict:
    """CPU per stage of the per-flight pipeline (tools/map_stages.py's ``measure``) on ``files``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("map_stages", Path(__file__).resolve().parents[1] / "tools" / "map_stages.py")
    ms = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ms)
    load0 = _load()
    runs = ms.measure([(str(p), p.read_bytes()) for p in files], repeat)
    return {"runs": runs, "load_start": load0, "load_end": _load(), "repeat": repeat,
            "budget_us_per_fix": 1e6 / TARGET_FIXES_PER_S_PER_CORE}


def stage_markdown(st: dict) -> str:
    """The stage table: CPU us per fix with trusted thermals and with --thermals filter."""
    tr, fi = st["runs"]["trusted"], st["runs"]["filter"]
    lines = [f"Where a flight's CPU goes ({tr['flights']} flights, {tr['fixes']} fixes, least of {st['repeat']} passes, "
             f"load {st['load_start']:.1f}-{st['load_end']:.1f}; the 500,000 fixes/s per core target leaves "
             f"{st['budget_us_per_fix']:.1f} us per fix for the whole chain; indented rows are inside the row above):", "",
             "| stage | trusted, us/fix | --thermals filter, us/fix |", "|---|---:|---:|",
             f"| **the whole flight** | **{tr['cpu_us_per_fix']:.2f}** | **{fi['cpu_us_per_fix']:.2f}** |",
             f"| fixes per CPU s | {tr['fixes_per_cpu_s']:,.0f} | {fi['fixes_per_cpu_s']:,.0f} |"]
    for k, v in tr["stages"].items():
        f = fi["stages"].get(k)
        name = ("&nbsp;&nbsp;" if v["inner"] else "") + f"`{k}`"
        lines.append(f"| {name} | {v['cpu_us_per_fix']:.2f} | {'' if f is None else format(f['cpu_us_per_fix'], '.2f')} |")
    return "\n".join(lines)


def accuracy(out: Path, truth: dict, res: int = 7) -> dict:
    import h3.api.numpy_int as h3n

    cells = json.loads((out / "cells.json").read_text())
    hot = [c for c in cells if c["hotspot"]]
    true_cells = [h3n.latlng_to_cell(h["lat_deg"], h["lon_deg"], res) for h in truth["hotspots"]]
    near = [set(h3n.grid_disk(c, 1).tolist()) for c in true_cells]
    found = sum(any(h["cell"] in nb for h in hot) for nb in near)
    false = sum(not any(h["cell"] in nb for nb in near) for h in hot)
    return {"hotspots_true": len(true_cells), "found": found, "found_fraction": found / len(true_cells),
            "reported": len(hot), "false": false, "false_fraction": false / len(hot) if hot else 0.0,
            "resolution": res}


def bench_archive(root: Path, n_flights: int, *, big: int = 0, quick: bool = False, subset: int = 0,
                  save: Path | None = None, speed_only: bool = False) -> dict:
    """Every row, saved to ``save`` after each (a long run stopped early keeps what it measured).

    Speed (one worker against two) on the first ``subset`` flights (0: all ``n_flights``;
    the hotspots are then those of the two-worker run); hotspots on all ``n_flights``
    (with a subset: resuming the catalogue of an earlier, interrupted run when there is
    one); memory over the ``big`` archive. ``speed_only``: the reader, pipeline and
    1-against-2-worker rows only.

    Each engine row has the end-to-end time (the run as a user sees it: the cluster's start,
    the workers' warm-up, the flights, the outputs) and the steady rate between the first and
    the last committed batch (the flights alone); ``speedup_vs_1_worker`` is the end-to-end
    ratio, the issue's target, ``steady_speedup_vs_1_worker`` that of the steady rates.
    """
    root.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    result: dict = {"rows": rows}
    traces: dict = {}

    def keep() -> None:
        if save is not None:
            save.write_text(json.dumps(result, indent=1, default=str))
        (root / "memory_traces.json").write_text(json.dumps(traces))

    arch, truth = archive(root, n_flights)
    result.update(n_flights=n_flights, n_fixes=truth["n_fixes"])
    synth = sorted(arch.glob("*.igc"))
    real = sorted(Path(p) for p in glob.glob(str(FLIGHTDATA / "*.igc")))
    rows += reader_rows(real + synth[:20])
    keep()
    rows += pipeline_rows(synth[: (20 if quick else 50)])
    keep()
    result["stages"] = stage_table(synth[: (20 if quick else 50)], repeat=1 if quick else 3)
    keep()
    whole = subset <= 0 or subset >= len(synth)
    sub = synth if whole else synth[:subset]
    # 1 and 2 workers back to back, ENGINE_ROUNDS times (a shared VM's speed drifts: one pair
    # is one sample); the rows are the pair whose ratio is the median, the notes give the spread
    pairs = []
    ones = []
    for k in range(1 if quick else ENGINE_ROUNDS):
        # one core, in one process (`--workers 0`), in the same round as the cluster's pair
        ones.append(one_core_row([arch] if whole else sub, root / "sub_0",
                                 f"one process on one core (--workers 0), {len(sub)} flights"))
        r1, t1 = engine_row(sub, root / "sub_1", 1, f"LocalCluster 1 worker, {len(sub)} flights")
        r2, t2 = engine_row(sub, root / "sub_2", 2, f"LocalCluster 2 workers, {len(sub)} flights")
        pairs.append((r1["seconds"] / r2["seconds"], k, r1, r2, t1, t2))
        result["one_core_rounds"] = [{"fixes_per_cpu_s": o["fixes_per_cpu_s"], "seconds": o["seconds"],
                                      "cpu_seconds": o["cpu_seconds"]} for o in ones]
        result["engine_rounds"] = [{"speedup_vs_1_worker": q[0], "seconds_1_worker": q[2]["seconds"],
                                    "seconds_2_workers": q[3]["seconds"], "load_start": q[2]["load_start"],
                                    "load_end": q[3]["load_end"]} for q in pairs]
        keep()
    ratio, _, r1, r2, traces["1 worker"], traces["2 workers"] = sorted(pairs, key=lambda q: (q[0], q[1]))[len(pairs) // 2]
    r2["speedup_vs_1_worker"] = ratio
    r2["speedup_rounds"] = sorted(q[0] for q in pairs)
    r2["steady_speedup_vs_1_worker"] = r2["steady_fixes_per_s"] / r1["steady_fixes_per_s"]
    r2["cores_obtained_vs_1_worker"] = r2["cores_obtained"] / r1["cores_obtained"]
    one = sorted(ones, key=lambda o: o["fixes_per_cpu_s"])[len(ones) // 2]   # the median round's
    one["rounds_fixes_per_cpu_s"] = sorted(o["fixes_per_cpu_s"] for o in ones)
    rows += [one, r1, r2]
    keep()
    if speed_only:
        result["memory_figure"] = str(memory_figure(traces, root / "maps_memory.png"))
        keep()
        return result
    if whole:
        result["accuracy"] = accuracy(root / "sub_2", truth)
    else:
        ra, _ = engine_row([arch], root / "out_1", 2, f"LocalCluster 2 workers, the rest of {n_flights} flights (resumed)",
                           fresh=False)
        rows.append(ra)
        result["accuracy"] = accuracy(root / "out_1", truth)
    keep()
    if big:
        arch_b, truth_b = archive(root, big, seed=2, hotspots_per_flight=(1, 3))
        result["n_fixes_big"] = truth_b["n_fixes"]
        rb, traces[f"{big} flights"] = engine_row([arch_b], root / "out_big", 2, f"LocalCluster 2 workers, {big} flights",
                                                  trace_file=root / "memory_trace_big.json")
        rows.append(rb)
        result["accuracy_big"] = accuracy(root / "out_big", truth_b)
        keep()
    result["memory_figure"] = str(memory_figure(traces, root / "maps_memory.png"))
    keep()
    return result


def memory_figure(traces: dict, path: Path) -> Path:
    """Resident memory of the client and the workers over each engine run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=100)
    for label, tr in traces.items():
        a = np.array(tr["trace"])
        if a.size:
            ax.plot(a[:, 0], a[:, 1] + a[:, 2], label=f"{label}: client + workers")
            ax.plot(a[:, 0], a[:, 1], ls="--", lw=0.8, label=f"{label}: client")
    ax.set_xlabel("time since the run started [s]")
    ax.set_ylabel("resident memory [MB]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def markdown(res: dict) -> str:
    lines = ["| archive row | flights | fixes | s | us/fix | fixes/s | notes |", "|---|---:|---:|---:|---:|---:|---|"]
    for r in res["rows"]:
        note = []
        if "load_start" in r:
            note.append(f"load {r['load_start']:.1f}-{r['load_end']:.1f}")
        if "cpu_us_per_fix" in r:
            note.append(f"{r['cpu_us_per_fix']:.3g} CPU us per fix ({r['fixes_per_cpu_s']:,.0f} fixes per CPU s)")
        if "speedup_vs_aerofiles_cpu" in r:
            note.append(f"{r['speedup_vs_aerofiles_cpu']:.1f}x aerofiles (CPU)")
        if "of_target" in r:
            note.append(f"{r['of_target']:.1%} of the 500,000 fixes/s per core target")
        if "cores_obtained" in r:
            note.append(f"{r['cores_obtained']:.2f} cores obtained (client + workers CPU / wall)")
        if "speedup_vs_1_worker" in r:
            spread = r.get("speedup_rounds") or [r["speedup_vs_1_worker"]]
            note.append(f"{r['speedup_vs_1_worker']:.2f}x one worker end to end (the median of {len(spread)} back-to-back "
                        f"pairs: {', '.join(f'{x:.2f}' for x in spread)}), {r['steady_speedup_vs_1_worker']:.2f}x "
                        f"between the first and last batch (cores obtained {r['cores_obtained_vs_1_worker']:.2f}x)")
        if "first_commit_s" in r:
            note.append(f"first batch in at {r['first_commit_s']:.1f} s, last at {r['last_commit_s']:.1f} s, outputs and close "
                        f"{r['outputs_s']:.1f} s, {r['batch_size']} flights a task; steady {r['steady_fixes_per_s']:,.0f} fixes/s")
        if "pipeline_fixes_per_s_per_core" in r:
            note.append(f"{r['pipeline_fixes_per_s_per_core']:,.0f} fixes/s per core inside the pipeline")
        if "rounds_fixes_per_cpu_s" in r:
            note.append(f"the whole run's CPU (its start, imports and outputs too) {r['cpu_seconds']:.2f} s: "
                        f"{r['fixes_per_cpu_s']:,.0f} fixes per CPU s ({r['end_to_end_of_target']:.1%} of the 500,000 "
                        f"target; the median of {len(r['rounds_fixes_per_cpu_s'])} rounds: "
                        f"{', '.join(f'{x:,.0f}' for x in r['rounds_fixes_per_cpu_s'])}); the pipeline "
                        f"{r['pipeline_cpu_seconds']:.2f} CPU s, outputs {r['outputs_s']:.2f} s")
        elif "end_to_end_of_target" in r:
            note.append(f"end to end {r['fixes_per_cpu_s']:,.0f} fixes per CPU s ({r['end_to_end_of_target']:.1%} of the "
                        f"500,000 target): CPU us per fix {r['cpu_us_per_fix_client']:.2f} client, "
                        f"{r['cpu_us_per_fix_pipeline']:.2f} pipeline, {r['cpu_us_per_fix_workers_outside_pipeline']:.2f} "
                        f"workers outside the pipeline")
        if "client_peak_mb" in r:
            note.append(f"peak RSS client {r['client_peak_mb']:.0f} MB + workers {r['workers_peak_mb']:.0f} MB; "
                        f"total first/last quarter {r['total_mb_first_quarter']:.0f}/{r['total_mb_last_quarter']:.0f} MB")
        lines.append(f"| {r['name']} | {r['files']} | {r['fixes']} | {r['seconds']:.1f} | {r['us_per_fix']:.3g} | "
                     f"{r['fixes_per_s']:,.0f} | {'; '.join(note)} |")
    if res.get("stages"):
        lines += ["", stage_markdown(res["stages"])]
    a = res.get("accuracy")
    if a is None:
        return "\n".join(lines)
    lines += ["", f"Hotspots on {res['n_flights']} flights ({res['n_fixes']} fixes), H3 res {a['resolution']}: "
              f"{a['found']}/{a['hotspots_true']} true hotspots found in their cell or a neighbour "
              f"({a['found_fraction']:.0%}); {a['false']}/{a['reported']} reported hotspots false ({a['false_fraction']:.0%})."]
    return "\n".join(lines)
