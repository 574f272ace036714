"""``thermaltrack closedloop``: the closed-loop experiment of thesis section 4.4.

A simulated SBXC sailplane flies Table 4.3's route through three Allen thermals; the
thermal UKF runs on the energy rate of its noisy telemetry and the soaring controller
orbits the estimate when soaring is on. Prints the per-thermal numbers (time to converge,
converged error, height gained) and writes the figures (Figures 4.7-4.17 style),
``summary.json`` and ``history.csv`` into ``--out``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from . import _validate as V
from ._options import add_command, add_options, add_output_options, from_args
from ..errors import ConfigurationError

__all__ = ["register", "run", "add_arguments", "run_experiment", "demo_blocks", "format_rows", "wind_profile",
           "gust_params"]

DEFAULT_OUT = "out/closedloop"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..sim.closedloop import TABLE_4_3_AUTO, ClosedLoopConfig
    from ._link_common import DeprecatedAlias, WindAction

    p.add_argument("--model", dest="filter_model", default="wharington", choices=["wharington", "gedeon"],
                   help="the thesis's run to do: Wharington filter (section 4.4.1, 1400 s) or Gedeon filter "
                        "with environmental sink (section 4.4.2, 2600 s) (default wharington)")
    p.add_argument("--filter-model", dest="filter_model", choices=["wharington", "gedeon"], action=DeprecatedAlias,
                   new="--model", help=argparse.SUPPRESS)  # the old spelling, still accepted
    p.add_argument("--duration", type=V.duration_s, default=None, help="simulated time [s] (default: the thesis's run length)")
    add_options(p, ClosedLoopConfig, only=("telemetry_hz",))
    p.add_argument("--seed", type=V.seed, default=0, help="noise seed of the (first) run (default 0)")
    p.add_argument("--seeds", type=V.count(), default=1, help="Monte-Carlo: this many seeds from --seed, run as one batch (default 1)")
    add_options(p, ClosedLoopConfig, only=("switch",), choices={"switch": ("operator", "auto")})
    p.add_argument("--ceiling", type=V.number(0.0, lo_open=True, allow_inf=True), default=None,
                   help=f"automatic switch: leave a thermal at this height [m] (default {TABLE_4_3_AUTO.max_height_m:g}, "
                        "TABLE_4_3_AUTO; inf for none)")
    p.add_argument("--wind", nargs="+", action=WindAction, default=(0.0, 0.0), metavar="E,N",
                   help="uniform horizontal wind [m/s] east,north carrying thermals and aircraft "
                        "(default 0,0, as the thesis; a negative east as --wind=-3,0; the old form E N is accepted); "
                        "under shear the wind at --wind-ref-height")
    p.add_argument("--shear", default="uniform", metavar="FORM",
                   help="wind change with height: 'uniform', 'power:ALPHA' (wind ~ h^ALPHA, e.g. power:0.143) or "
                        "'linear:SE,SN' (d wind/d h [m/s per m], e.g. linear:0.005,0) (default uniform)")
    p.add_argument("--wind-ref-height", type=V.number(0.0, lo_open=True), default=500.0, metavar="M",
                   help="reference height of --wind under shear [m]; the thermal columns drift with the wind there "
                        "(default 500)")
    p.add_argument("--gusts", default="none", metavar="LEVEL",
                   help="Dryden turbulence (MIL-F-8785C): none, light, moderate, severe (W20 = 15, 30, 45 kt), or "
                        "W20 in m/s; intensities and scales at --wind-ref-height (default none)")
    add_options(p, ClosedLoopConfig, only=("wind_source", "route_frame", "aircraft"))
    p.add_argument("--dpi", type=V.dpi, default=90, help="figure resolution (default 90)")


def register(subparsers) -> None:
    p = add_command(subparsers, "closedloop",
                    "closed-loop soaring experiment (thesis section 4.4, Tables 4.3-4.4)", __doc__)
    add_arguments(p)
    add_output_options(p, DEFAULT_OUT)
    p.set_defaults(func=run)


def wind_profile(wind: tuple[float, float], shear: str, ref_height_m: float):
    """``--shear`` and ``--wind-ref-height`` -> a :class:`~thermaltrack.models.wind.WindProfile` (None: uniform)."""
    from ..models.wind import WindProfile

    form, _, arg = str(shear).partition(":")
    if form == "uniform" and not arg:
        return None
    try:
        if form == "power":
            return WindProfile(wind[0], wind[1], "power", reference_height_m=ref_height_m, exponent=float(arg))
        if form == "linear":
            se, sn = (float(v) for v in arg.split(","))
            return WindProfile(wind[0], wind[1], "linear", reference_height_m=ref_height_m, shear_east_per_s=se,
                               shear_north_per_s=sn)
    except ValueError:
        pass
    raise ConfigurationError(f"--shear must be uniform, power:ALPHA or linear:SE,SN, got {shear!r}")


def gust_params(level: str, height_m: float):
    """``--gusts`` -> :class:`~thermaltrack.models.wind.DrydenParams` at ``height_m`` (None: no gusts)."""
    import math

    from ..models.wind import KNOT_MPS, DrydenParams

    named = {"light": 15.0 * KNOT_MPS, "moderate": 30.0 * KNOT_MPS, "severe": 45.0 * KNOT_MPS}
    if str(level) == "none":
        return None
    try:
        w20 = named[level] if level in named else float(level)
    except ValueError:
        raise ConfigurationError(f"--gusts must be none, light, moderate, severe or W20 in m/s, got {level!r}") from None
    if not (math.isfinite(w20) and w20 >= 0):
        raise ConfigurationError(f"--gusts: W20 must be a finite speed >= 0 m/s, got {level!r}")
    return DrydenParams.mil_f_8785c(w20, height_m)


def _config(args: argparse.Namespace):
    from ..sim.closedloop import CLOSED_LOOP_RUNS, ClosedLoopConfig

    cfg = CLOSED_LOOP_RUNS[args.filter_model]
    wind = tuple(float(v) for v in args.wind)
    ref_h = float(getattr(args, "wind_ref_height", 500.0))
    changes = {"wind_mps": wind, "wind": wind_profile(wind, getattr(args, "shear", "uniform"), ref_h),
               "gusts": gust_params(getattr(args, "gusts", "none"), ref_h)}
    if args.duration is not None:
        changes["duration_s"] = float(args.duration)
    if getattr(args, "ceiling", None) is not None:
        if not args.ceiling > 0:
            raise ConfigurationError(f"--ceiling must be > 0 m, got {args.ceiling}")
        changes["auto"] = cfg.auto.replace(max_height_m=float(args.ceiling))
    # the options generated from ClosedLoopConfig's fields (telemetry rate, switch, wind source, route
    # frame, aircraft) over the thesis's run; a caller's namespace without one keeps the run's value
    return from_args(ClosedLoopConfig, args, base=cfg, **changes)


def run_experiment(args: argparse.Namespace, out_dir: Path, *, progress: bool = True):
    """Run and write the experiment for parsed ``args``; returns the ``ClosedLoopReport``."""
    from ..experiments import run_closedloop_experiment

    return run_closedloop_experiment(_config(args), out_dir, seeds=tuple(range(args.seed, args.seed + args.seeds)),
                                     dpi=args.dpi, quiet=getattr(args, "quiet", False) or not progress)


def _fmt(v, unit: str = "", digits: int = 1) -> str:
    return "-" if v is None else f"{v:.{digits}f}{unit}"


def format_rows(summary: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the per-thermal table (medians over the seeds when several)."""
    header = ["thermal", "time to converge [s]", "converged error [m]", "height gained [m]"]
    rows = [[str(r["thermal"]), _fmt(r["time_to_converge_s"]), _fmt(r["converged_error_m"]), _fmt(r["height_gained_m"])]
            for r in summary["thermals"]]
    return header, rows


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    rep = run_experiment(args, out)
    s = rep.summary
    header, rows = format_rows(s)
    width = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(header)]
    c = s["config"]
    print(f"Closed loop (thesis section 4.4): {c['aircraft']}, {c['filter_model']} filter, preset {c['filter_preset']}, "
          f"environmental sink {'on' if c['environmental_sink'] else 'off'}, {c['duration_s']:g} s at "
          f"{c['telemetry_hz']:g} Hz telemetry, seeds {s['seeds'][0]}..{s['seeds'][-1]}; wind {c['wind_mps'][0]:g},"
          f"{c['wind_mps'][1]:g} m/s ({c['wind_profile']['shear']}), gusts {'on' if c['gusts'] else 'off'}, "
          f"wind source {c['wind_source']}, route in the {c['route_frame']} frame")
    print("  ".join(h.rjust(w) for h, w in zip(header, width)))
    for r in rows:
        print("  ".join(v.rjust(w) for v, w in zip(r, width)))
    p0 = s["per_seed"][0]
    print(f"height {p0['height_start_m']:.0f} m -> {p0['height_end_m']:.0f} m (max {p0['height_max_m']:.0f} m); "
          f"converged: {s['definition_converged']}")
    print(f"wrote {out / rep.summary_file}, {out / rep.history_file} and {len(rep.figures)} figures in {out}")
    return 0


def demo_blocks(section_dir: Path, args: argparse.Namespace) -> list:
    """The demo's closed-loop section: both thesis runs, each figure beside its numbers."""
    from .demo import Figure, Paragraph, Table

    blocks: list = [Paragraph(
        "Closed loop, thesis section 4.4: a simulated SBXC sailplane flies Table 4.3's route through three Allen "
        "thermals; the thermal UKF sees only the energy rate of the noisy 1 Hz telemetry; when the (emulated) "
        "operator switches soaring on, the autopilot orbits the estimated centre, turning right (see [docs/closedloop.md](DOCS/closedloop.md))."
    )]
    runs = (
        ("wharington", "operator", "wharington", "Wharington filter, emulated operator (Figures 4.7-4.12)"),
        ("gedeon", "operator", "gedeon", "Gedeon filter with environmental sink, emulated operator (Figures 4.13-4.17)"),
        ("wharington", "auto", "wharington_auto", "Wharington filter, automatic switch (AutoSoaring, after ArduPilot's AP_Soaring; "
                                                  "not in the thesis)"),
    )
    from ..sim.jsbsim_aircraft import jsbsim_available

    runs = tuple((*r, "point-mass", None) for r in runs)
    if jsbsim_available():
        # the same route on a 6-DOF aircraft (JSBSim minisgs, docs/aircraft.md); 600 s keeps the demo short
        runs += (("wharington", "operator", "wharington_minisgs",
                  "Wharington filter, emulated operator, on the JSBSim minisgs sailplane (first 600 s)", "minisgs", 600.0),)
    from ..experiments import run_closedloop_experiment
    from ..sim.closedloop import CLOSED_LOOP_RUNS

    for model, switch, sub, title, aircraft, duration in runs:
        cfg = CLOSED_LOOP_RUNS[model].replace(switch=switch, aircraft=aircraft)
        dur = getattr(args, "duration", None)
        if duration is not None:
            dur = duration if dur is None else min(dur, duration)
        if dur is not None:
            cfg = cfg.replace(duration_s=float(dur))
        rep = run_closedloop_experiment(cfg, section_dir / sub, seeds=(0,), dpi=getattr(args, "dpi", 90),
                                        quiet=getattr(args, "quiet", False))
        header, rows = format_rows(rep.summary)
        blocks.append(Table(header, rows, caption=f"{title}: per-thermal results ({rep.summary['definition_converged']})"))
        for key, file in rep.figures.items():
            blocks.append(Figure(f"{sub}/{file}", f"{title}: {key.replace('_', ' ')}"))
    return blocks
