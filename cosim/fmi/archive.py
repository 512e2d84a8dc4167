"""An FMU file: the checks that it holds what the project needs, its model
description and variables, and the process's pool of unpacked copies.

Within a process an FMU file is read and extracted once (:func:`unpacked`;
the folder is removed when that process ends, a forked worker too), and a loaded library with fmpy's function
table is handed on from user to user (:func:`take_library`,
:func:`give_back`): a run's set-up is then the instantiation alone, which
matters for many short runs. :func:`extract_to` extracts a private copy
whose lifetime its user owns (the model-exchange instance).
"""
from __future__ import annotations

import ctypes
import multiprocessing.util
import re
import shutil
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path
from typing import Any, Callable, Iterable

from fmpy import extract, platform, platform_tuple, read_model_description, sharedLibraryExtension

__all__ = ["FMULoadError", "unpacked", "take_library", "give_back", "extract_to",
           "model_exchange_description", "variables", "require_variables", "value_references"]

#: ctypes of value references and float64 values: the same in FMI 2.0 and 3.0
VR, REAL = ctypes.c_uint, ctypes.c_double

#: reentrant: the garbage collector may close a plant (``__del__``: its library back to
#: the pool) at any allocation, also inside ``unpacked`` while it holds the lock
_LOCK = threading.RLock()
_UNPACKED: dict[tuple, tuple[Any, str]] = {}
_IDLE_LIBRARIES: dict[str, list[Any]] = {}


class FMULoadError(ValueError):
    """The file cannot be used as an FMU of the diagram; the message starts with its
    name and gives the reason (not a zip archive, the XML error, no binary
    for this platform, a missing variable, the FMU's own log line)."""


def unpacked(fmu_path: str | Path) -> tuple[Any, str]:
    """``(model description, extracted folder)`` of a co-simulation FMU file,
    checked (:class:`FMULoadError`), read and extracted once per process and
    file version (path, size, modification time); the folder is removed when
    the process that made it exits (a multiprocessing finalizer: a forked
    worker, which ends without running ``atexit``, removes its own folder, and
    one that inherited its parent's leaves it to the parent)."""
    path = Path(fmu_path).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    with _LOCK:
        done = _UNPACKED.get(key)
        if done is None:
            md = _model_description(path)
            folder = tempfile.mkdtemp(prefix="quadcosim-fmu-")
            multiprocessing.util.Finalize(None, shutil.rmtree, (folder, True), exitpriority=0)
            try:
                extract(str(path), folder)
            except Exception as exc:  # noqa: BLE001 - zipfile, zlib, OSError
                raise FMULoadError(f"{path.name}: cannot be extracted: {exc}") from None
            done = _UNPACKED[key] = (md, folder)
    return done


def take_library(folder: str, load: Callable[[], Any]) -> Any:
    """An idle loaded library of the extracted FMU, or ``load()``'s new one."""
    with _LOCK:
        idle = _IDLE_LIBRARIES.get(folder)
        library = idle.pop() if idle else None
    return library if library is not None else load()


def give_back(folder: str, library: Any) -> None:
    """Hand a loaded library (no instance running) back to the pool."""
    with _LOCK:
        _IDLE_LIBRARIES.setdefault(folder, []).append(library)


def _model_description(path: Path):
    """The FMU's model description, after checking the archive holds what an
    FMI 2.0 or 3.0 co-simulation of this platform needs (``FMULoadError`` if
    not)."""
    name = path.name
    try:
        with zipfile.ZipFile(path) as zf:
            members = set(zf.namelist())
            if "modelDescription.xml" not in members:
                raise FMULoadError(f"{name}: no modelDescription.xml at the top of the archive")
            head = zf.read("modelDescription.xml")[:4096]
    except (zipfile.BadZipFile, OSError, zlib.error) as exc:
        raise FMULoadError(f"{name}: not an FMU (not a zip archive: {exc})") from None
    version = re.search(rb'fmiVersion\s*=\s*"([^"]*)"', head)
    if version is None or not (version.group(1) == b"2.0" or version.group(1).startswith(b"3.")):
        found = f"fmiVersion {version.group(1).decode(errors='replace')}" if version else \
            "no fmiVersion"
        raise FMULoadError(f"{name}: not an FMI 2.0 or 3.0 FMU ({found}); quadcosim runs "
                           "FMI 2.0 or 3.0 co-simulation")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises lxml, zipfile and bare Exceptions
        reason = "; ".join(getattr(exc, "problems", None) or [str(exc) or type(exc).__name__])
        raise FMULoadError(f"{name}: modelDescription.xml is not a valid FMI model "
                           f"description: {reason}") from None
    if md.coSimulation is None:
        raise FMULoadError(f"{name}: has no co-simulation interface (quadcosim runs "
                           f"FMI {md.fmiVersion} co-simulation)")
    folder = platform if md.fmiVersion == "2.0" else platform_tuple
    binary = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if binary not in members:
        have = sorted({m.split("/")[1] for m in members
                       if m.startswith("binaries/") and m.count("/") >= 2 and m.split("/")[1]})
        raise FMULoadError(f"{name}: no binary for this platform ({binary} is missing; "
                           f"binaries for: {', '.join(have) or 'none'})")
    return md


def model_exchange_description(fmu_path: Path):
    """The model description of an FMU to be instantiated for model exchange
    (``ValueError`` if it has no ModelExchange interface)."""
    md = read_model_description(str(fmu_path))
    if md.modelExchange is None:
        raise ValueError(f"{fmu_path} has no ModelExchange interface")
    return md


def extract_to(fmu_path: Path, folder: str) -> str:
    """Extract the FMU into ``folder`` (its user removes it); return the folder."""
    return extract(str(fmu_path), unzipdir=folder)


def variables(md) -> dict:
    """The model description's variables by name."""
    return {v.name: v for v in md.modelVariables}


def require_variables(fmu_path: Path, by_name: dict, names: Iterable[str]) -> None:
    """``FMULoadError`` naming the first of ``names`` the FMU has no variable of."""
    for name in names:
        if name not in by_name:
            raise FMULoadError(f"{fmu_path.name}: the FMU has no variable {name!r}")


def value_references(by_name: dict, names: Iterable[str]) -> ctypes.Array:
    """The value references of the variables ``names``, as a ctypes array."""
    refs = [by_name[n].valueReference for n in names]
    return (VR * len(refs))(*refs)
