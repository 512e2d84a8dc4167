"""The results store of an ensemble: a folder that survives interruption.

An ensemble with an output folder ``DIR`` works in ``DIR.partial/``::

    ensemble.json        the spec, its fingerprint, the FMU's SHA-256, the chunk plan
    Quadcopter.fmu       the FMU every run used (a resumed ensemble uses it too)
    runs/chunk-00012.parquet   one file per finished chunk, written at once

and when every chunk is done it writes ``runs.parquet`` (every row, in the
plan's order), ``summary.json``, ``report.md`` and the figures there, then
renames ``DIR.partial`` to ``DIR`` (an old ``DIR`` is replaced, with
``--force``, only then). Every file is written under a temporary name and
renamed. ``--resume DIR`` (or ``DIR.partial``) continues: the chunks with a
file are not run again, so the final table equals an uninterrupted one
(the ``wall_s`` column aside: it is measured).
"""
from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any, Sequence

from ..checks import ConfigError
from ..results import OutputError, check_replaceable, critical, mark, write_json
from .statistics import METRICS

__all__ = ["Store", "table_of", "COLUMNS", "METRIC_COLUMNS", "chunk_plan", "PARTIAL"]

#: The figures of every run, after the sample's keys.
METRIC_COLUMNS = (*METRICS, "divergence_time")
#: The columns of ``runs.parquet`` (the varied keys come after ``scenario``).
COLUMNS = ("sample", "preset", "scenario", *METRIC_COLUMNS, "status", "message", "wall_s",
           "engine")
#: The suffix of the folder an ensemble works in.
PARTIAL = ".partial"
STATE = "ensemble.json"
FORMAT = 1


def chunk_plan(runs: int, presets: Sequence[str], scenarios: Sequence[str],
               chunk_size: int) -> list[tuple[str, str, int, int]]:
    """The tasks: ``(scenario, preset, first sample, end sample)``; the sample
    ranges outermost, so that the presets of a sample finish together."""
    return [(s, p, a, min(a + chunk_size, runs)) for a in range(0, runs, chunk_size)
            for s in scenarios for p in presets]


def _arrow_type(kind: str):
    import pyarrow as pa
    return {"number": pa.float64(), "integer": pa.int64(), "string": pa.string(),
            "boolean": pa.bool_()}.get(kind, pa.string())


def table_of(rows: list[dict[str, Any]], varied: dict[str, str]):
    """The rows as a pyarrow Table of :data:`COLUMNS`, the varied keys
    (``{key: configuration type}``) after ``scenario``. A list value (e.g. a
    ``choice`` of centres) is stored as its JSON text; a figure a failed run
    lacks is NaN."""
    import pyarrow as pa
    columns: dict[str, Any] = {}
    types = {"sample": pa.int64(), "preset": pa.string(), "scenario": pa.string(),
             **{k: _arrow_type(t) for k, t in varied.items()},
             **{m: pa.float64() for m in METRIC_COLUMNS},
             "status": pa.string(), "message": pa.string(), "wall_s": pa.float64(),
             "engine": pa.string()}
    for name, typ in types.items():
        values = [r.get(name) for r in rows]
        if typ == pa.float64():
            values = [math.nan if v is None else float(v) for v in values]
        elif name in varied and typ == pa.string() and varied[name] != "string":
            values = [json.dumps(v) for v in values]
        elif name == "message":
            values = ["" if v is None else str(v) for v in values]
        columns[name] = pa.array(values, type=typ)
    return pa.table(columns)


class Store:
    """The folder of one ensemble (module docstring).

    Has the attributes ``cosim.commands.interrupt`` reports on: ``path`` (the
    final folder), ``committed``, ``left`` (the working folder kept).
    """

    def __init__(self, path: str | Path, force: bool = False, resume: bool = False):
        path = Path(path).expanduser()
        if path.name.endswith(PARTIAL) and resume:
            path = path.with_name(path.name[: -len(PARTIAL)])
        if path.name in ("", ".", ".."):
            path = path.resolve()
        self.path = path
        self.work = path.with_name(path.name + PARTIAL)
        self.force = force
        self.resume = resume
        self.committed = False
        self.left: Path | None = None
        if resume:
            if not (self.work / STATE).is_file():
                if (path / STATE).is_file() and (path / "runs.parquet").is_file():
                    self.committed = True  # already complete: nothing to resume
                    return
                raise ConfigError("--resume", str(path), f"no unfinished ensemble there (no "
                                                         f"{self.work.name}/{STATE})")
            return
        if self.work.exists():
            raise OutputError(f"{self.work} holds an unfinished ensemble: continue it with "
                              f"--resume {path}, or remove that folder")
        check_replaceable(path, force)

    def state(self) -> dict[str, Any]:
        """The ``ensemble.json`` of this ensemble."""
        folder = self.path if self.committed else self.work
        return json.loads((folder / STATE).read_text(encoding="utf-8"))

    def start(self, state: dict[str, Any], fmu_path: Path) -> None:
        """Make the working folder: the state, the FMU, ``runs/``."""
        (self.work / "runs").mkdir(parents=True)
        self.left = self.work
        mark(self.work, "ensemble")
        tmp = self.work / "Quadcopter.fmu.tmp"
        shutil.copyfile(fmu_path, tmp)
        os.replace(tmp, self.work / "Quadcopter.fmu")
        write_json(self.work / STATE, {"format": FORMAT, **state})

    @property
    def fmu(self) -> Path:
        return (self.path if self.committed else self.work) / "Quadcopter.fmu"

    def chunk_file(self, index: int) -> Path:
        return self.work / "runs" / f"chunk-{index:05d}.parquet"

    def done(self, plan: list[tuple[str, str, int, int]]) -> set[int]:
        """The chunks of ``plan`` with a complete file."""
        import pyarrow.parquet as pq
        out = set()
        for i, (_, _, a, b) in enumerate(plan):
            path = self.chunk_file(i)
            if path.is_file():
                try:
                    rows = pq.read_metadata(path).num_rows
                except Exception:  # noqa: BLE001 - unreadable: run the chunk again
                    continue
                if rows == b - a:
                    out.add(i)
        return out

    def write_chunk(self, index: int, table) -> None:
        import pyarrow.parquet as pq
        path = self.chunk_file(index)
        tmp = path.with_name(path.name + ".tmp")
        with critical():  # a signal waits for the rename: no half-written chunk is left
            pq.write_table(table, tmp)
            os.replace(tmp, path)

    def read_chunks(self, n: int):
        """Every chunk's table, in the plan's order, as one Table."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        return pa.concat_tables([pq.read_table(self.chunk_file(i)) for i in range(n)])

    def commit(self) -> Path:
        """``DIR.partial`` becomes ``DIR`` (an old ``DIR`` removed after)."""
        from ..results import swap_in
        with critical():
            swap_in(self.work, self.path)
            self.committed = True
            self.left = None
        return self.path

    def interrupted_text(self) -> str:
        """What the interruption message says of this store."""
        if self.committed:
            return f"the output in {self.path} is complete"
        if self.left is None:
            return "nothing was written"
        return (f"the finished chunks are kept in {self.left}: continue with quadcosim "
                f"ensemble --resume {self.path}")
