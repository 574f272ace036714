"""``thermaltrack wind``: the closed loop in wind, wind sources side by side (docs/wind.md).

The thesis's closed-loop runs (Wharington, Gedeon), with the emulated operator and the
automatic switch, at several uniform wind speeds; on the same seeds the tracker takes its
drift from nowhere (the thesis), from the simulated autopilot's wind estimate
(ArduPilot-style) or from ours (the aircraft's wind triangle refined by the thermal's own
drift). Prints the table (converged error, time to
converge, height gained, thermals climbed and kept, landings) and writes the figures and
``summary.json`` into ``--out``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import _validate as V
from ._options import add_command, add_options, add_output_options, from_args
from ..errors import ConfigurationError

__all__ = ["register", "run", "experiment_config"]

DEFAULT_OUT = "out/wind"


def register(subparsers) -> None:
    from ..sim.wind_experiment import WindExperimentConfig

    p = add_command(subparsers, "wind",
                    "closed loop in wind: no drift vs autopilot wind vs estimated wind (docs/wind.md)", __doc__)
    add_options(p, WindExperimentConfig, exclude=("duration_s",))
    p.add_argument("--seed", type=V.seed, default=0, help="first seed (default 0)")
    p.add_argument("--seeds", type=V.count(), default=len(WindExperimentConfig().seeds), help="seeds per arm")
    p.add_argument("--duration", type=V.duration_s, default=None, help="simulated time per run [s] (default: the thesis's)")
    p.add_argument("--jobs", type=V.count(), default=1, help="batches flown at once in worker processes (default 1)")
    p.add_argument("--cache", type=V.out_dir, default=None, metavar="DIR",
                   help="write each batch's rows there as it finishes and reuse those already there (resume a "
                        "long run) (default: none)")
    p.add_argument("--dpi", type=V.dpi, default=90, help="figure resolution (default 90)")
    add_output_options(p, DEFAULT_OUT, progress=False)
    p.set_defaults(func=run)


def experiment_config(args: argparse.Namespace):
    from ..sim.wind_experiment import WindExperimentConfig

    if args.seeds < 1:
        raise ConfigurationError(f"--seeds must be at least 1, got {args.seeds}")
    # the options generated from WindExperimentConfig's fields (models, switches, speeds, direction,
    # sources, aircraft, shear, gusts); a caller's namespace without one keeps the field's default
    return from_args(WindExperimentConfig, args, seeds=tuple(range(args.seed, args.seed + args.seeds)),
                     duration_s=args.duration)


def run(args: argparse.Namespace) -> int:
    from ..report.wind_figures import format_table, write_wind_report
    from ..sim.wind_experiment import run_wind_experiment

    cfg = experiment_config(args)
    t0 = time.time()
    rows = run_wind_experiment(cfg, progress=lambda msg: print(f"  {msg} ({time.time() - t0:.0f} s)", file=sys.stderr, flush=True),
                               jobs=int(getattr(args, "jobs", 1)), cache_dir=getattr(args, "cache", None))
    summary = write_wind_report(rows, cfg, Path(args.out), dpi=args.dpi, extra={"wall_time_s": time.time() - t0})
    header, table = format_table(rows)
    width = [max(len(h), *(len(r[j]) for r in table)) for j, h in enumerate(header)]
    print("  ".join(h.rjust(w) for h, w in zip(header, width)))
    for r in table:
        print("  ".join(v.rjust(w) for v, w in zip(r, width)))
    t = summary["targets"]
    if t.get("not_run"):
        print(f"targets: not judged (no {t['source']!r} arm)")
    else:
        print(f"targets ({t['source']}): every thermal climbed {t['every_thermal_climbed']}, never landed {t['never_landed']}, "
              f"median converged error <= {t['median_converged_error_at_most_m']:g} m {t['median_converged_error_met']}")
    print(f"wrote {Path(args.out) / 'summary.json'} and {len(summary['figures'])} figures")
    return 0


def demo_blocks(section_dir: Path, args: argparse.Namespace) -> list:
    """The demo's wind section: the Wharington run with the operator, calm beside 4 m/s, two seeds,
    no drift (the thesis) beside our estimated wind."""
    from ..report.wind_figures import format_table, write_wind_report
    from ..sim.wind_experiment import WindExperimentConfig, run_wind_experiment
    from .demo import Figure, Paragraph, Table

    cfg = WindExperimentConfig(models=("wharington",), switches=("operator",), wind_speeds_mps=(0.0, 4.0),
                               sources=("none", "telemetry", "estimated"), seeds=(0, 1),
                               duration_s=getattr(args, "duration", None))
    rows = run_wind_experiment(cfg)
    summary = write_wind_report(rows, cfg, section_dir, dpi=getattr(args, "dpi", 90))
    header, table = format_table(rows)
    blocks: list = [
        Paragraph("Closed loop in wind (see [docs/wind.md](DOCS/wind.md)): the Wharington run with the emulated operator in calm air and "
                  "in a 4 m/s wind (to the east) that carries the thermals and the route; on the same two seeds the "
                  "tracker uses no drift (the thesis), the autopilot's wind (ArduPilot-style) or ours (the wind "
                  "triangle refined by the thermal's own drift). The full experiment (both filters, both switches, "
                  "0-8 m/s, 8 seeds; shear, gusts, JSBSim) is `thermaltrack wind`."),
        Table(header, table, caption="per arm: median converged error and time to converge, median height gained per "
                                     "soared thermal, thermals climbed and kept of thermals x seeds, landings"),
    ]
    for key, file in summary["figures"].items():
        blocks.append(Figure(file, f"wind: {key.replace('_', ' ')}"))
    return blocks
