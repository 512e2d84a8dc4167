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

A resume checks what it resumes before any chunk runs: the marker, a
bounded ``ensemble.json`` with every key of the state, ``runs/`` a folder,
the folder writable, and every chunk file (:meth:`Store.done`: a Parquet
file of this ensemble's columns whose metadata names this ensemble, its FMU
and its own chunk, holding that chunk's runs); a mismatch is a
``ConfigError`` naming the file. The store claims ``DIR`` with the lock file
``DIR.lock`` (``cosim.results.lock_folder``, as every output folder is), so
that two commands never work on one ensemble at once.
"""
from __future__ import annotations

import atexit
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

from ..checks import ConfigError, regular_file
from ..results import MARKER, OutputError, check_replaceable, critical, mark, write_json
from ..results.folders import LOCK_SUFFIX, lock_folder, unlock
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
#: Largest ``ensemble.json`` read (bytes): a spec and its resolution, far below this.
MAX_STATE_BYTES = 16 * 2**20
#: Largest FMU read (bytes), as the commands' ``--fmu`` bound.
MAX_FMU_BYTES = 2**30
#: Largest chunk file read (bytes): ``MAX_CHUNK`` rows are a few MiB.
MAX_CHUNK_BYTES = 2**30
#: The keys of ``ensemble.json`` a resume reads, and their types.
STATE_KEYS = {"format": int, "fingerprint": str, "fmu_sha256": str, "block_fmus": dict,
              "spec": dict, "spec_data": dict, "chunks": int, "runs": int, "force": bool}
#: The key of a chunk file's Parquet metadata: the ensemble, FMU and chunk it belongs to.
CHUNK_META = b"quadcosim_chunk"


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
        self.lock: Path | None = None
        if resume:
            if not (self.work / STATE).exists():
                if (path / STATE).is_file() and (path / "runs.parquet").is_file():
                    self.committed = True  # already complete: nothing to resume
                    return
                raise ConfigError("--resume", str(path), f"no unfinished ensemble there (no "
                                                         f"{self.work.name}/{STATE})")
        # claimed before the checks, so that another command on it is named as such;
        # a new folder whose parent is not there yet is claimed when made (start)
        if resume or path.parent.is_dir():
            self.claim()
        try:
            if resume:
                self._check_resumable()
                return
            if self.work.exists():
                raise OutputError(f"{self.work} holds an unfinished ensemble: continue it with "
                                  f"--resume {path}, or remove that folder")
            check_replaceable(path, force)
        except BaseException:
            self.release()
            raise

    def claim(self) -> None:
        """Claim ``path`` for this process with ``DIR.lock`` until :meth:`release`
        (``cosim.results.lock_folder``: a live other command's claim is an
        ``OutputError`` naming its process)."""
        if self.lock is None:
            try:
                self.lock = lock_folder(self.path)
            except OSError as exc:  # (another command's claim is an OutputError)
                lock = self.path.with_name(self.path.name + LOCK_SUFFIX)
                raise ConfigError("--resume" if self.resume else "--out", str(self.path),
                                  f"{lock} cannot be made ({exc.strerror}): the folder "
                                  f"{self.path.parent} cannot be written") from None
            atexit.register(self.release)

    def release(self) -> None:
        """Give up the claim (safe to call twice)."""
        if self.lock is not None:
            unlock(self.lock)
            self.lock = None

    def _refuse(self, file: Path, problem: str) -> ConfigError:
        return ConfigError("--resume", str(self.path), f"{file} {problem}")

    def _check_resumable(self) -> None:
        """What a resume needs, before any chunk runs (module docstring); the
        state is read and checked by :meth:`state`."""
        if not (self.work / MARKER).is_file():
            raise self._refuse(self.work, f"is not a quadcosim ensemble folder (no {MARKER} at "
                                          "its top)")
        self.state()
        runs = self.work / "runs"
        if not runs.is_dir():
            raise self._refuse(runs, "is not a folder (the chunks' files are kept there): the "
                                     "folder was changed; start a new ensemble"
                               if runs.exists() else "is missing (the chunks' files are kept "
                                                     "there): start a new ensemble")
        for folder in (self.work, runs):
            try:
                os.rmdir(tempfile.mkdtemp(prefix=".quadcosim-check-", dir=folder))
            except OSError as exc:
                raise self._refuse(folder, f"cannot be written ({exc.strerror}): the chunks "
                                           "still to run could not be kept") from None

    def state(self) -> dict[str, Any]:
        """The ``ensemble.json`` of this ensemble: a regular file of at most
        :data:`MAX_STATE_BYTES`, JSON, an object with every key of
        :data:`STATE_KEYS` of its type (else a ``ConfigError`` naming it)."""
        file = (self.path if self.committed else self.work) / STATE
        try:
            regular_file(file, "--resume", MAX_STATE_BYTES, "the state of an ensemble")
        except ConfigError as exc:
            raise self._refuse(file, exc.problem) from None
        try:
            state = json.loads(file.read_text(encoding="utf-8"))
        except (ValueError, OSError) as exc:  # UnicodeDecodeError, JSONDecodeError
            raise self._refuse(file, f"cannot be read as JSON ({exc}): the folder was "
                                     "changed; start a new ensemble") from None
        if not isinstance(state, dict):
            raise self._refuse(file, f"is not a JSON object (a {type(state).__name__})")
        for key, kind in STATE_KEYS.items():
            if not isinstance(state.get(key), kind) or isinstance(state.get(key), bool) != (
                    kind is bool):
                raise self._refuse(file, f"has no {key!r} {kind.__name__}: the folder was "
                                         "changed; start a new ensemble")
        if state["format"] != FORMAT:
            raise self._refuse(file, f"is of format {state['format']}, not {FORMAT}: written "
                                     "by another quadcosim version; start a new ensemble")
        return state

    def start(self, state: dict[str, Any], fmu_path: Path) -> None:
        """Make the working folder: the state, the FMU, ``runs/``."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.claim()
        (self.work / "runs").mkdir(parents=True)
        self.left = self.work
        mark(self.work, "ensemble")
        tmp = self.work / "Quadcopter.fmu.tmp"
        shutil.copyfile(fmu_path, tmp)
        os.replace(tmp, self.work / "Quadcopter.fmu")
        write_json(self.work / STATE, {"format": FORMAT, **state})

    def discard(self) -> None:
        """Remove the working folder this call made, if no chunk is in it yet
        (a refusal after :meth:`start`, e.g. a local cluster that cannot
        start, leaves nothing behind)."""
        if not self.resume and self.left is not None and not any((self.work / "runs").iterdir()):
            shutil.rmtree(self.work, ignore_errors=True)
            self.left = None

    @property
    def fmu(self) -> Path:
        return (self.path if self.committed else self.work) / "Quadcopter.fmu"

    def chunk_file(self, index: int) -> Path:
        return self.work / "runs" / f"chunk-{index:05d}.parquet"

    def done(self, plan: list[tuple[str, str, int, int]], varied: dict[str, str],
             owner: dict[str, str]) -> set[int]:
        """The chunks of ``plan`` with a file, each checked (:meth:`_check_chunk`)
        against this ensemble's columns (``varied``: as for :func:`table_of`) and
        ``owner`` (``fingerprint`` and ``fmu_sha256``); a chunk file that is not
        one of them is a ``ConfigError`` naming it, before any chunk runs."""
        schema = table_of([], varied).schema
        out = set()
        for i, task in enumerate(plan):
            path = self.chunk_file(i)
            if os.path.lexists(path):
                self._check_chunk(path, i, task, schema, owner)
                out.add(i)
        return out

    def _check_chunk(self, path: Path, index: int, task: tuple[str, str, int, int], schema,
                     owner: dict[str, str]) -> None:
        """``path`` is chunk ``index`` of this ensemble: a Parquet file of
        ``schema`` whose metadata is ``owner`` and the index, with the rows of
        ``task`` (so that a copy of another chunk is found)."""
        import pyarrow.parquet as pq
        try:
            regular_file(path, "--resume", MAX_CHUNK_BYTES, "a chunk of runs")
            meta = pq.read_schema(path)
            if meta.remove_metadata().equals(schema):
                keys = pq.read_table(path, columns=["sample", "preset", "scenario"])
        except ConfigError as exc:
            raise self._refuse(path, exc.problem) from None
        except Exception as exc:  # noqa: BLE001 - pyarrow's errors: not a Parquet file
            raise self._refuse(path, f"is not a Parquet chunk file ({type(exc).__name__}: "
                                     f"{' '.join(str(exc).split())[:120]})") from None
        if not meta.remove_metadata().equals(schema):
            raise self._refuse(path, "has other columns than this ensemble's chunks (another "
                                     "ensemble's, or not quadcosim's)")
        try:
            written = json.loads((meta.metadata or {})[CHUNK_META])
        except (KeyError, ValueError):
            written = None
        if not isinstance(written, dict) or any(written.get(k) != v for k, v in owner.items()):
            raise self._refuse(path, f"was not written by this ensemble (its metadata does not "
                                     f"name this ensemble's fingerprint and FMU, those of {STATE})")
        scenario, preset, a, b = task
        if (written.get("chunk") != index or keys["sample"].to_pylist() != list(range(a, b))
                or set(keys["preset"].to_pylist()) != {preset}
                or set(keys["scenario"].to_pylist()) != {scenario}):
            raise self._refuse(path, f"does not hold the runs of chunk {index} (samples {a} .. "
                                     f"{b - 1}, {preset} in {scenario}): a copy of another "
                                     f"chunk? Remove it to run the chunk again")

    def write_chunk(self, index: int, table, owner: dict[str, str]) -> None:
        """Chunk ``index``'s table, its metadata naming ``owner`` (the
        ensemble's fingerprint and FMU) and the chunk."""
        import pyarrow.parquet as pq
        path = self.chunk_file(index)
        tmp = path.with_name(path.name + ".tmp")
        table = table.replace_schema_metadata({CHUNK_META: json.dumps({**owner, "chunk": index})})
        with critical():  # a signal waits for the rename: no half-written chunk is left
            pq.write_table(table, tmp)
            os.replace(tmp, path)

    def read_chunks(self, n: int):
        """Every chunk's table, in the plan's order, as one Table (without
        the chunks' metadata)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        return pa.concat_tables([pq.read_table(self.chunk_file(i)).replace_schema_metadata(None)
                                 for i in range(n)])

    def commit(self) -> Path:
        """``DIR.partial`` becomes ``DIR`` (an old ``DIR`` removed after: with
        ``force`` a quadcosim output only, checked again now)."""
        from ..results import swap_in
        with critical():
            check_replaceable(self.path, self.force)  # a folder that appeared meanwhile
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
