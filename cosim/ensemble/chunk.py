"""One task of an ensemble: a chunk of runs of one preset in one scenario.

:func:`run_chunk` is what a Dask worker executes. It receives the FMU's
bytes (no shared file system is assumed: the FMU is written once per
worker process into a temporary folder, checked against its SHA-256), the
base configuration and the chunk's sample points, and runs them with
:func:`cosim.simulation.simulate_many` (the compiled engine, summary
recording). It returns one row per run, never raises for a run: a run that
fails or diverges is a row with its status.

With ``isolate`` (what the Dask workers do) each run is made in a forked
child process of the worker (``cosim.fmi.isolation``, one child per worker
thread, kept from chunk to chunk so that the loops and the FMU are loaded
once): the chunk in one call, and if its child crashes (a signal, ``exit``)
or hangs past the time limit (per run), each of its runs alone in a new
child, so that only the run that crashes fails: a row ``failed`` whose
message starts with :data:`ISOLATED` and names the signal, the exit status
or the limit.
"""
from __future__ import annotations

import atexit
import hashlib
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from .statistics import STATUSES

__all__ = ["run_chunk", "row_of", "prepare_fmu", "ISOLATED"]

_FMUS: dict[str, Path] = {}  # digest -> the FMU written in this process
_CONFIGS: dict[str, Any] = {}  # the base configurations checked in this process
_LOCAL = threading.local()  # each thread's isolated child (cosim.fmi.isolation.Isolated)
#: How the message of a run whose isolated process crashed or hung begins.
ISOLATED = "isolated run "


def _base_config(base: dict[str, Any], config_from_dict) -> Any:
    """The checked Config of ``base``, once per process (the check builds every
    preset's controller blocks)."""
    key = repr(base)
    cfg = _CONFIGS.get(key)  # read once: another thread may replace the entry
    if cfg is None:
        cfg = config_from_dict(base)
        _CONFIGS.clear()
        _CONFIGS[key] = cfg
    return cfg


def prepare_fmu(blob: bytes, digest: str, name: str = "Quadcopter.fmu") -> Path:
    """The FMU ``blob`` as a file ``name`` of this process (written once per
    digest: threads running chunks call this first, once)."""
    path = _FMUS.get(digest)
    if path is not None and path.is_file():
        return path
    got = hashlib.sha256(blob).hexdigest()
    if got != digest:
        raise ValueError(f"the FMU received has SHA-256 {got}, not {digest}: damaged on the way")
    folder = Path(tempfile.mkdtemp(prefix="quadcosim-ensemble-fmu-"))
    atexit.register(shutil.rmtree, folder, True)
    path = folder / name
    path.write_bytes(blob)
    _FMUS[digest] = path
    return path


def row_of(run: dict[str, Any], sample: int, preset: str, scenario: str,
           values: dict[str, Any]) -> dict[str, Any]:
    """A run of ``simulate_many`` as a row of the ensemble's table."""
    row = {"sample": sample, "preset": preset, "scenario": scenario, **values}
    row.update({k: v for k, v in run.items() if k != "run"})
    if row["status"] not in STATUSES:  # "partial": the FMU or a block stopped the run
        row["status"] = "failed"
    return row


def run_chunk(fmu_blob: bytes, fmu_digest: str, base: dict[str, Any], preset: str,
              scenario: str, samples: list[tuple[int, dict[str, Any]]],
              engine: str = "auto",
              blocks: dict[str, tuple[bytes, str]] | None = None,
              isolate: float | None = None) -> list[dict[str, Any]]:
    """Run the sample points ``samples`` (``(index, {key: value})``) of one
    preset and scenario on the configuration ``base`` (its tables);
    ``blocks``: the ``[blocks.<name>]`` FMUs, name -> (bytes, SHA-256),
    written here as the plant's is and run from there.

    Returns one row per sample, in order (:func:`row_of`). The chunk runs in
    one ``simulate_many`` call (the FMU loaded once); if that raises, each
    run is retried alone so that only the runs that raise are ``failed``.
    With ``isolate`` (s): each run alone in this thread's forked child, with
    that time limit (module docstring).
    """
    fmu_path = prepare_fmu(fmu_blob, fmu_digest)
    if blocks:
        base = {**base, "blocks": {name: {**table, "fmu": str(prepare_fmu(*blocks[name],
                                                                           f"{name}.fmu"))}
                                   for name, table in base["blocks"].items()}}
    changes = [values for _, values in samples]
    if isolate is None:
        runs = _batch(base, changes, preset, scenario, fmu_path, engine)
    else:
        from ..fmi.isolation import Crashed
        try:  # the chunk in one call; after a crash each run alone, to fail that one only
            runs = _child().call(_batch, (base, changes, preset, scenario, fmu_path, engine),
                                 isolate * len(changes))
        except Crashed:
            runs = [_isolated(isolate, base, values, preset, scenario, fmu_path, engine)
                    for values in changes]
    return [row_of(run, index, preset, scenario, values)
            for (index, values), run in zip(samples, runs)]


def _batch(base: dict[str, Any], changes: list[dict[str, Any]], preset: str, scenario: str,
           fmu_path: Path, engine: str) -> list[dict[str, Any]]:
    """The runs in one ``simulate_many`` call; if that raises, each alone."""
    from ..simulation import simulate_many
    try:
        return simulate_many(base=_checked(base), changes=changes, preset=preset,
                             scenario=scenario, fmu_path=fmu_path, engine=engine,
                             record="summary")
    except Exception:  # noqa: BLE001 - a run raised: run them one by one
        return [_alone(base, values, preset, scenario, fmu_path, engine) for values in changes]


def _checked(base: dict[str, Any]):
    from ..config import config_from_dict
    return _base_config(base, config_from_dict)


def _alone(base: dict[str, Any], values: dict[str, Any], preset: str, scenario: str,
           fmu_path: Path, engine: str) -> dict[str, Any]:
    """One run of ``simulate_many``; what it raises is the run's ``failed`` row."""
    from ..simulation import simulate_many
    t0 = time.perf_counter()
    try:
        return simulate_many(base=_checked(base), changes=[values], preset=preset,
                             scenario=scenario, fmu_path=fmu_path, engine=engine,
                             record="summary")[0]
    except Exception as exc:  # noqa: BLE001 - the row says what it was
        return {"status": "failed", "message": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - t0}


def _child():
    """This thread's isolated child (``cosim.fmi.isolation.Isolated``)."""
    from ..fmi.isolation import Isolated
    child = getattr(_LOCAL, "child", None)
    if child is None:
        child = _LOCAL.child = Isolated()
    return child


def _isolated(timeout: float, *run: Any) -> dict[str, Any]:
    """:func:`_alone` in this thread's isolated child, within ``timeout`` s."""
    from ..fmi.isolation import Crashed
    t0 = time.perf_counter()
    try:
        return _child().call(_alone, run, timeout)
    except Crashed as exc:
        return {"status": "failed", "message": f"{ISOLATED}{exc}",
                "wall_s": time.perf_counter() - t0}
