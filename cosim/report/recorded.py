"""A run's recorded signals as the report draws them: the run file found in
its folder (Parquet or CSV, complete, partial or diverged), read with
:func:`cosim.results.read_run`, and reduced for display at once
(:mod:`.traces`), so that only one run's full rows are in memory at a time."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..results import FORMATS, read_run
from .traces import MAX_POINTS, reduced

__all__ = ["Drawn", "AXES", "run_file", "load_run"]

AXES = ("x", "y", "z")
#: the scheduled (or fixed) PD gains of the position loops
GAINS = ("kp_x", "kd_x", "kp_y", "kd_y")


@dataclass
class Drawn:
    """What the figures draw of one run, each trace already reduced.

    ``path`` and ``reference`` hold the 3D path (x, y, z, m) and the
    reference's (None when the run file lacks one of their columns: a run
    that recorded only some signals); ``series`` maps a drawn signal's name
    to its (time (s), values) pair, for the signals the file has: ``e_x
    e_y e_z`` (the reference minus the position, m), the gains,
    ``U1_applied``.., ``U1_cmd``.., ``Omega1``.. and, with a rotor lag,
    ``Omega1_actual``...
    """

    preset: str
    scenario: str
    file: str
    status: str
    path: list[np.ndarray] | None
    reference: list[np.ndarray] | None
    series: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def run_file(folder: Path, preset: str, scenario: str) -> Path:
    """The file of the run ``<preset>-<scenario>`` in ``folder``, in any of
    :data:`cosim.results.FORMATS`, marked partial or diverged or not."""
    stem = f"{preset}-{scenario}"
    for mark in ("", ".partial", ".diverged"):
        for fmt in FORMATS:
            path = folder / f"{stem}{mark}.{fmt}"
            if path.is_file():
                return path
    raise ValueError(f"{folder}: no run file {stem}.{{{','.join(FORMATS)}}} "
                     "(nor .partial., .diverged.)")


def _drawn_names(data: dict[str, np.ndarray]) -> list[str]:
    names = [g for g in GAINS if g in data]
    for i in range(1, 5):
        names += [n for n in (f"U{i}_applied", f"U{i}_cmd", f"Omega{i}", f"Omega{i}_actual")
                  if n in data]
    return names


def load_run(folder: Path, preset: str, scenario: str, status: str = "complete",
             max_points: int = MAX_POINTS) -> Drawn:
    """The run ``<preset>-<scenario>`` of ``folder`` reduced for the figures.

    Parameters
    ----------
    folder : Path
        The output folder holding the run file.
    preset, scenario : str
        The run's names.
    status : str
        The run's status, as its summary gives it.
    max_points : int
        Most points of one drawn trace.
    """
    path = run_file(folder, preset, scenario)
    data = read_run(path)
    t = data["time"]

    def path3d(names: list[str]) -> list[np.ndarray] | None:
        if not all(n in data for n in names):
            return None
        return reduced(*(data[n] for n in names), max_points=max_points)

    drawn = Drawn(preset, scenario, path.name, status, path=path3d(list(AXES)),
                  reference=path3d([f"{a}_ref" for a in AXES]))
    for a in AXES:
        if a in data and f"{a}_ref" in data:
            drawn.series[f"e_{a}"] = tuple(reduced(data[f"{a}_ref"] - data[a], time=t,
                                                   max_points=max_points))
    for name in _drawn_names(data):
        drawn.series[name] = tuple(reduced(data[name], time=t, max_points=max_points))
    return drawn
