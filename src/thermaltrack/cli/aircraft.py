"""``thermaltrack aircraft``: the simulated aircraft (point mass, JSBSim sailplanes).

``list`` prints the aircraft names; ``polar --aircraft NAME`` measures a JSBSim model's sink
polar from flown glides and writes ``polar_NAME.json`` and ``polar_NAME.png``;
``budget --aircraft NAME ...`` flies the energy-rate error budget (still air, straight
through a thermal, orbiting) for each aircraft and writes ``budget.json``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from . import _validate as V
from ._options import add_command, add_output_options

__all__ = ["register", "run"]

DEFAULT_OUT = "out/aircraft"


def register(subparsers) -> None:
    p = add_command(subparsers, "aircraft",
                    "simulated aircraft: list, measure a JSBSim polar, energy-rate budget", __doc__)
    p.add_argument("action", choices=["list", "polar", "budget"])
    p.add_argument("--aircraft", nargs="+", default=None,
                   help="aircraft names (polar: JSBSim models, default minisgs; budget: default point-mass minisgs sgs126)")
    p.add_argument("--seed", type=V.seed, default=0, help="noise seed of the budget's flights (default 0)")
    add_output_options(p, DEFAULT_OUT, progress=False)
    p.add_argument("--dpi", type=V.dpi, default=100, help="figure resolution (default 100)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..report.io import save_figure, write_json
    from ..sim.aircraft import aircraft_names, make_aircraft

    if args.action == "list":
        from ..sim.jsbsim_aircraft import JSBSIM_AIRCRAFT, jsbsim_available, jsbsim_models

        print("point-mass  the SBXC point mass of the thesis's closed loop (sim/glider.py)")
        for name, spec in JSBSIM_AIRCRAFT.items():
            print(f"{name:<10}  {spec.description}; cruise {spec.cruise_airspeed_mps:g} m/s, circling "
                  f"{spec.orbit_airspeed_mps:g} m/s")
        if jsbsim_available():
            others = [m for m in jsbsim_models() if m not in JSBSIM_AIRCRAFT]
            print(f"(untuned JSBSim models, generic gains: {', '.join(others)})")
        return 0
    out = Path(args.out)
    if args.action == "polar":
        from ..report.aircraft_figures import plot_polar
        from ..sim.jsbsim_polar import measure_polar

        for name in args.aircraft or ["minisgs"]:
            pm = measure_polar(name)
            write_json(out / f"polar_{name}.json", pm.as_dict())
            save_figure(plot_polar(pm), out / f"polar_{name}.png", dpi=args.dpi)
            q = pm.polynomial
            print(f"{name}: sink = {q.p1!r} V^2 + {q.p2!r} V + {q.p3!r} (level RMS "
                  f"{pm.rms_level_mps['polynomial']:.4f} m/s, all {pm.rms_all_mps['polynomial']:.4f}; "
                  f"{pm.height_m:.0f} m, rho {pm.density_kgpm3:.4f}) -> {out}")
        return 0
    from ..sim.energy_budget import energy_budget

    names = args.aircraft or [n for n in aircraft_names() if n in ("point-mass", "minisgs", "sgs126")]
    result = {}
    print(f"{'aircraft':<11} {'flight':<8} {'RMS':>6} {'bias':>7} {'RMS noiseless':>14} {'bias noiseless':>15} "
          f"{'noise share':>12}  [m/s]")
    for name in names:
        b = energy_budget(lambda: make_aircraft(name), seed=args.seed)
        result[name] = b
        for flight, r in b.items():
            print(f"{name:<11} {flight:<8} {r['noisy']['rms_mps']:6.3f} {r['noisy']['bias_mps']:7.3f} "
                  f"{r['noiseless']['rms_mps']:14.3f} {r['noiseless']['bias_mps']:15.3f} {r['noise_share_rms_mps']:12.3f}")
    write_json(out / "budget.json", {"experiment": "energy-rate budget", "seed": args.seed, "aircraft": result})
    return 0
