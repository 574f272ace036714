"""``thermaltrack compare``: UKF vs EKF vs batch regression, thesis section 4.2.

Runs the three estimators on identical samples of the section 4.2 path (approach,
one turn about the thermal, exit; see docs/compare.md), prints errors and timings, and
writes Figures 4.4-4.6, the seed-0 histories (CSV) and ``summary.json`` into ``--out``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ._options import add_command, add_options, add_output_options, from_args

__all__ = ["register", "run", "run_experiment"]

DEFAULT_OUT = "out/compare"


def register(subparsers) -> None:
    from ..experiments import CompareExperiment

    p = add_command(subparsers, "compare",
                    "UKF vs EKF vs batch least squares on identical samples (thesis section 4.2)", __doc__)
    add_options(p, CompareExperiment)
    add_output_options(p, DEFAULT_OUT)
    p.set_defaults(func=run)


def run_experiment(args: argparse.Namespace, out_dir: Path):
    """Run and write the comparison for parsed ``args``; returns ``(CompareResult, written files)``."""
    from ..experiments import CompareExperiment, run_compare_experiment

    return run_compare_experiment(from_args(CompareExperiment, args), out_dir, quiet=getattr(args, "quiet", False))


def run(args: argparse.Namespace) -> int:
    result, written = run_experiment(args, Path(args.out))
    s = result.summary()
    print(f"section 4.2 comparison: {s['path']}")
    print(f"{'estimator':<10} {'MSE end of circle':>18} {'MSE final':>12} {'median time/update':>20}")
    t = s["timing_seed0"]
    for key, tk in (("ukf", "ukf"), ("ekf", "ekf"), ("batch", "batch_per_fit")):
        err = s["errors"][key]
        print(f"{key:<10} {err['mse_m2_end_of_circle']:>16.3g} m2 {err['mse_m2_final']:>10.3g} m2 {t[tk]['median_us']:>17.1f} us")
    print(f"(thesis, MATLAB 2008: UKF 1.25 ms, batch 80 ms with a full queue; real-time budget {result.path.dt_s:g} s)")
    print(f"wrote {', '.join(str(p) for p in written.values())}")
    return 0
