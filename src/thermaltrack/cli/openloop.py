"""``thermaltrack openloop``: the open-loop experiment of thesis section 4.1.

Runs the chosen paths over a Monte-Carlo of noise seeds (one batched filter per path),
prints Table 4.2 with the thesis's numbers beside ours, and writes the figures
(Figures 4.1-4.3 style), the one-seed histories (CSV) and ``summary.json`` into ``--out``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ._options import add_command, add_options, add_output_options, from_args

__all__ = ["register", "run", "add_arguments", "experiment", "run_experiment"]

DEFAULT_OUT = "out/openloop"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The experiment's options: :class:`~thermaltrack.experiments.OpenLoopExperiment`'s fields (defaults,
    units, ranges: docs/parameters.md), the paths as one name or ``all``."""
    from ..experiments import OpenLoopExperiment
    from ..sim.paths import PATH_NAMES

    p.add_argument("--path", default="all", choices=[*PATH_NAMES, "all"],
                   help="which path of Figure 4.1 (default: all four)")
    add_options(p, OpenLoopExperiment)


def register(subparsers) -> None:
    p = add_command(subparsers, "openloop", "open-loop tracking experiment (thesis section 4.1, Table 4.2)", __doc__)
    add_arguments(p)
    add_output_options(p, DEFAULT_OUT)
    p.set_defaults(func=run)


def experiment(args: argparse.Namespace):
    """The :class:`~thermaltrack.experiments.OpenLoopExperiment` of parsed ``args``."""
    from ..experiments import OpenLoopExperiment
    from ..sim.paths import PATH_NAMES

    return from_args(OpenLoopExperiment, args, paths=PATH_NAMES if args.path == "all" else (args.path,))


def run_experiment(args: argparse.Namespace, out_dir: Path):
    """Run and write the experiment for parsed ``args``; returns the ``OpenLoopReport``."""
    from ..experiments import run_openloop_experiment

    return run_openloop_experiment(experiment(args), out_dir, quiet=getattr(args, "quiet", False))


def run(args: argparse.Namespace) -> int:
    from ..report.openloop_figures import format_table, table_4_2_rows

    out = Path(args.out)
    rep = run_experiment(args, out)
    header, rows = table_4_2_rows(rep.summary["paths"])
    print(f"Open loop (thesis section 4.1): preset {args.preset}, filter model {args.model}, "
          f"{args.seeds} seeds from seed {args.seed} (one seed = seed {args.seed})")
    print(format_table(header, rows))
    print(f"wrote {out / rep.summary_file} and {sum(len(v) for v in rep.figures.values()) + len(rep.panels)} figures in {out}")
    return 0
