"""``thermaltrack mission``: fly a task (or stay up) in a lively sky of many thermals.

The point-mass SBXC (or a JSBSim sailplane, ``--aircraft``) flies a cross-country task (``--task FILE``, or the built-in 26.9 km
triangle with ``--task xc``) or stays up over a search route (``--endurance``) in a sky of
Allen thermals that are born, live, die and drift (docs/mission.md), with one of three
pilots: the thesis's emulated operator, the ArduPilot-style automatic rule, or ours (the
thermal memory and the mission layer with a MacCready setting). Prints cross-country speed,
time aloft and the climbs taken and refused with their reasons; writes ``track.png``,
``memory.png``, ``memory_error.png`` and ``summary.json`` into ``--out``.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from . import _validate as V
from ._options import add_command, add_options, add_output_options, from_args
from ..errors import ConfigurationError

__all__ = ["register", "run", "build_config"]

DEFAULT_OUT = "out/mission"
#: a cross-country task's ceiling, start height (at most 3/4 of the ceiling) and the mission
#: layer's low height [m], below the cross-country sky's zi (1500 m); the endurance run's are
#: MissionRunConfig's and MissionParams's defaults
TASK_CEILING_M = 1200.0
TASK_START_HEIGHT_M = 800.0
TASK_LOW_HEIGHT_M = 400.0


def register(subparsers) -> None:
    from ..control.mission import MissionParams
    from ..sim.mission_loop import CROSS_COUNTRY_SKY, ENDURANCE_SKY, MissionRunConfig

    p = add_command(subparsers, "mission",
                    "many thermals: a cross-country task or endurance with a thermal memory", __doc__)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--task", default=None, metavar="FILE",
                   help='a task: a JSON file {"waypoints_m": [[east, north], ...], "finish_radius_m": 250} or '
                        '{"waypoints": [[lat, lon], ...]}, or "xc" for the built-in 26.9 km triangle')
    g.add_argument("--endurance", action="store_true", help="no task: stay up over the 2 km search square (default)")
    add_options(p, MissionRunConfig, only=("arm", "aircraft"))
    add_options(p, MissionParams, only=("maccready_mps",), help_prefix="on a task: ")
    p.add_argument("--seed", type=V.seed, default=0, help="first seed: it draws the sky and the sensor noise (default 0)")
    p.add_argument("--seeds", type=V.count(), default=1, help="this many seeds from --seed, as one batch (default 1)")
    run_cfg, end, xc = MissionRunConfig(), ENDURANCE_SKY, CROSS_COUNTRY_SKY
    p.add_argument("--duration", type=V.duration_s, default=None,
                   help=f"simulated time at most [s] (default {run_cfg.duration_s:g}; the sky is made for it)")
    p.add_argument("--ceiling", type=V.number(0.0, lo_open=True), default=None,
                   help=f"height every pilot leaves a thermal at [m] (default {run_cfg.max_height_m:g} endurance, "
                        f"{TASK_CEILING_M:g} on a task)")
    p.add_argument("--density", type=V.number(0.0, 50.0, lo_open=True), default=None,
                   help=f"thermals alive at once per km^2 (default {end.density_per_km2:g})")
    p.add_argument("--wstar", type=V.number(0.0, 10.0, lo_open=True), default=None,
                   help=f"Allen's convective velocity w* [m/s] (default {end.wstar_mps:g} endurance, "
                        f"{xc.wstar_mps:g} on a task)")
    p.add_argument("--wind", default=None, metavar="E,N",
                   help=f"uniform wind east,north [m/s] carrying the thermals (default {end.wind_mps[0]:g},"
                        f"{end.wind_mps[1]:g}; a negative east as --wind=-3,0)")
    p.add_argument("--dpi", type=V.dpi, default=90, help="figure resolution (default 90)")
    add_output_options(p, DEFAULT_OUT)
    p.set_defaults(func=run)


def _wind(text: str) -> tuple[float, float]:
    try:
        e, n = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigurationError(f"--wind must be E,N in m/s, got {text!r}") from None
    if not (math.isfinite(e) and math.isfinite(n)) or math.hypot(e, n) > 30.0:
        raise ConfigurationError(f"--wind must be finite and at most 30 m/s, got {text!r}")
    return e, n


def build_config(args: argparse.Namespace):
    """The :class:`~thermaltrack.sim.mission_loop.MissionRunConfig` of parsed ``args``."""
    from ..control.mission import MissionParams, Task
    from ..sim.mission_loop import CROSS_COUNTRY_SKY, ENDURANCE_SKY, XC_TASK, MissionRunConfig

    task = None
    if args.task is not None:
        task = XC_TASK if args.task == "xc" else Task.from_file(args.task)
    duration = MissionRunConfig().duration_s if args.duration is None else float(args.duration)
    sky = (CROSS_COUNTRY_SKY if task is not None else ENDURANCE_SKY).replace(duration_s=duration)
    changes = {}
    if args.density is not None:
        changes["density_per_km2"] = float(args.density)
    if args.wstar is not None:
        changes["wstar_mps"] = float(args.wstar)
    if args.wind is not None:
        changes["wind_mps"] = _wind(args.wind)
    if task is not None:
        # the sky covers the task with 3 km to spare on every side
        wp = task.array
        changes["area_m"] = (float(wp[:, 0].min() - 3000.0), float(wp[:, 0].max() + 3000.0),
                             float(wp[:, 1].min() - 3000.0), float(wp[:, 1].max() + 3000.0))
    sky = sky.replace(**changes)
    if task is not None:
        ceiling = TASK_CEILING_M if args.ceiling is None else float(args.ceiling)
        mission = from_args(MissionParams, args, low_height_m=TASK_LOW_HEIGHT_M)
        start = min(TASK_START_HEIGHT_M, 0.75 * ceiling)
    else:
        ceiling = MissionRunConfig().max_height_m if args.ceiling is None else float(args.ceiling)
        base = MissionRunConfig().mission
        mission = base.replace(low_height_m=min(base.low_height_m, ceiling - 100.0))
        start = min(MissionRunConfig().start_height_m, 0.75 * ceiling)
    if ceiling >= sky.zi_m:
        raise ConfigurationError(f"--ceiling {ceiling:g} m must be below the mixing-layer top zi = {sky.zi_m:g} m")
    return MissionRunConfig(arm=args.arm, sky=sky, task=task, mission=mission, max_height_m=ceiling,
                            start_height_m=start, duration_s=duration, wind_source="oracle",
                            aircraft=getattr(args, "aircraft", MissionRunConfig().aircraft))


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..progress import Progress
    from ..report.mission_figures import write_mission_report
    from ..sim.mission_loop import run_mission

    cfg = build_config(args)
    seeds = tuple(range(args.seed, args.seed + args.seeds))
    total = int(cfg.duration_s * cfg.telemetry_hz) + 1
    with Progress(total, f"mission ({cfg.arm})", unit="s", quiet=args.quiet) as bar:
        result = run_mission(cfg, seeds, progress=bar.update)
        bar.describe("mission: figures")
        summary = write_mission_report(result, Path(args.out), dpi=args.dpi)
    aloft = result.time_aloft_s()
    print(f"mission: arm {cfg.arm}, {len(seeds)} seed(s), {'task ' + format(cfg.task.length_m() / 1000, '.1f') + ' km' if cfg.task else 'endurance'}")
    print(f"  time aloft: median {np.median(aloft):.0f} s, mean {np.mean(aloft):.0f} s, landed {summary['landed']} of {len(seeds)}")
    if cfg.task is not None:
        v = result.task_speed_kmh()
        print(f"  task speed: mean {np.mean(v):.1f} km/h (0 for a land-out), finished {summary['finished']} of {len(seeds)}")
    for i, s in enumerate(seeds):
        counts = ", ".join(f"{k} {n}" for k, n in summary["decision_counts"][i].items()) or "no mission decisions"
        print(f"  seed {s}: {counts}")
    print(f"  written: {Path(args.out) / 'summary.json'}, track.png, memory.png, memory_error.png")
    return 0
