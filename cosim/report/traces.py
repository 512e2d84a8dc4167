"""Long traces reduced for display only: each bin's extremes kept, so that
peaks stay visible; the data files keep every row.

A trace of ``n`` rows is cut into bins of consecutive rows; of each bin the
rows holding the minimum and the maximum of every signal are kept (and the
first row that is not finite, so that a gap stays a gap), in their order in
time, with the first and the last row. The rows kept are rows of the run:
every point drawn is a recorded sample, none is interpolated. The values
are then stored as float32 (seven significant digits, enough for a figure
and half the bytes of float64).
"""
from __future__ import annotations

import numpy as np

__all__ = ["MAX_POINTS", "kept_rows", "reduced"]

#: Most points of one drawn trace (a signal over time, or a 3D path).
MAX_POINTS = 1500


def _extreme_rows(y: np.ndarray, bins: int, size: int) -> np.ndarray:
    """Per bin of ``size`` rows: the rows of the minimum, the maximum and the
    first non-finite value of ``y`` (its first row when it has none)."""
    n = y.size
    finite = np.isfinite(y)
    padded = np.full(bins * size, np.nan)
    padded[:n] = y
    ok = np.zeros(bins * size, dtype=bool)
    ok[:n] = finite
    low = np.where(ok, padded, np.inf).reshape(bins, size)
    high = np.where(ok, padded, -np.inf).reshape(bins, size)
    gap = ~ok.reshape(bins, size)  # the padding too: a row >= n, dropped below
    start = np.arange(bins) * size
    rows = np.concatenate([start + np.argmin(low, axis=1), start + np.argmax(high, axis=1),
                           start + np.argmax(gap, axis=1)])
    return rows[rows < n]


def kept_rows(*signals: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """The rows of ``signals`` (equal lengths) a figure draws: at most
    ``max_points``, every row when there are no more than that.

    Parameters
    ----------
    *signals : 1-D arrays of one length
        The signals drawn together (one trace over time; x, y, z of a 3D path).
    max_points : int
        Most rows kept (>= 4 per signal).

    Returns
    -------
    numpy.ndarray of int
        Sorted row indices, the first and the last row included.
    """
    if not signals:
        raise ValueError("no signal to reduce")
    n = signals[0].size
    if any(s.size != n for s in signals):
        raise ValueError(f"signals of different lengths: {[s.size for s in signals]}")
    per_bin = 3 * len(signals)  # min, max, first gap of each signal
    if max_points < per_bin + 2:
        raise ValueError(f"max_points {max_points} is too few for {len(signals)} signals "
                         f"(at least {per_bin + 2})")
    if n <= max_points:
        return np.arange(n)
    bins = (max_points - 2) // per_bin
    size = -(-n // bins)
    bins = -(-n // size)
    rows = [np.array([0, n - 1])] + [_extreme_rows(np.asarray(s, dtype=float), bins, size)
                                     for s in signals]
    return np.unique(np.concatenate(rows))


def reduced(*signals: np.ndarray, time: np.ndarray | None = None,
            max_points: int = MAX_POINTS) -> list[np.ndarray]:
    """``signals`` at their :func:`kept_rows`, as float32 arrays; with
    ``time`` (s), the time of those rows first."""
    rows = kept_rows(*signals, max_points=max_points)
    drawn = signals if time is None else (time, *signals)
    return [np.asarray(s)[rows].astype(np.float32) for s in drawn]
