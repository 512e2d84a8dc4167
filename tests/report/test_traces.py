"""Long traces reduced for display: at most the budget of points, each bin's
extremes kept (checked against a bin-by-bin loop), recorded rows only."""
import numpy as np
import pytest

from cosim.report.traces import MAX_POINTS, kept_rows, reduced


def bin_extremes(y, bins):
    """The reference: the minimum and maximum of each bin, by a plain loop."""
    size = -(-y.size // bins)
    return [(y[k:k + size].min(), y[k:k + size].max()) for k in range(0, y.size, size)]


def test_a_short_trace_is_kept_whole():
    y = np.linspace(0.0, 1.0, 100)
    assert np.array_equal(kept_rows(y, max_points=100), np.arange(100))
    t, r = reduced(y, time=np.arange(100.0), max_points=200)
    assert r.dtype == np.float32 and np.array_equal(r, y.astype(np.float32))
    assert np.array_equal(t, np.arange(100, dtype=np.float32))


def test_each_bins_peaks_survive_and_the_budget_holds():
    rng = np.random.default_rng(1)
    n = 30_001
    y = np.cumsum(rng.normal(size=n))
    y[12_345] += 500.0   # one spike, one sample wide
    y[22_222] -= 500.0
    rows = kept_rows(y, max_points=MAX_POINTS)
    assert rows.size <= MAX_POINTS and rows[0] == 0 and rows[-1] == n - 1
    assert np.all(np.diff(rows) > 0)  # sorted, each row once
    assert {12_345, 22_222} <= set(rows.tolist())
    bins = (MAX_POINTS - 2) // 3
    kept = set(y[rows].tolist())
    for low, high in bin_extremes(y, bins):
        assert low in kept and high in kept


def test_a_3d_path_keeps_every_coordinates_extremes():
    t = np.linspace(0.0, 30.0, 30_001)
    x, y, z = np.cos(t), np.sin(3 * t), t / 10
    px, py, pz = reduced(x, y, z, max_points=600)
    assert px.size == py.size == pz.size <= 600
    assert px.max() == np.float32(x.max()) and py.min() == np.float32(y.min())
    assert pz[0] == 0.0 and pz[-1] == np.float32(3.0)
    # the kept points are recorded samples: (x, y, z) of one row each
    rows = kept_rows(x, y, z, max_points=600)
    assert np.array_equal(px, x[rows].astype(np.float32))
    assert np.array_equal(pz, z[rows].astype(np.float32))


def test_a_gap_stays_a_gap():
    y = np.sin(np.linspace(0.0, 20.0, 10_000))
    y[5_000:5_010] = np.nan
    y[7_777] = np.inf
    r, = reduced(y, max_points=300)
    assert np.isnan(r).sum() >= 1 and np.isinf(r).sum() == 1
    assert np.nanmax(r[np.isfinite(r)]) == np.float32(y[np.isfinite(y)].max())


@pytest.mark.parametrize("signals, points, message", [
    ((), 100, "no signal"),
    ((np.zeros(5), np.zeros(6)), 100, "different lengths"),
    ((np.zeros(50),), 4, "too few for 1 signals"),
])
def test_bad_calls_are_refused(signals, points, message):
    with pytest.raises(ValueError, match=message):
        kept_rows(*signals, max_points=points)
