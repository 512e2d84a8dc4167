"""Writing results safely: output folders, CSV, summary.json.

Data safety:

* a run writes into ``DIR.tmp-<pid>`` next to the final folder and renames it
  to ``DIR`` only when everything is written (a crash leaves the temporary
  folder, never a half-written ``DIR``);
* an existing non-empty ``DIR`` is never overwritten silently: it is refused
  with a clear message (exit status 2) unless ``--force`` is given, in which
  case the old folder is removed only after the new one is complete, and
  only if it is a quadcosim output (a ``summary.json``, ``linearization.json``
  or ``surfaces.json`` at its top); any other folder is refused even with
  ``--force``;
* ``--out .`` and ``--out ..`` name the folder they resolve to;
* each file is itself written to a temporary name and renamed (figures
  too: :func:`save_figure`);
* an interrupted or crashed command leaves ``DIR.tmp-<pid>`` marked: its
  half-written ``*.tmp`` files removed, and ``incomplete.json`` listing the
  files in it that are complete (:meth:`OutputDir.abandon`); an empty one is
  removed. The renames of :meth:`OutputDir.commit` are not cut in half by a
  signal (:func:`critical`);
* a run that stopped early (FMU error) still writes its rows, in CSV files
  named ``*.partial.csv``, and ``summary.json`` says ``"status": "partial"``
  with the error's time and message; a run that diverged
  (``cosim.simulation.divergence``) keeps all its rows in ``*.diverged.csv``
  with ``"status": "diverged"``.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import io
import json
import math
import os
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .recorder import SimulationResult
from .signals import unit_of

__all__ = ["OutputError", "OutputDir", "write_csv", "write_json", "read_csv", "default_out",
           "OUTPUT_MARKERS", "looks_like_output", "save_figure", "critical", "INCOMPLETE_MARKER",
           "swap_in", "check_replaceable", "toml_text", "write_toml"]


class OutputError(ValueError):
    """The output folder cannot be used (exists and is not empty, ...)."""


def default_out(command: str, suffix: str = "") -> Path:
    """``results/<command>-<YYYYmmdd-HHMMSS><suffix>``, with ``-2``, ``-3``, ...
    before the suffix when that folder (or file, e.g. ``suffix=".json"``)
    already exists (the default never collides)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{command}-{stamp}"
    path, n = Path("results") / f"{base}{suffix}", 1
    while path.exists() or list(path.parent.glob(f"{path.name}.tmp*")):
        n += 1
        path = path.with_name(f"{base}-{n}{suffix}")
    return path


#: A folder with one of these files at its top was written by quadcosim
#: (run/compare, linearize, fuzzy-surfaces): only such a folder is replaced
#: by ``--force``.
OUTPUT_MARKERS = ("summary.json", "linearization.json", "surfaces.json")


def looks_like_output(path: Path) -> bool:
    """Does ``path`` have a quadcosim output's marker file at its top?"""
    return any((path / name).is_file() for name in OUTPUT_MARKERS)


#: Written into the temporary folder of an output that did not complete.
INCOMPLETE_MARKER = "incomplete.json"


class _Critical:
    """State of :func:`critical`: its depth, and the exception a signal
    handler deferred (``cosim.commands.interrupt`` sets ``pending`` instead
    of raising while ``depth > 0``)."""

    depth = 0
    pending: BaseException | None = None


@contextlib.contextmanager
def critical():
    """A section a signal must not cut in half (the renames of a commit):
    the exception of a signal arriving inside is raised at its end."""
    _Critical.depth += 1
    try:
        yield
    finally:
        _Critical.depth -= 1
        if _Critical.depth == 0 and _Critical.pending is not None:
            exc, _Critical.pending = _Critical.pending, None
            raise exc


class OutputDir:
    """A folder written under a temporary name and renamed when complete.

    ``with OutputDir(path, force) as out: write into out.tmp``; on a clean
    exit (or an explicit ``commit()``) the folder becomes ``path``. On an
    exception (a crash, Ctrl-C) nothing is renamed: what was written stays in
    the temporary folder, whose name says it is incomplete, and ``path`` is
    untouched. (A run stopped by an FMU error is not an exception: its rows
    are written as ``*.partial.csv`` and the folder is committed.)
    """

    def __init__(self, path: str | Path, force: bool = False):
        path = Path(path).expanduser()
        if path.name in ("", ".", ".."):  # "." or "..": name the folder itself
            path = path.resolve()
        if not path.name:
            raise OutputError(f"output folder {path} is a file system root; choose another --out")
        self.path = path
        self.force = force
        check_replaceable(path, force)
        self.tmp = self.path.with_name(f"{self.path.name}.tmp-{os.getpid()}")
        self.committed = False
        #: after :meth:`abandon`: the marked temporary folder, or None (nothing kept)
        self.left: Path | None = None

    def __enter__(self) -> "OutputDir":
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir(parents=True)
        return self

    def commit(self) -> Path:
        with critical():
            return self._commit()

    def _commit(self) -> Path:
        if self.committed:
            return self.path
        swap_in(self.tmp, self.path)
        self.committed = True
        return self.path

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.committed or not self.tmp.exists():
            return
        if exc_type is None:
            self.commit()
            return
        self.abandon(exc)
        if self.left is not None and not isinstance(exc, KeyboardInterrupt):
            # an interruption is reported in one line by the dispatcher
            print(f"incomplete output left in {self.left}", file=sys.stderr)

    def abandon(self, reason: BaseException | str) -> Path | None:
        """Mark the temporary folder of an output that will not complete.

        Half-written files (``*.tmp``, the names every writer here uses
        before its rename) are removed; if nothing is left the folder goes
        too, else ``incomplete.json`` lists the complete files in it and
        the reason. Returns the folder kept, or None.
        """
        for partial in sorted(self.tmp.rglob("*.tmp"), reverse=True):
            if partial.is_file():
                partial.unlink(missing_ok=True)
        complete = sorted(str(p.relative_to(self.tmp)) for p in self.tmp.rglob("*")
                          if p.is_file() and p.name != INCOMPLETE_MARKER)
        if not complete:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.left = None
            return None
        why = reason if isinstance(reason, str) else (str(reason) or type(reason).__name__)
        write_json(self.tmp / INCOMPLETE_MARKER, {
            "status": "incomplete", "reason": why, "final_path": str(self.path),
            "complete_files": complete,
            "note": "every file listed is complete; the others were never written"})
        self.left = self.tmp
        return self.tmp


def check_replaceable(path: Path, force: bool) -> None:
    """Refuse an output folder ``path`` that :func:`swap_in` must not replace:
    a file, a non-empty folder without ``force``, or with it one that is not
    a quadcosim output."""
    if not path.exists():
        return
    if not path.is_dir():
        raise OutputError(f"output path {path} exists and is not a folder")
    if any(path.iterdir()):
        if not force:
            raise OutputError(f"output folder {path} already exists and is not empty; "
                              "choose another --out or pass --force to replace it")
        if not looks_like_output(path):
            raise OutputError(f"output folder {path} is not empty and is not a quadcosim "
                              f"output (no {', '.join(OUTPUT_MARKERS)} at its top); --force "
                              "replaces only quadcosim outputs: choose another --out")


def swap_in(new: Path, path: Path) -> None:
    """Rename the folder ``new`` to ``path``; an existing ``path`` is renamed
    aside first and removed after, so that ``path`` is at no moment half one
    and half the other (call it inside :func:`critical`). An existing empty
    ``path`` (``--out .``: maybe a shell's current folder) is kept and filled."""
    if path.is_dir() and not any(path.iterdir()):
        for entry in new.iterdir():
            os.replace(entry, path / entry.name)
        new.rmdir()
        return
    old = None
    if path.exists():
        old = path.with_name(f"{path.name}.old-{os.getpid()}")
        os.replace(path, old)
    os.replace(new, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _toml_key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            raise ValueError(f"TOML has no value for {v!r} here")
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"TOML has no value for {v!r}")


def toml_text(tables: dict[str, Any], header: str = "") -> str:
    """Nested dicts of TOML values as TOML text: a ``[table]`` per dict that
    holds values, ``header`` lines as comments first (``tomllib`` reads it back
    to the same dicts)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]

    def emit(path: list[str], table: dict[str, Any]) -> None:
        values = {k: v for k, v in table.items() if not isinstance(v, dict)}
        subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if path and (values or not subtables):
            lines.extend(["", "[" + ".".join(map(_toml_key, path)) + "]"])
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values.items())
        for k, v in subtables.items():
            emit([*path, k], v)

    emit([], tables)
    return "\n".join(lines).lstrip("\n") + "\n"


def write_toml(path: str | Path, tables: dict[str, Any], header: str = "") -> Path:
    """:func:`toml_text` written atomically (a temporary name, then renamed)."""
    path = Path(path)
    _atomic_write_text(path, toml_text(tables, header))
    return path


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    path = Path(path)
    _atomic_write_text(path, json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")
    return path


def save_figure(fig, path: str | Path, **kwargs: Any) -> str:
    """``fig.savefig`` under a temporary name, renamed when complete; returns the file name."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    os.replace(tmp, path)
    return path.name


def csv_name(result: SimulationResult, stem: str) -> str:
    """``stem.csv``; ``stem.partial.csv`` (stopped early) or ``stem.diverged.csv``."""
    if result.complete:
        return f"{stem}.csv"
    return f"{stem}.diverged.csv" if result.status == "diverged" else f"{stem}.partial.csv"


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
    from .checks import ConfigError, read_text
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


def versions() -> dict[str, str]:
    """Versions of the pieces that shape the numbers."""
    import platform

    import fmpy
    return {"python": platform.python_version(), "numpy": np.__version__,
            "fmpy": getattr(fmpy, "__version__", "?"), "platform": platform.platform()}


def run_summary(result: SimulationResult) -> dict[str, Any]:
    """The JSON-able summary of one run."""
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
        out["max_abs_error"] = {a: float(np.max(np.abs(e))) for a, e in result.errors().items()}
        if "saturated" in result:
            out["saturated_fraction"] = float(np.mean(result["saturated"] > 0.5))
    if result.error is not None:
        out["error"] = result.error
    meta.pop("order", None)
    out["run"] = meta
    return out
