"""``quadcosim export``: a Parquet run as CSV.

    quadcosim export RUN_FILE [--out FILE.csv] [--force]

Reads a run's signals file written by ``quadcosim run`` or ``compare``
(``<preset>-<scenario>.parquet``, ``.partial.parquet``, ``.diverged.parquet``)
and writes the same columns and rows as the CSV that ``--format csv`` would
have written (header ``name [unit]``, 17 significant digits: read back bit
for bit), by default beside it with the extension ``.csv``. An existing
``--out`` is refused unless ``--force``, which replaces only a quadcosim
CSV. Exit status: 0 written, 2 bad input (one line naming the file).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ...checks import ConfigError
from .. import inputs

__all__ = ["configure", "main"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_file", metavar="RUN_FILE",
                        help="a run's Parquet file (quadcosim run or compare)")
    parser.add_argument("--out", metavar="FILE.csv", default=None,
                        help="the CSV to write (default: RUN_FILE with the extension .csv); "
                             "an existing file is refused unless --force")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing CSV written by quadcosim")


def _checked(args: argparse.Namespace) -> tuple[Path, Path]:
    """The run file and the CSV to write, or a ConfigError naming the one refused."""
    from ...results import is_run_csv
    run = inputs.input_file("RUN_FILE", args.run_file, inputs.MAX_RUN_BYTES, "a run file")
    if run.suffix != ".parquet":
        raise ConfigError("RUN_FILE", args.run_file, "not a Parquet run (its name must end in "
                                                     ".parquet)")
    out = Path(args.out).expanduser() if args.out is not None else run.with_suffix(".csv")
    shown = args.out if args.out is not None else str(out)
    if out.suffix != ".csv":
        raise ConfigError("--out", shown, "must name a .csv file")
    inputs.creatable("--out", shown, out)  # first: a name too long cannot even be looked at
    if out.is_dir():
        raise ConfigError("--out", shown, "is a folder; give a file name")
    if out.exists() and not args.force:
        raise ConfigError("--out", shown, "exists; --force replaces it")
    if out.exists() and not is_run_csv(out):
        raise ConfigError("--out", shown, "is not a CSV written by quadcosim; --force "
                                          "replaces only one")
    return run, out


def main(args: argparse.Namespace) -> int:
    from ...recorder import SimulationResult
    from ...results import read_parquet, write_csv
    run, out = _checked(args)
    try:
        columns = read_parquet(run)
    except ValueError as exc:
        raise ConfigError("RUN_FILE", args.run_file, str(exc).removeprefix(f"{run}: ")) from None
    if list(columns)[:1] != ["time"]:
        raise ConfigError("RUN_FILE", args.run_file, "not a run: its first column is not 'time'")
    names = list(columns)
    data = np.column_stack([columns[n] for n in names])
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(out, SimulationResult(names=names, data=data))
    print(out)
    return 0
