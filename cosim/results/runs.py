"""The recorded signals of a run as files: Parquet (the default of ``run``
and ``compare``) or CSV.

One file per run, one float64 column per signal, every row recorded
(:func:`save_run`: the signals and rows a configuration's ``[output]``
table keeps). The Parquet file
is compressed (each column's bytes split by stream, then zstd: a quarter of
the CSV's size, written twenty times faster) and carries each column's unit
and the run's description in its metadata; both formats read back bit for
bit (:func:`read_run`). A run that stopped early (an FMU error) is written
as ``<stem>.partial.<ext>``, a run that diverged as ``<stem>.diverged.<ext>``.
"""
from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import fingerprint
from ..recorder import SimulationResult
from ..schema import ALL_SIGNALS
from ..signals import unit_of

__all__ = ["FORMATS", "run_file_name", "kept_signals", "save_run", "write_run",
           "write_csv", "write_parquet", "read_run", "read_csv", "read_parquet",
           "is_run_csv", "run_description", "run_summary"]

#: The formats of a run's signals file, by extension.
FORMATS = ("parquet", "csv")


def run_file_name(result: SimulationResult, stem: str, fmt: str = "parquet") -> str:
    """``stem.<fmt>``; ``stem.partial.<fmt>`` (stopped early) or ``stem.diverged.<fmt>``."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    if result.complete:
        return f"{stem}.{fmt}"
    return f"{stem}.diverged.{fmt}" if result.status == "diverged" else f"{stem}.partial.{fmt}"


def kept_signals(result: SimulationResult, signals: list[str]) -> SimulationResult:
    """The run with only the columns of ``signals`` (``[output] signals``:
    ``["all"]`` keeps every one), ``time`` always first, in the run's order; a
    listed signal that this run does not record is left out."""
    if signals == [ALL_SIGNALS]:
        return result
    keep = [0] + [i for i, n in enumerate(result.names) if i and n in signals]
    return SimulationResult(names=[result.names[i] for i in keep], data=result.data[:, keep],
                            status=result.status, error=result.error, meta=result.meta,
                            summary=result.summary)


def save_run(folder: str | Path, result: SimulationResult, stem: str, config: Any,
             fmt: str = "parquet") -> Path:
    """Write a run of ``config`` into ``folder`` as ``stem.<fmt>`` (or
    :func:`run_file_name`'s ``.partial``/``.diverged``), with the signals of
    its ``[output] signals``; a Parquet file's description holds the preset,
    the scenario, the configuration's :func:`cosim.checks.fingerprint` (``config_sha256``),
    the communication step (s) and ``record_every`` (the rows kept: every
    k-th)."""
    description = {"preset": result.meta.get("preset"), "scenario": result.meta.get("scenario"),
                   "config_sha256": fingerprint(config.data), "step": config.step,
                   "record_every": result.meta.get("record_every", 1)}
    path = Path(folder) / run_file_name(result, stem, fmt)
    return write_run(path, kept_signals(result, config["output"]["signals"]), description)


def write_run(path: str | Path, result: SimulationResult,
              description: dict[str, Any] | None = None) -> Path:
    """Write the run's signals to ``path``, in the format its extension names
    (:data:`FORMATS`); ``description`` (JSON-able) goes into a Parquet file's
    metadata."""
    path = Path(path)
    if path.suffix == ".csv":
        return write_csv(path, result)
    if path.suffix == ".parquet":
        return write_parquet(path, result, description)
    raise ValueError(f"{path}: the extension is not one of .{', .'.join(FORMATS)}")


def write_parquet(path: str | Path, result: SimulationResult,
                  description: dict[str, Any] | None = None) -> Path:
    """One float64 column per signal, BYTE_STREAM_SPLIT-encoded and zstd-compressed.

    Each column's field metadata holds its ``unit``; the schema's metadata
    holds ``quadcosim`` (JSON: the run's status, error, and ``description``).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = Path(path)
    # one copy, a signal per row: Arrow takes each row as its column without another
    columns = np.ascontiguousarray(np.asarray(result.data, dtype=np.float64).T)
    fields = [pa.field(n, pa.float64(), metadata={"unit": unit_of(n)}) for n in result.names]
    about = {"status": result.status, "error": result.error, **(description or {})}
    schema = pa.schema(fields, metadata={"quadcosim": json.dumps(about, default=str)})
    # each row's buffer as an Arrow array as it is (pa.array would import pandas: 0.5 s)
    arrays = [pa.Array.from_buffers(pa.float64(), len(c), [None, pa.py_buffer(c)])
              for c in columns]
    table = pa.Table.from_arrays(arrays, schema=schema)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd", use_dictionary=False,
                   use_byte_stream_split=True, write_statistics=False)
    del table, arrays, columns
    pa.default_memory_pool().release_unused()  # the writer's buffers: back to the system
    os.replace(tmp, path)
    return path


def read_run(path: str | Path) -> dict[str, np.ndarray]:
    """The signals of a run file, Parquet or CSV: column name -> array (bit for
    bit what was written); a ``ValueError`` starting with the file's name
    when it cannot be one."""
    path = Path(path)
    if path.suffix == ".parquet":
        return read_parquet(path)
    return read_csv(path)


def read_parquet(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_parquet`: column name -> float64 array."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: " + ("is a folder, not a file" if path.is_dir()
                                        else "file not found"))
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"{path}: not a readable Parquet file ({exc})") from None
    if b"quadcosim" not in (table.schema.metadata or {}):
        raise ValueError(f"{path}: not a quadcosim run (no 'quadcosim' in its metadata)")
    bad = [f.name for f in table.schema if f.type != pa.float64()]
    if bad:
        raise ValueError(f"{path}: column {bad[0]!r} is not float64")
    return {n: table.column(n).to_numpy() for n in table.column_names}


def run_description(path: str | Path) -> dict[str, Any]:
    """The ``quadcosim`` metadata of a Parquet run file, and its columns' units."""
    import pyarrow.parquet as pq
    schema = pq.read_schema(path)
    about = json.loads(schema.metadata[b"quadcosim"])
    about["units"] = {f.name: f.metadata[b"unit"].decode() for f in schema}
    return about


def write_csv(path: str | Path, result: SimulationResult) -> Path:
    """One column per signal; the header is ``name [unit]``; full precision."""
    path = Path(path)
    header = ",".join(f"{n} [{unit_of(n)}]" for n in result.names)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(header + "\n")
        if len(result.data):
            np.savetxt(fh, result.data, delimiter=",", fmt="%.17g")
    os.replace(tmp, path)
    return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv`: column name (without unit) -> array.

    A file that cannot be one is a ``ValueError`` starting with its name and
    naming the cause: the encoding (``cosim.checks.read_text``), no header
    or no rows, a row with another number of values than the header or a
    value that is not a number (its row), a last line without its line end
    (:func:`write_csv` ends every row with one: the file is truncated).
    """
    from ..checks import ConfigError, read_text
    path = Path(path)
    try:
        text = read_text(path, "csv", limit=None)
    except ConfigError as exc:
        raise ValueError(f"{path}: {exc.problem}") from None
    lines = text.split("\n")
    header = lines[0].rstrip("\r").split(",")
    if not lines[0].strip():
        raise ValueError(f"{path}: empty, no header line")
    if len(lines) < 3:
        raise ValueError(f"{path}: a header and no rows")
    if lines[-1] != "":
        raise ValueError(f"{path}: row {len(lines) - 1} (line {len(lines)}) has no line end: "
                         "the file is truncated")
    if not all(_HEADER.match(h) for h in header):
        raise ValueError(f"{path}: line 1 is not the header of a quadcosim CSV (columns "
                         f"'name [unit]'): {lines[0][:60]!r}")
    names = [h.rsplit(" [", 1)[0] for h in header]
    try:
        data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError:
        raise ValueError(f"{path}: {_bad_row(lines, len(header))}") from None
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: {_bad_row(lines, len(header))}")
    return {n: data[:, i] for i, n in enumerate(names)}


_HEADER = re.compile(r"^\S+ \[[^\]]*\]$")


def is_run_csv(path: str | Path) -> bool:
    """Does the file at ``path`` start with the header of :func:`write_csv`
    (columns ``name [unit]``, ``time`` first)? Its rows are not read."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            line = fh.readline(1 << 16)
    except (OSError, UnicodeDecodeError):
        return False
    header = line.rstrip("\r\n").split(",")
    return header[0] == "time [s]" and all(_HEADER.match(h) for h in header)


def _bad_row(lines: list[str], n: int) -> str:
    """What is wrong with the first bad row of a CSV's ``lines`` (header first)."""
    for k, line in enumerate(lines[1:-1], start=1):
        values = line.split(",")
        if len(values) != n:
            return (f"row {k} (line {k + 1}) has {len(values)} values, the header {n} "
                    "(a truncated or edited file?)")
        for j, v in enumerate(values):
            try:
                float(v)
            except ValueError:
                return f"row {k} (line {k + 1}), column {j + 1}: {v.strip()!r} is not a number"
    return "not a CSV of numbers under its header"


def run_summary(result: SimulationResult) -> dict[str, Any]:
    """The JSON-able summary of one run: its figures over every communication
    point (:meth:`SimulationResult.metrics`), ``rows`` those recorded."""
    meta = dict(result.meta)
    out: dict[str, Any] = {
        "status": result.status,
        "preset": meta.pop("preset", None),
        "scenario": meta.pop("scenario", None),
        "rmse": result.rmse(),
        "rows": len(result.data),
        "simulated_time": float(result.time[-1] - result.time[0]) if len(result.data) else 0.0,
    }
    if len(result.data):
        figures = result.metrics()
        out["max_abs_error"] = dict(figures["max_abs_error"])
        if "saturated" in result:
            out["saturated_fraction"] = figures["saturated_steps"] / figures["rows"]
    if result.error is not None:
        out["error"] = result.error
    meta.pop("order", None)
    out["run"] = meta
    return out
