"""``quadcosim compare``: the paper's experiment, the main job.

    quadcosim compare [--config FILE] [--out DIR] [--force] [--jobs N] [--seeds N]
                      [--format parquet|csv] [--record-every K]

Builds the FMU if needed, runs every preset of ``[compare] presets``
(default: ``fuzzy``, ``pd``, the ablations ``pd_error_rate``,
``fixed_mid``, ``fuzzy_velocity``, and ``fuzzy_adaptive``, ``pd_adaptive``,
which are not from the paper) in every scenario of ``[compare] scenarios``
(default the paper's ``ideal`` and ``disturbed``, and ``wind``,
``realistic`` and ``estimated`` beyond it) on the configured trajectory (default: the 30 s
spiral), prints the RMSE per axis next to the paper's Tables 4 and 5 (the
paper's claim is checked on the paper's scenarios), and, for the robustness
table, runs every preset in the scenarios of ``[compare] robustness``
(default ``payload``, ``mismatch``) and prints their altitude-error figures;
then runs the ensemble of ``--seeds`` disturbance seeds (default 200:
:mod:`cosim.experiment.seeds`, the claim's share of seeds with confidence
intervals); writes ``summary.json``, one signals file per run (Parquet, or
CSV with ``--format csv``), the figures and ``report.md`` into the output
folder. The files keep every ``[compare] record_every``-th row (default 10:
100 Hz at the 1 ms step; ``--record-every 1``: every step), their columns
those of ``[output] signals``; the tables' figures are over every step
whatever is kept. The experiment itself is :func:`cosim.experiment.run_experiment`.
"""
from __future__ import annotations

import argparse
import sys
import time

from ..schema import MAX_STEPS
from . import inputs, interrupt
from .common import add_common_arguments, add_format_argument, report_partial

__all__ = ["configure", "main"]

#: Disturbance seeds of compare's robustness ensemble (``--seeds``).
DEFAULT_SEEDS = 200
#: Most worker processes (each holds an interpreter, the fuzzy tables and an FMU).
MAX_JOBS = 64
#: Most disturbance seeds of the robustness ensemble.
MAX_SEEDS = 100_000


def configure(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="runs in parallel (default: the number of CPUs, at most 4)")
    parser.add_argument("--no-linearize", action="store_true",
                        help="skip the linearisation report (quadcosim linearize) in linearization/")
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                        help=f"the claim over N disturbance seeds, an ensemble in seeds/ "
                             f"(default {DEFAULT_SEEDS}; 0 leaves it out)")
    add_format_argument(parser)
    parser.add_argument("--record-every", type=int, default=None, metavar="K",
                        help="keep every K-th row of each run in its file (default: "
                             "[compare] record_every, 10: 100 Hz at the 1 ms step; 1: every "
                             "step); the tables are over every step either way")


def _check_settle_time(cfg) -> None:
    """The robustness table's largest |e_z| after ``[compare] settle_time``
    needs rows after it: a settle time at or past the runs' end is refused
    (the table would show NaN), unless no robustness scenario runs."""
    from ..checks import ConfigError
    settle, stop = cfg["compare"]["settle_time"], cfg.stop_time
    if cfg["compare"]["robustness"] and settle >= stop:
        raise ConfigError("compare.settle_time", settle,
                          f"is at or past the end of the runs (simulation.stop_time = {stop:g} "
                          "s): the robustness table's largest |e_z| after it would have no "
                          f"rows; set it below {stop:g} s, or compare.robustness = []")


def main(args: argparse.Namespace) -> int:
    from ..experiment import format_robustness, format_seeds, format_table, run_experiment
    from ..experiment.comparison import all_scenarios
    cfg = inputs.config(args.config)
    if args.jobs is not None:
        inputs.bounded("--jobs", args.jobs, 1, MAX_JOBS, "one process each, about 100 MB")
    inputs.bounded("--seeds", args.seeds, 0, MAX_SEEDS)
    if args.record_every is not None:
        inputs.bounded("--record-every", args.record_every, 1, MAX_STEPS, "a run's steps at most")
        cfg = cfg.replace(compare__record_every=args.record_every)
    out = inputs.output_folder("compare", args.out, args.force,
                               {"--config": args.config, "--fmu": args.fmu})
    fmu_path = inputs.fmu(args.fmu, cfg, scenarios=tuple(all_scenarios(cfg)))
    _check_settle_time(cfg)

    tty = sys.stderr.isatty()
    log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if tty else None
    t0 = time.perf_counter()
    with out:
        results, summary = run_experiment(
            cfg, fmu_path, out.tmp, jobs=args.jobs, engine=args.engine, fmt=args.format,
            seeds=args.seeds,
            figures=not args.no_plots, linearize=not args.no_linearize, log=log,
            stage=interrupt.stage, initializer=interrupt.worker_signals)
        if not args.no_plots:
            from ..report import write_report_html
            interrupt.stage("writing report.html")
            write_report_html(out.tmp, "compare")
    print(format_table(summary))
    if "robustness" in summary:
        print("\n" + format_robustness(summary["robustness"]))
    seeds = summary.get("seeds")
    if seeds:
        print("\n" + format_seeds(seeds))
    ensemble = (f", the {seeds['seeds']} seeds' ensemble in {seeds['wall_s']:.1f} s"
                if seeds else "")
    print(f"\n{sum(len(r) for r in results.values())} runs in {summary['wall_time']:.1f} s"
          f"{ensemble}; {time.perf_counter() - t0:.1f} s in all; results in {out.path}")
    bad = [(s, p, r) for s, runs in results.items() for p, r in runs.items() if not r.complete]
    for s, p, r in bad:
        report_partial("compare", f"{p}/{s}", r)
    return 1 if bad else 0
