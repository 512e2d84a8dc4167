"""``quadcosim run``: co-simulate one preset in one scenario.

    quadcosim run --preset fuzzy --scenario disturbed [--config FILE] [--out DIR] [--force]
                  [--format parquet|csv]

Writes ``DIR/<preset>-<scenario>.parquet`` (``.csv`` with ``--format csv``;
``.partial.parquet`` if the run stopped early, ``.diverged.parquet`` if it
diverged: the signals and rows of the configuration's ``[output]`` table),
``DIR/summary.json`` and, unless ``--no-plots``, the trajectory and error
figures. Exit status: 0 success, 2 bad input, 1 a failed run (stopped
early, or diverged: ``cosim.simulation.divergence``).
"""
from __future__ import annotations

import argparse
from functools import partial
from typing import Any

from ..schema import check_preset, check_scenario
from ..checks import fingerprint
from ..results import run_summary, save_run, versions, write_json
from . import inputs, interrupt
from .common import add_common_arguments, add_format_argument, report_partial

__all__ = ["configure", "main"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", required=True, metavar="NAME",
                        help="controller preset: fuzzy, pd, pd_error_rate, fixed_mid, fuzzy_velocity")
    parser.add_argument("--scenario", required=True, metavar="NAME",
                        help="ideal, disturbed (the paper's), wind or realistic (docs/cosim.md)")
    add_common_arguments(parser)
    add_format_argument(parser)
    parser.add_argument("--isolate", action="store_true",
                        help="run in a child process: an FMU that crashes mid-run, or makes "
                             "no progress within $QUADCOSIM_RUN_TIMEOUT (600 s), leaves a "
                             "partial run (cosim/fmi/isolation.py)")


def main(args: argparse.Namespace) -> int:
    from ..master import tty_progress
    from ..simulation import simulate

    cfg = inputs.config(args.config)
    check_preset(args.preset, "--preset", cfg["presets"])
    check_scenario(args.scenario, "--scenario")
    out = inputs.output_folder("run", args.out, args.force,
                               {"--config": args.config, "--fmu": args.fmu})
    fmu_path = inputs.fmu(args.fmu, cfg, scenarios=(args.scenario,))

    label = f"{args.preset}/{args.scenario}"
    interrupt.stage(f"simulating {label}")
    run = simulate
    if args.isolate:
        from ..ensemble.runner import run_timeout
        from ..fmi.isolation import run_isolated
        run = partial(run_isolated, simulate, timeout=run_timeout())
    result = run(cfg, preset=args.preset, scenario=args.scenario, fmu_path=fmu_path,
                 progress=tty_progress(label), engine=args.engine,
                 record_every=cfg["output"]["record_every"])
    interrupt.stage("writing the results")
    with out:
        write_run_folder(out.tmp, cfg, result, args, fmu_path, "run", result.meta["engine"])
    r = result.rmse()
    print(f"{label}: RMSE x = {r['x']:.4f} m, y = {r['y']:.4f} m, z = {r['z']:.4f} m "
          f"({result.meta['wall_time']:.2f} s wall); results in {out.path}")
    if not result.complete:
        report_partial("run", label, result)
        return 1
    return 0


def write_run_folder(folder, cfg, result, args: argparse.Namespace, fmu_path, command: str,
                     engine: str, **extra: Any) -> None:
    """A run's files in ``folder``: its signals file (``args.format``),
    ``summary.json`` (``extra`` added after the results) and, unless
    ``args.no_plots``, its figures and ``report.html``; ``quadcosim pil``
    writes the same."""
    file = save_run(folder, result, f"{args.preset}-{args.scenario}", cfg, args.format)
    summary: dict[str, Any] = {
        "command": command,
        "status": result.status,
        "engine": engine,
        "results": {args.scenario: {args.preset: {**run_summary(result), "file": file.name}}},
        **extra,
        "fmu": str(fmu_path),
        "versions": versions(),
        "config": cfg.to_dict(),
        "config_sha256": fingerprint(cfg.data),
    }
    if result.error is not None:
        summary["error"] = result.error
    write_json(folder / "summary.json", summary)
    if not args.no_plots and len(result.data) > 1:
        from ..experiment.figures import run_figures
        from ..report import write_report_html
        run_figures({args.scenario: {args.preset: result}}, folder)
        write_report_html(folder, "run")
