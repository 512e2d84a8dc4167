"""``quadcosim run``: co-simulate one preset in one scenario.

    quadcosim run --preset fuzzy --scenario disturbed [--config FILE] [--out DIR] [--force]

Writes ``DIR/<preset>-<scenario>.csv`` (``.partial.csv`` if the run stopped
early), ``DIR/summary.json`` and, unless ``--no-plots``, the trajectory and
error figures. Exit status: 0 success, 2 bad input, 1 a failed run (stopped
early, or diverged: ``cosim.simulation.divergence``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .config import ConfigError, check_preset, check_scenario, load_config
from .results import (OutputDir, OutputError, csv_name, default_out, run_summary, versions,
                      write_csv, write_json)

__all__ = ["configure", "main", "fail", "add_common_arguments", "resolve_fmu", "FMUBuildFailed"]


def fail(command: str, message: str, status: int) -> int:
    print(f"quadcosim {command}: error: {message}", file=sys.stderr)
    return status


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="TOML configuration (default: the built-in paper setup)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default: results/<command>-<timestamp>); "
                             "an existing non-empty folder is refused unless --force")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing output folder (after the new one is complete)")
    parser.add_argument("--fmu", metavar="FILE", default=None,
                        help="use this Quadcopter.fmu instead of building one")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", required=True, metavar="NAME",
                        help="controller preset: fuzzy, pd, pd_error_rate, fixed_mid, fuzzy_velocity")
    parser.add_argument("--scenario", required=True, metavar="NAME", help="ideal or disturbed")
    add_common_arguments(parser)


class FMUBuildFailed(RuntimeError):
    """``fmu.build_fmu()`` failed (no compiler, a compile error); one line."""


def resolve_fmu(path: str | None) -> Path:
    """``--fmu FILE``, or the FMU built if needed (``FMUBuildFailed`` if it cannot be)."""
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError("--fmu", path, "file not found")
        return p
    from fmu import BuildError, build_fmu
    try:
        return build_fmu()
    except BuildError as exc:
        raise FMUBuildFailed(f"cannot build the FMU: {' '.join(str(exc).split())}") from None


def report_partial(command: str, label: str, result) -> None:
    """One line on stderr for a run that did not complete (stopped early or diverged)."""
    err = result.error or {}
    log = err.get("fmu_log") or []
    if result.status == "diverged":
        print(f"quadcosim {command}: {label} {err.get('message', 'diverged')} "
              "(all rows kept in the .diverged.csv)", file=sys.stderr)
        return
    print(f"quadcosim {command}: {label} stopped at t = {err.get('time', float('nan')):.6g} s: "
          f"{err.get('message', '?')}", file=sys.stderr)
    for line in log[-5:]:
        print(f"    FMU: {line}", file=sys.stderr)


def main(args: argparse.Namespace) -> int:
    from .master import tty_progress
    from .simulation import simulate

    try:
        cfg = load_config(args.config, "--config")
        check_preset(args.preset, "--preset")
        check_scenario(args.scenario, "--scenario")
        out = OutputDir(args.out or default_out("run"), force=args.force)
        fmu_path = resolve_fmu(args.fmu)
    except (ConfigError, OutputError) as exc:
        return fail("run", str(exc), 2)
    except FMUBuildFailed as exc:
        return fail("run", str(exc), 1)

    label = f"{args.preset}/{args.scenario}"
    result = simulate(cfg, args.preset, args.scenario, fmu_path=fmu_path,
                      progress=tty_progress(label))
    with out:
        stem = f"{args.preset}-{args.scenario}"
        csv = write_csv(out.tmp / csv_name(result, stem), result)
        summary: dict[str, Any] = {
            "command": "run",
            "status": result.status,
            "results": {args.scenario: {args.preset: {**run_summary(result), "csv": csv.name}}},
            "fmu": str(fmu_path),
            "versions": versions(),
            "config": cfg.to_dict(),
        }
        if result.error is not None:
            summary["error"] = result.error
        write_json(out.tmp / "summary.json", summary)
        if not args.no_plots and len(result.data) > 1:
            from .plots import run_figures
            run_figures({args.scenario: {args.preset: result}}, out.tmp)
    r = result.rmse()
    print(f"{label}: RMSE x = {r['x']:.4f} m, y = {r['y']:.4f} m, z = {r['z']:.4f} m "
          f"({result.meta['wall_time']:.2f} s wall); results in {out.path}")
    if not result.complete:
        report_partial("run", label, result)
        return 1
    return 0
