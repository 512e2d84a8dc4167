"""``quadcosim build-fmu``: the plant, a preset's controllers or a scenario's sources as an FMU.

    quadcosim build-fmu [--out DIR] [--fmi-version {2,3}] [--sanitize]
    quadcosim build-fmu --controller PRESET [--scenario S] [--precision double|float]
                        [--out DIR] [--fmi-version {2,3}] [--config FILE]
    quadcosim build-fmu --scenario-fmu S [--precision double|float] [--out DIR]
                        [--fmi-version {2,3}] [--config FILE]

Without ``--controller`` or ``--scenario-fmu`` it is :mod:`fmu.build`'s
command (``Quadcopter.fmu``). ``--controller`` builds ``Controller_<preset>.fmu``
(:func:`cosim.ccode.fmus.build_controller_fmu`), ``--scenario-fmu`` builds
``Scenario_<scenario>.fmu`` (:func:`cosim.ccode.fmus.build_scenario_fmu`).
Prints the FMU's path. Exit status: 0 built, 2 bad input, 1 a failed build.
"""
from __future__ import annotations

import argparse

from fmu import build as plant_build

from ...checks import ConfigError
from ...schema import check_preset, check_scenario
from .. import inputs

__all__ = ["configure", "main"]


def configure(parser: argparse.ArgumentParser) -> None:
    plant_build.configure(parser)
    parser.add_argument("--controller", metavar="PRESET", default=None,
                        help="build Controller_<PRESET>.fmu, the preset's controllers")
    parser.add_argument("--scenario", metavar="S", default=None,
                        help="with --controller: the scenario whose model copy the "
                             "controllers use (default: ideal)")
    parser.add_argument("--scenario-fmu", metavar="S", default=None,
                        help="build Scenario_<S>.fmu, the scenario's sources")
    parser.add_argument("--precision", choices=("double", "float"), default=None,
                        help="the generated C's floating point (default: double)")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="the configuration (default: the built-in one)")


def _checked(args: argparse.Namespace) -> None:
    """Flags that need another, or exclude one, as a ConfigError."""
    law = args.controller is not None or args.scenario_fmu is not None
    if args.controller is not None and args.scenario_fmu is not None:
        raise ConfigError("--scenario-fmu", args.scenario_fmu, "builds another FMU than "
                                                                "--controller; give one")
    if args.scenario is not None and args.controller is None:
        raise ConfigError("--scenario", args.scenario, "needs --controller (the scenario FMU "
                                                       "is --scenario-fmu)")
    for flag, value in (("--precision", args.precision), ("--config", args.config)):
        if value is not None and not law:
            raise ConfigError(flag, value, "needs --controller or --scenario-fmu")
    if args.sanitize and law:
        raise ConfigError("--sanitize", "true", "builds the plant only")
    if args.out is not None:
        out = inputs.out_path("--out", args.out)
        inputs.creatable("--out", args.out, out)  # a name too long: one line, before stat()
        if out.exists() and not out.is_dir():
            raise ConfigError("--out", str(args.out), "is a file, not a folder")


def main(args: argparse.Namespace) -> int:
    _checked(args)
    if args.controller is None and args.scenario_fmu is None:
        return plant_build.main(args)
    from fmu.build import BuildError

    from ...ccode.fmus import build_controller_fmu, build_scenario_fmu
    cfg = inputs.config(args.config)
    precision = args.precision or "double"
    try:
        if args.controller is not None:
            path = build_controller_fmu(check_preset(args.controller, "--controller"),
                                        check_scenario(args.scenario or "ideal", "--scenario"),
                                        args.fmi_version, precision, args.out, cfg)
        else:
            path = build_scenario_fmu(check_scenario(args.scenario_fmu, "--scenario-fmu"),
                                      args.fmi_version, precision, args.out, cfg)
    except BuildError as exc:
        raise inputs.FMUBuildFailed(f"cannot build the FMU: {' '.join(str(exc).split())}"
                                    ) from None
    print(path)
    return 0
