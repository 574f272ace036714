"""Where `thermaltrack track`'s time goes across its processes (docs/flights.md, "Speed").

    PYTHONPATH=src MPLBACKEND=Agg python experiments/track_timeline.py FLIGHT.igc [OUT_DIR] [--no-figures]
        [--serial] [--as-if-idle] [--runs N]

Runs ``thermaltrack track FLIGHT`` in a new process N times (default 3), each with its
steps logged by every process it starts (the main process, the figure worker and its
children, the superlog's child: report/background.py): the wall time since the start and
the process's own CPU time (``time.process_time``) when each step begins and ends.
``--as-if-idle`` answers the idle-core test "idle" (so that the forked path runs on a
busy machine too: the times then show what each process needs, inflated by the load);
``--serial`` sets ``THERMALTRACK_SERIAL=1``. Writes ``OUT_DIR/track_timeline.json``
(every run's events, the load average before and after) and
``OUT_DIR/track_timeline.png`` (the run with the shortest wall time: one bar per step,
one row per process). Default OUT_DIR: ``out/track_timeline``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

#: the steps logged: (module, function) -> the name in the timeline
STEPS = {
    ("thermaltrack.report.track_figures", "prepare_figures"): "import matplotlib",
    ("thermaltrack.report.track_figures", "_plot_track_energy"): "track_energy.png",
    ("thermaltrack.report.track_figures", "_plot_altitude_time"): "altitude_time.png",
    ("thermaltrack.report.track_figures", "_plot_altitude_distance"): "altitude_distance.png",
    ("thermaltrack.flightlog.load", "load_flight"): "read",
    ("thermaltrack.flightlog.pipeline", "analyse_flight"): "analysis",
    ("thermaltrack.report.exports", "write_exports"): "exports",
    ("thermaltrack.flightlog.superlog", "write_superlog"): "superlog.csv",
    ("thermaltrack.flightlog.superlog", "format_superlog_rows"): "superlog rows",
    ("thermaltrack.flightlog.superlog", "write_superlog_text"): "superlog.csv",
    ("thermaltrack.report.flight_map", "write_flight_map"): "map page",
}

#: the child's code: wraps each step when its module has been imported (an import hook,
#: so that the command imports what it would in the same order), then runs the CLI
CHILD = r"""
import builtins, os, sys, time
T0 = time.perf_counter()
LOG = open({log!r}, "a")
STEPS = {steps!r}
def log(kind, name):
    LOG.write(f"{{os.getpid()}} {{time.perf_counter() - T0:.4f}} {{time.process_time():.4f}} {{kind}} {{name}}\n")
    LOG.flush()
def wrap(module, fname, name):
    f = getattr(module, fname)
    def step(*a, **k):
        log("start", name)
        try:
            return f(*a, **k)
        finally:
            log("end", name)
    setattr(module, fname, step)
done = set()
real_import = builtins.__import__
def hooked(*a, **k):
    out = real_import(*a, **k)
    for (mod, fname), name in STEPS.items():
        m = sys.modules.get(mod)
        if (mod, fname) not in done and m is not None and hasattr(m, fname):
            done.add((mod, fname)); wrap(m, fname, name)
    return out
builtins.__import__ = hooked
if {as_if_idle!r}:
    import thermaltrack.report.background as bg
    bg.others_running = lambda: (0.0, True)
from thermaltrack.cli import main
log("start", "command")
rc = main({argv!r})
log("end", "command")
sys.exit(rc)
"""


def run_once(flight: str, extra: list[str], serial: bool, as_if_idle: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "events.txt"
        argv = ["track", flight, "--out", str(Path(tmp) / "out"), "--quiet", *extra]
        steps = {f"{m}:{f}": n for (m, f), n in STEPS.items()}
        code = CHILD.format(log=str(log), steps={tuple(k.split(":")): v for k, v in steps.items()}, argv=argv,
                            as_if_idle=as_if_idle)
        env = dict(os.environ, MPLBACKEND="Agg")
        env.pop("THERMALTRACK_SERIAL", None)
        if serial:
            env["THERMALTRACK_SERIAL"] = "1"
        load0 = os.getloadavg()
        subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
        load1 = os.getloadavg()
        events = []
        for line in log.read_text().splitlines():
            pid, wall, cpu, kind, name = line.split(" ", 4)
            events.append({"pid": int(pid), "wall_s": float(wall), "cpu_s": float(cpu), "kind": kind, "step": name})
    pids = list(dict.fromkeys(e["pid"] for e in events))
    main_pid = next(e["pid"] for e in events if e["step"] == "command")
    total = max(e["wall_s"] for e in events if e["step"] == "command")
    return {"flight": Path(flight).name, "argv": argv[2:], "serial": serial, "as_if_idle": as_if_idle, "load_average_before": load0,
            "load_average_after": load1, "main_pid": main_pid, "processes": len(pids), "command_wall_s": total,
            "events": events}


def plot(run: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    events = run["events"]
    pids = list(dict.fromkeys([run["main_pid"]] + [e["pid"] for e in events]))
    fig = Figure(figsize=(9, 1.2 + 0.6 * len(pids)))
    ax = fig.add_subplot()
    open_steps: dict[tuple[int, str], float] = {}
    for e in events:
        key = (e["pid"], e["step"])
        if e["kind"] == "start":
            open_steps[key] = e["wall_s"]
        elif key in open_steps and e["step"] != "command":
            t0 = open_steps.pop(key)
            row = pids.index(e["pid"])
            inner = any(p == e["pid"] and s != "command" for p, s in open_steps)  # a step inside another
            ax.barh(row + (0.15 if inner else 0.0), e["wall_s"] - t0, left=t0, height=0.3 if inner else 0.6)
            ax.text(t0, row - (0.0 if inner else 0.32), e["step"], fontsize=7, va="bottom" if inner else "bottom")
    ax.axvline(run["command_wall_s"], color="k", lw=0.8)
    ax.set_xlim(0.0, 1.05 * run["command_wall_s"])
    ax.set_yticks(range(len(pids)), ["main"] + [f"child {k}" for k in range(1, len(pids))])
    ax.invert_yaxis()
    ax.set_xlabel("wall time since the command started [s] (the line: its end)")
    mode = "serial" if run["serial"] else "forked path" + (" (as if idle)" if run["as_if_idle"] else "")
    ax.set_title(f"thermaltrack track {run['flight']} {' '.join(run['argv'][3:])}: {mode}; "
                 f"load {run['load_average_before'][0]:.1f}", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.25 if len(pids) < 3 else 0.15, top=0.85)
    buf = path.with_suffix(".tmp.png")
    fig.savefig(buf, dpi=100)
    os.replace(buf, path)


def main(argv: list[str]) -> int:
    args = [a for a in argv[1:] if not a.startswith("--")]
    if not args:
        print(__doc__)
        return 2
    runs = 3
    if "--runs" in argv:
        runs = int(argv[argv.index("--runs") + 1])
        args.remove(str(runs))
    flight = str(Path(args[0]).resolve())
    out = Path(args[1] if len(args) > 1 else "out/track_timeline")
    extra = ["--no-figures"] if "--no-figures" in argv else []
    result = [run_once(flight, extra, "--serial" in argv, "--as-if-idle" in argv) for _ in range(runs)]
    best = min(result, key=lambda r: r["command_wall_s"])
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".track_timeline.json.tmp"
    tmp.write_text(json.dumps({"flight": Path(flight).name, "runs": result}, indent=1) + "\n")
    os.replace(tmp, out / "track_timeline.json")
    plot(best, out / "track_timeline.png")
    for r in result:
        print(f"wall {r['command_wall_s']:.3f} s, {r['processes']} processes, load {r['load_average_before'][0]:.1f}")
    for e in best["events"]:
        who = "main " if e["pid"] == best["main_pid"] else f"{e['pid']:>5}"
        print(f"  {who} {e['wall_s']:7.3f} s wall  {e['cpu_s']:6.3f} s cpu  {e['kind']:<5} {e['step']}")
    print(f"wrote {out / 'track_timeline.json'} and {out / 'track_timeline.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
