"""`thermaltrack track` with its forked output work against the serial run, interleaved.

    python benchmarks/track_ab.py [--rounds 7] [--flight out/bench_track/synthetic_5h.igc]
        [--wait-s 120] [--out out/bench_track/track_ab.json]

Each round runs, in new processes one after the other: track with figures, without,
both again with ``THERMALTRACK_SERIAL=1``, and ``python -c "import numpy"``; each run
starts when ``/proc/loadavg`` counts no other running process than this script (waiting
at most ``--wait-s`` in all, then running anyway), so that the two paths see the same
machine (docs/flights.md, "Speed"). The flight is the bench's synthetic 5-hour one
(``benchmarks/run.py --track`` writes it). Prints best and median wall and CPU seconds
(user + system of the process tree) and writes them with every run to ``--out``.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _running() -> int:
    try:
        return int(Path("/proc/loadavg").read_text().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--flight", default=str(HERE.parent / "out" / "bench_track" / "synthetic_5h.igc"))
    ap.add_argument("--wait-s", type=float, default=120.0)
    ap.add_argument("--out", default=str(HERE.parent / "out" / "bench_track" / "track_ab.json"))
    args = ap.parse_args(argv)
    py = sys.executable
    env = dict(os.environ, PYTHONPATH=str(HERE.parent / "src"), MPLBACKEND="Agg")
    env.pop("THERMALTRACK_SERIAL", None)
    with tempfile.TemporaryDirectory() as tmp:
        track = [py, "-m", "thermaltrack", "track", args.flight, "--out", tmp, "--quiet"]
        cmds = {"forked path, figures": (track, {}), "forked path, no figures": (track + ["--no-figures"], {}),
                "serial, figures": (track, {"THERMALTRACK_SERIAL": "1"}),
                "serial, no figures": (track + ["--no-figures"], {"THERMALTRACK_SERIAL": "1"}),
                "import numpy": ([py, "-c", "import numpy"], {})}
        res = {k: {"wall_s": [], "cpu_s": []} for k in cmds}
        waited, deadline = 0.0, time.time() + args.wait_s
        load0 = os.getloadavg()
        for _ in range(args.rounds):
            for name, (cmd, extra) in cmds.items():
                t0 = time.time()
                while _running() > 1 and time.time() < deadline:
                    time.sleep(0.02)
                waited += time.time() - t0
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                w0 = time.perf_counter()
                subprocess.run(cmd, env=dict(env, **extra), check=True, capture_output=True)
                res[name]["wall_s"].append(time.perf_counter() - w0)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                res[name]["cpu_s"].append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    summary = {k: {"wall_best_s": min(v["wall_s"]), "wall_median_s": statistics.median(v["wall_s"]),
                   "cpu_best_s": min(v["cpu_s"]), "cpu_median_s": statistics.median(v["cpu_s"]), **v}
               for k, v in res.items()}
    for k, v in summary.items():
        print(f"{k:<26} wall best {v['wall_best_s']:.3f} s median {v['wall_median_s']:.3f} s; "
              f"cpu best {v['cpu_best_s']:.3f} s median {v['cpu_median_s']:.3f} s")
    doc = {"date": time.strftime("%Y-%m-%d %H:%M"), "flight": Path(args.flight).name, "rounds": args.rounds,
           "waited_s": waited, "load_average_at_start": load0, "load_average_at_end": os.getloadavg(),
           "rows": summary}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_name(f".{out.name}.tmp")
    tmp_out.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp_out, out)
    print(f"waited {waited:.0f} s for idle moments; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
