"""``quadcosim export-ssp``: the whole loop as an SSP 1.0 archive.

    quadcosim export-ssp --preset P [--scenario S] --out loop.ssp [--fmi-version {2,3}]
                         [--precision double|float] [--ticks N] [--config FILE] [--force]

Writes the archive of :func:`cosim.ccode.ssp.export_ssp` (SystemStructure.ssd,
the plant, controller and scenario FMUs under ``resources/``, the plant's
parameters as ``resources/plant.ssv``) and prints its path; libcosim and
fmpy run it (docs/ssp.md), at the communication step / ``--ticks``. An existing ``--out`` is refused unless
``--force``. Exit status: 0 written, 2 bad input, 1 a failed FMU build.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ...checks import ConfigError
from ...schema import check_preset, check_scenario
from .. import inputs

__all__ = ["configure", "main"]

#: Most ticks per communication step (the archive's steps: 1000 at the 1 ms step is 1 us).
MAX_TICKS = 1000


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", required=True, metavar="P", help="the controllers' preset")
    parser.add_argument("--scenario", default="ideal", metavar="S",
                        help="the scenario (default: ideal)")
    parser.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write")
    parser.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                        help="the FMUs' FMI version (default: 2, what libcosim and fmpy's "
                             "SSP runner take)")
    parser.add_argument("--precision", choices=("double", "float"), default="double",
                        help="the controller's generated C (default: double)")
    parser.add_argument("--ticks", type=int, default=10, metavar="N",
                        help="the archive's step is the communication step / N, the FMUs "
                             "sampling at their own periods: the other tool's one-step delay "
                             "is that much shorter (default: 10; 1 to 1000)")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="the configuration (default: the built-in one)")
    parser.add_argument("--force", action="store_true", help="replace an existing archive")


def main(args: argparse.Namespace) -> int:
    from fmu.build import BuildError

    from ...ccode.ssp import export_ssp
    cfg = inputs.config(args.config)
    preset = check_preset(args.preset, "--preset")
    scenario = check_scenario(args.scenario, "--scenario")
    out = Path(args.out).expanduser()
    if out.suffix != ".ssp":
        raise ConfigError("--out", args.out, "must name a .ssp file")
    inputs.creatable("--out", args.out, out)  # first: a name too long cannot even be looked at
    if out.is_dir():
        raise ConfigError("--out", args.out, "is a folder; give a file name")
    if out.exists() and not args.force:
        raise ConfigError("--out", args.out, "exists; --force replaces it")
    ticks = inputs.bounded("--ticks", args.ticks, 1, MAX_TICKS)
    try:
        path = export_ssp(preset, scenario, out, args.fmi_version, cfg, args.precision, ticks)
    except BuildError as exc:
        raise inputs.FMUBuildFailed(f"cannot build the FMUs: {' '.join(str(exc).split())}"
                                    ) from None
    print(path)
    return 0
