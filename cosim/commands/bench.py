"""``quadcosim bench``: time the project against the peers (the suite: ``benchmarks/suite.py``).

    quadcosim bench [--out FILE] [--force] [--repeat N] [--stop-time S] [--peers LIST]
                    [--engine auto|python|compiled] [--ensemble-runs N] [--tune-trials N]

The benchmark suite lives with the benchmarks in the source checkout
(``benchmarks/``, beside ``cosim/``), not in the installed packages: this
command puts the checkout's root on ``sys.path`` and imports it. It checks
every argument, the output path included, before any work, builds the FMU,
runs :func:`benchmarks.suite.measure`, prints its table and writes the JSON
report (structure in benchmarks/README.md) to FILE (default
``results/bench-<timestamp>.json``, written to a temporary name and renamed;
an existing file is refused unless ``--force``, which replaces only an
earlier report of this command). Exit status: 0, 1 when a comparison is
void, 2 for bad arguments, 130/143 when interrupted (nothing is written
then: the report is written at the end).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..checks import read_text

__all__ = ["configure", "main"]

COMMAND = "bench"


def _checkout() -> None:
    """Put the source checkout this package is in on ``sys.path`` (its ``benchmarks/``)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "suite.py").is_file():
        raise SystemExit(f"quadcosim: the benchmark suite is part of the source checkout "
                         f"(benchmarks/suite.py beside cosim/); it is not under {root}")
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))


def configure(parser: argparse.ArgumentParser) -> None:
    _checkout()
    from benchmarks.contenders import ENGINES, PEERS
    from benchmarks.suite import ENSEMBLE_RUNS, GYM_STEPS, TUNE_TRIALS

    peers = ",".join(PEERS)
    parser.description = ("Time the paper's 30 s run: the project against a plain NumPy "
                          "loop and python-control, side by side (benchmarks/README.md).")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help=f"JSON report (default: results/{COMMAND}-<timestamp>.json); an "
                             "existing file is refused unless --force")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing report of this command")
    parser.add_argument("--repeat", type=int, default=5, metavar="N",
                        help="timed rounds after the warm-up (default 5)")
    parser.add_argument("--stop-time", type=float, default=30.0, metavar="S",
                        help="horizon of the work in s (default 30, the paper's run)")
    parser.add_argument("--peers", default=peers, metavar="LIST",
                        help=f"comma-separated peers to run (default {peers})")
    parser.add_argument("--engine", choices=tuple(ENGINES), default="auto",
                        help="the project's engines to time: python, compiled, or auto (both)")
    parser.add_argument("--ensemble-runs", type=int, default=ENSEMBLE_RUNS, metavar="N",
                        help=f"runs of the ensembles' figures (default {ENSEMBLE_RUNS}; "
                             f"0: none)")
    parser.add_argument("--tune-trials", type=int, default=TUNE_TRIALS, metavar="N",
                        help=f"trials of each structure of the tuning's figures (default "
                             f"{TUNE_TRIALS}; 0: none)")
    parser.add_argument("--gym-steps", type=int, default=GYM_STEPS, metavar="N",
                        help=f"environment steps of each contender of the Gymnasium figures "
                             f"(default {GYM_STEPS}; 0: none)")


def _check_out(path: Path, force: bool, schema: str) -> None:
    if path.is_dir():
        raise ValueError(f"--out {path} is a folder; give a file name")
    if not path.exists():
        return
    if not force:
        raise ValueError(f"--out {path} exists; use --force to replace it")
    try:
        found = json.loads(read_text(path, "--out", what="a report of quadcosim bench")).get(
            "schema")
    except (OSError, ValueError, AttributeError):  # ConfigError: a FIFO, too large, ...
        found = None
    if found != schema:
        raise ValueError(f"--out {path} exists and is not a report of quadcosim bench "
                         f"(no \"schema\": \"{schema}\"); refusing to replace it even with --force")


def _check_bounds(args: argparse.Namespace) -> None:
    """The bounds of the work: --repeat, --stop-time, --ensemble-runs, --tune-trials."""
    from benchmarks import suite

    step = suite.STEP
    if args.repeat < 1:
        raise ValueError(f"--repeat must be >= 1, got {args.repeat}")
    if args.repeat > suite.MAX_REPEAT:
        raise ValueError(f"--repeat must be at most {suite.MAX_REPEAT} (every round runs every "
                         f"contender once), got {args.repeat}")
    if not (math.isfinite(args.stop_time) and args.stop_time >= step):
        raise ValueError(f"--stop-time must be a finite number >= {step:g} s, got {args.stop_time}")
    if args.stop_time > suite.MAX_STOP_TIME:
        raise ValueError(f"--stop-time must be at most {suite.MAX_STOP_TIME:g} s (python_control "
                         f"takes about 1.3 s of wall time per simulated second), "
                         f"got {args.stop_time}")
    if abs(args.stop_time / step - round(args.stop_time / step)) > 1e-9 * args.stop_time / step:
        raise ValueError(f"--stop-time must be a whole number of {step:g} s steps, "
                         f"got {args.stop_time}")
    if not 0 <= args.ensemble_runs <= suite.MAX_ENSEMBLE_RUNS:
        raise ValueError(f"--ensemble-runs must be within 0 .. {suite.MAX_ENSEMBLE_RUNS}, "
                         f"got {args.ensemble_runs}")
    if not 0 <= args.tune_trials <= suite.MAX_TUNE_TRIALS:
        raise ValueError(f"--tune-trials must be within 0 .. {suite.MAX_TUNE_TRIALS}, "
                         f"got {args.tune_trials}")
    if not 0 <= args.gym_steps <= suite.MAX_GYM_STEPS:
        raise ValueError(f"--gym-steps must be within 0 .. {suite.MAX_GYM_STEPS}, "
                         f"got {args.gym_steps}")


def _parse(args: argparse.Namespace) -> tuple[Path, tuple[str, ...]]:
    """The report's path and the peers, every argument checked (``ValueError``: one line)."""
    from benchmarks.contenders import PEERS
    from benchmarks.suite import SCHEMA

    from ..checks import ConfigError, check_distinct
    from ..results import default_out
    from .inputs import creatable

    _check_bounds(args)
    peers = tuple(p.strip() for p in args.peers.split(",") if p.strip())
    unknown = [p for p in peers if p not in PEERS]
    if unknown or not peers:
        raise ValueError(f"--peers must name peers among {', '.join(PEERS)}, "
                         f"got {args.peers!r}")
    try:
        check_distinct("--peers", list(peers))
        if args.force and args.out is None:
            raise ConfigError("--force", True, f"has no effect without --out (the default "
                                               f"results/{COMMAND}-<timestamp>.json is always new)")
        out = args.out if args.out is not None else default_out(COMMAND, ".json")
        creatable("--out", out, Path(out))
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    _check_out(out, args.force, SCHEMA)
    return out, peers


def main(args: argparse.Namespace) -> int:
    from benchmarks import suite  # on sys.path: configure() put the checkout there
    from fmu import BuildError, build_fmu

    from ..results import write_json
    from . import interrupt
    try:
        out, peers = _parse(args)
    except ValueError as exc:
        print(f"quadcosim {COMMAND}: error: {exc}", file=sys.stderr)
        return 2
    try:
        build_fmu()
    except BuildError as exc:
        print(f"quadcosim {COMMAND}: cannot build the FMU: {' '.join(str(exc).split())}",
              file=sys.stderr)
        return 1
    interrupt.stage("measuring (the report is written at the end)")
    report = suite.measure(args.stop_time, args.repeat, peers,
                           progress=lambda line: print(line, file=sys.stderr, flush=True),
                           engine=args.engine, ensemble_runs=args.ensemble_runs,
                           tune_trials=args.tune_trials, gym_steps=args.gym_steps)
    print(suite.render(report))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(out, report)
    except OSError as exc:  # the path was checked first; the disk may still fill up
        print(f"quadcosim {COMMAND}: error: cannot write the report {out}: {exc.strerror} "
              "(the table above has its figures)", file=sys.stderr)
        return 1
    print(f"\nreport: {out}")
    return 0 if report["complete"] else 1
