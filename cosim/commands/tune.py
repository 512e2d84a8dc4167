"""``quadcosim tune``: tune the controller structures on equal terms (optuna, Dask).

    quadcosim tune [--config SPEC] [--structure NAME ...] [--budget N] [--out DIR]
                   [--storage URL] [--study NAME] [--scheduler ADDRESS | --workers K]
                   [--include-inner] [--rules]

``SPEC`` is a tune spec (``cosim.tuning.spec``: a configuration with
``[tune]``, ``[tune.train]`` and ``[tune.test]``; default: the built-in
one). Each structure is tuned with the same budget on the training set,
then the tuned and published parameters run the training and the held-out
test sets; ``DIR`` gets ``best.toml``, ``summary.json``, ``report.md`` and
``history.png`` (docs/tuning.md). Running the same command again continues
the studies. Exit status 0, 2 bad input, 130/143 interrupted (every
finished trial kept).
"""
from __future__ import annotations

import argparse
import sys

from ..checks import ConfigError
from . import inputs, interrupt
from .common import add_cluster_arguments, add_engine_argument, check_cluster

__all__ = ["configure", "main"]

DEFAULT_OUT = "results/tune"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="SPEC", default=None,
                        help="the tune spec (a configuration with [tune]; default: the "
                             "built-in one, docs/tuning.md)")
    parser.add_argument("--structure", metavar="NAME", action="append", default=None,
                        help="a structure to tune: pd, fixed, fuzzy, fuzzy_adaptive (repeat, "
                             "or separate by commas; default: the spec's [tune] structures)")
    parser.add_argument("--budget", type=int, default=None, metavar="N",
                        help="trials per structure (default: the spec's [tune] budget)")
    parser.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                        help=f"output folder; the same folder continues (default: {DEFAULT_OUT})")
    parser.add_argument("--storage", metavar="URL", default=None,
                        help="an optuna storage URL (default: sqlite:///DIR/study.db)")
    parser.add_argument("--study", metavar="NAME", default="quadcosim",
                        help="the studies' name prefix (default: quadcosim)")
    add_cluster_arguments(parser)
    parser.add_argument("--include-inner", action="store_true", default=None,
                        help="also tune the SMC and HSMC gains")
    parser.add_argument("--rules", action="store_true", default=None,
                        help="fuzzy structures: also tune the rule consequents (TPE sampler)")
    parser.add_argument("--fmu", metavar="FILE", default=None,
                        help="use this Quadcopter.fmu instead of building one")
    parser.add_argument("--no-plots", action="store_true", help="skip the figure")
    add_engine_argument(parser)


class _Progress:
    """One rewritten line: trials done of the budget, the best so far, the time left."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr

    def __call__(self, structure: str, done: int, budget: int, study, elapsed: float) -> None:
        best = study.best_trial
        rate = elapsed / done if done else 0.0
        end = "\n" if done >= budget else ""
        print(f"\rtune {structure}: {done}/{budget} trials, best {best.value:.4g} m (trial "
              f"{best.number}), {rate:.2f} s/trial, {(budget - done) * rate:.0f} s left   ",
              end=end, file=self.stream, flush=True)


class _Kept:
    """What an interruption leaves: the finished trials, in the storage."""

    def __init__(self, storage: str):
        self.storage = storage

    def interrupted_text(self) -> str:
        return (f"every finished trial is kept in {self.storage}: run the same command again "
                "to continue")


def _names(given: list[str] | None, spec) -> list[str] | None:
    if given is None:
        return None
    names = [n.strip() for item in given for n in item.split(",")]
    from ..tuning.spec import spec_policies
    from ..tuning.structures import structure
    if not all(names):
        raise ConfigError("--structure", ",".join(given), "an empty structure name")
    for n in names:  # an unknown one, or a policy preset of the spec, is refused naming --structure
        structure(n, policies=spec_policies(spec.given))
    return names


def main(args: argparse.Namespace) -> int:
    from ..tuning.report import format_tables
    from ..tuning.runner import default_storage, tune
    from ..tuning.spec import MAX_BUDGET, load_tune_spec
    from ..tuning.structures import structure
    from ..tuning.study import public_url
    if args.budget is not None:
        inputs.bounded("--budget", args.budget, 1, MAX_BUDGET)
    check_cluster(args)
    from ..ensemble.runner import worker_timeout
    worker_timeout()  # checked whether or not --scheduler uses it
    if not args.study or not args.study.strip():
        raise ConfigError("--study", args.study, "must be a non-empty name")
    spec = load_tune_spec(None if args.config is None
                          else inputs.input_file("--config", args.config))
    names = _names(args.structure, spec)
    if args.rules and all(structure(n, rules=True).continuous
                          for n in names or [s.name for s in spec.structures]):
        raise ConfigError("--rules", True, "tunes the rule consequents of the fuzzy structures "
                                           "(fuzzy, fuzzy_adaptive), and none is tuned")
    spec = spec.with_options(structures=names, budget=args.budget,
                             rules=args.rules, include_inner=args.include_inner)
    out = inputs.out_path("--out", args.out)
    inputs.creatable("--out", args.out, out)
    fmu_path = inputs.fmu(args.fmu, spec.base, scenarios=(spec.scenario,))
    storage = args.storage or default_storage(out)
    interrupt.watch(_Kept(public_url(storage)))
    result = tune(spec, out=out, storage=storage, study=args.study, scheduler=args.scheduler,
                  workers=args.workers, fmu_path=fmu_path, engine=args.engine,
                  figures=not args.no_plots,
                  progress=_Progress() if sys.stderr.isatty() else None,
                  stage=interrupt.stage)
    if not args.no_plots:
        from ..report import write_report_html
        interrupt.stage("writing report.html")
        write_report_html(out, "tune")
    print(format_tables(result.summary))
    print(f"\nthe tuned parameters: {out / 'best.toml'}; report: {out / 'report.md'}"
          + ("" if args.no_plots else f" and {out / 'report.html'}"))
    return 0
