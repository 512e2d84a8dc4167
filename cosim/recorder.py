"""Recorder and the result of a run.

The recorder owns one preallocated float64 array, one row per communication
point (time in column 0, then every block output of the diagram). The master
writes whole rows into it; nothing is allocated per step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .signals import unit_of

__all__ = ["Recorder", "SimulationResult"]

class Recorder:
    """Preallocated rows: ``buf[k, 0]`` is the time, ``buf[k, 1:]`` the signals."""

    def __init__(self, names: list[str], n_rows: int):
        self.names = ["time"] + list(names)
        self.buf = np.full((n_rows, len(self.names)), np.nan)
        self.n_rows = n_rows

    def result(self, rows: int, lead_columns: list[int], **meta: Any) -> "SimulationResult":
        data = self.buf[:rows]
        # Applied inputs describe the interval that ends at their communication
        # point: move them one row earlier, onto the row where that interval
        # starts. The last row starts no interval (nothing was applied after
        # it): NaN there, not a copy of inputs that were never applied.
        for c in lead_columns:
            if rows:
                data[:-1, c] = data[1:, c].copy()
                data[-1, c] = math.nan
        return SimulationResult(names=self.names, data=data, **meta)


@dataclass
class SimulationResult:
    """Arrays of one run. ``result["x"]`` is a column; ``result.time`` the time.

    ``status`` is ``"complete"`` or ``"partial"`` (the run stopped early:
    ``error`` holds ``time`` and ``message``, the rows hold everything up to
    that point).
    """

    names: list[str]
    data: np.ndarray
    status: str = "complete"
    error: dict[str, Any] | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    #: the figures of cosim.metrics accumulated during the run (compiled
    #: engine, ``record="summary"`` or decimated rows); None: from the rows
    summary: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self._index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no signal {name!r} (signals: {', '.join(self.names)})") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    @property
    def time(self) -> np.ndarray:
        return self["time"]

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def units(self) -> list[str]:
        return [unit_of(n) for n in self.names]

    def errors(self) -> dict[str, np.ndarray]:
        """Tracking errors ref - actual (m) per axis."""
        return {a: self[f"{a}_ref"] - self[a] for a in ("x", "y", "z")}

    def metrics(self) -> dict[str, Any]:
        """The figures of :mod:`cosim.metrics` (RMSE, maximum error, effort,
        chattering, counts, divergence): accumulated during the run when the
        rows are not all kept, else computed from the rows."""
        if self.summary is not None:
            return self.summary
        from .metrics import summarize
        return summarize(self, self.meta.get("max_position_error", math.inf))

    def rmse(self) -> dict[str, float]:
        """Root mean square tracking error per axis (m) over all communication
        points (accumulated when not every row was kept, else from the rows)."""
        if self.summary is not None:
            return dict(self.summary["rmse"])
        out = {}
        for a, e in self.errors().items():
            out[a] = float(math.sqrt(np.mean(e * e))) if len(e) else float("nan")
        return out

    def to_dict(self) -> dict[str, np.ndarray]:
        return {n: self[n] for n in self.names}
