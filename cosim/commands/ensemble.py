"""``quadcosim ensemble``: many runs over sampled configurations, on Dask.

    quadcosim ensemble --config SPEC [--runs N] [--out DIR] [--force]
                       [--scheduler ADDRESS | --workers K] [--resume DIR]

``SPEC`` is an ensemble spec (``cosim.ensemble.spec``: a configuration with
``[ensemble]`` and ``[ensemble.vary]``). Runs every sample point with every
preset in every scenario of the spec on a local Dask cluster (``--workers``
processes, default one per core) or on the cluster at ``--scheduler``,
writes each finished chunk at once, and at the end ``runs.parquet``,
``summary.json``, ``report.md`` and the figures (docs/ensembles.md).
``--resume DIR`` continues an interrupted ensemble. Exit status 0 when every
chunk ran (diverged and failed runs are rows of the table, counted in the
summary), 1 when runs crashed or hung their isolated process (their rows
``failed``, the others kept, the folder complete; one line names the
first), 2 bad input, 130/143 interrupted (the finished chunks kept).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..checks import ConfigError
from ..results import default_out
from . import inputs, interrupt
from .common import add_cluster_arguments, add_engine_argument, check_cluster

__all__ = ["configure", "main", "tty_progress"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="SPEC", default=None,
                        help="the ensemble spec (a configuration with [ensemble]); "
                             "with --resume: the stored one (must match if given)")
    parser.add_argument("--runs", type=int, default=None, metavar="N",
                        help="sample points (overrides [ensemble] runs)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default: results/ensemble-<timestamp>)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing quadcosim output folder when complete")
    add_cluster_arguments(parser)
    parser.add_argument("--resume", metavar="DIR", default=None,
                        help="continue the unfinished ensemble of this output folder")
    parser.add_argument("--fmu", metavar="FILE", default=None,
                        help="use this Quadcopter.fmu instead of building one")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_engine_argument(parser)


def tty_progress(stream=None):
    """A progress callback that rewrites one line: runs done of total, rate, time left."""
    stream = stream or sys.stderr
    first: list = []

    def show(done: int, total: int, elapsed: float) -> None:
        if not first:
            first.append((done, elapsed))
        done0, t0 = first[0]
        rate = (done - done0) / (elapsed - t0) if elapsed > t0 and done > done0 else 0.0
        left = f"{(total - done) / rate:.0f} s left" if rate > 0 else "starting"
        end = "\n" if done >= total else ""
        print(f"\rensemble: {done}/{total} runs, {rate:.1f} runs/s, {left}   ", end=end,
              file=stream, flush=True)

    return show


def _check_arguments(args: argparse.Namespace) -> None:
    from ..ensemble.runner import run_timeout, worker_timeout
    run_timeout()  # $QUADCOSIM_RUN_TIMEOUT and $QUADCOSIM_WORKER_TIMEOUT, if set,
    worker_timeout()  # are durations (whether or not --scheduler uses the latter)
    if args.runs is not None:
        from ..ensemble.spec import MAX_RUNS
        inputs.bounded("--runs", args.runs, 1, MAX_RUNS)
    check_cluster(args)
    if args.resume is not None:
        if args.out is not None:
            raise ConfigError("--out", args.out, "has no effect with --resume (the ensemble "
                                                 "stays in the folder it was started in)")
        if args.runs is not None:
            raise ConfigError("--runs", args.runs, "cannot change with --resume (the sample "
                                                   "points are those the ensemble started with)")
    elif args.config is None:
        raise ConfigError("--config", None, "an ensemble needs its spec: --config SPEC "
                                            "(or --resume DIR)")
    if args.resume is None:  # the default results/ensemble-<timestamp> is always new
        inputs.requires("--force", args.force, "--out", args.out)


def main(args: argparse.Namespace) -> int:
    from ..ensemble.runner import open_store, run_ensemble
    from ..ensemble.spec import load_spec
    _check_arguments(args)
    spec = None
    if args.config is not None:
        spec = load_spec(inputs.input_file("--config", args.config))
        if args.runs is not None:
            spec = spec.with_runs(args.runs)
    resume = args.resume is not None
    if args.out is not None:
        inputs.out_path("--out", args.out)
    out = Path(args.resume if resume else (args.out or default_out("ensemble"))).expanduser()
    if not resume:
        inputs.creatable("--out", args.out or out, out)
        if args.force:
            inputs.inputs_outside(out, {"--config": args.config, "--fmu": args.fmu})
    store, spec, fmu_path = open_store(spec, out, args.force, resume, args.fmu)
    interrupt.watch(store)  # its claim (DIR.lock) is released on any way out
    if not store.committed:
        fmu_path = inputs.fmu(fmu_path, spec.base, scenarios=tuple(spec.scenarios))
    interrupt.stage(f"running {spec.n_runs} runs")
    progress = tty_progress() if sys.stderr.isatty() else None
    t0 = time.perf_counter()
    try:
        result = run_ensemble(spec, out=store, force=args.force, resume=resume,
                              scheduler=args.scheduler, workers=args.workers, fmu_path=fmu_path,
                              engine=args.engine, figures=not args.no_plots, progress=progress)
    except ConfigError:  # refused before any run (the cluster's settings): nothing left
        store.discard()
        raise
    if not args.no_plots:
        from ..report import write_report_html
        interrupt.stage("writing report.html")
        write_report_html(result.path, "ensemble")
    from ..ensemble.statistics import format_statistics
    print(format_statistics(result.statistics))
    overall = result.statistics["overall"]
    bad = {k: overall[k] for k in ("diverged", "failed") if overall[k]}
    print(f"\n{result.table.num_rows} runs in {time.perf_counter() - t0:.1f} s"
          + (" (" + ", ".join(f"{v} {k}" for k, v in bad.items()) + ")" if bad else "")
          + f"; results in {result.path}")
    store.release()
    return _crashed(result)


def _crashed(result) -> int:
    """1 and one line naming the first, if runs crashed or hung their isolated
    process (``cosim.ensemble.chunk``: the FMU's binary, most likely); else 0."""
    from ..ensemble.chunk import ISOLATED
    rows = [r for r in result.table.select(["sample", "preset", "scenario", "message"]).to_pylist()
            if r["message"].startswith(ISOLATED)]
    if not rows:
        return 0
    first = rows[0]
    print(f"quadcosim ensemble: {len(rows)} of {result.table.num_rows} runs crashed or hung "
          f"(first: sample {first['sample']}, {first['preset']} in {first['scenario']}: "
          f"{first['message']}); their rows are failed in {result.path / 'runs.parquet'}",
          file=sys.stderr)
    return 1
