"""The filter's consistency over 100 seeds (Bar-Shalom's Monte Carlo test):
on the truth of one recorded run, each seed draws its own sensors and the
filter's initial error from its initial covariance. With position fixes
without latency, the normalised estimation error squared (NEES) of the
position, velocity and angles (9 states), averaged over the seeds at each
step, and the position fixes' normalised innovation squared (NIS) stay
inside their two-sided 95 % chi-square bounds, without latency and with the
default 50 ms latency (the delayed fix applied through the clone of the
position taken when the fix was: exact to the linearisation)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from cosim.compiled.laws import jit_law, numba_constants, numba_state
from cosim.estimation.ekf import _P, N_STATE, ROW, ExtendedKalmanFilter
from cosim.scenario import estimator_block, sensor_blocks

SEEDS = 100
KINEMATIC = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")  # the filter's order


def monte_carlo(cfg, cols):
    """(NEES per seed and step, NIS per seed and step: NaN without a fix) over
    :data:`SEEDS` seeds."""
    law = jit_law(ExtendedKalmanFilter.law)
    truth = np.column_stack([cols[k] for k in KINEMATIC])
    time = cols["time"]
    nees, nis = np.empty((SEEDS, len(time))), np.full((SEEDS, len(time)), np.nan)
    for seed in range(SEEDS):
        c = cfg.replace(sensors__seed=4 * seed)
        sensors, ekf = sensor_blocks(c), estimator_block(c, "estimated")
        rng = np.random.default_rng(seed)
        state, constants = numba_state(ekf), numba_constants(ekf)
        state[:9] += rng.standard_normal(9) * np.sqrt(ekf.P0[:9])  # the initial error ~ P0
        for row, t in enumerate(time):
            inputs = []
            for block in sensors.values():
                inputs += block.step(float(t), *(float(cols[k][row]) for k in block.inputs))
            out = law(constants, state, float(t), *inputs)
            e = truth[row] - state[:9]
            p = state[_P:_P + ROW * N_STATE].reshape(N_STATE, ROW)[:9, :9]
            nees[seed, row] = e @ np.linalg.solve(p, e)
            if inputs[10]:  # pos_new
                nis[seed, row] = out[-1]
    return nees, nis


@pytest.fixture(scope="module", params=[0.0, 0.05], ids=["no_latency", "latency_50ms"])
def errors(request, estimated_config, estimated_run):
    cfg = estimated_config.replace(sensors__gyro_scale_factor=0.0, sensors__accel_scale_factor=0.0,
                                   sensors__position_latency=request.param)  # the filter's model
    return request.param, monte_carlo(cfg, estimated_run[1])


def bounds(dof: int, draws=SEEDS):
    """The two-sided 95 % interval of the mean of ``draws`` chi-square(dof) draws."""
    return chi2.ppf(0.025, dof * draws) / draws, chi2.ppf(0.975, dof * draws) / draws


def test_nees_is_inside_its_chi_square_bounds(errors):
    _, (nees, _) = errors
    lo, hi = bounds(9)
    mean = nees.mean(axis=0)
    inside = (mean >= lo) & (mean <= hi)
    assert inside.mean() >= 0.9, (inside.mean(), mean.min(), mean.max())
    assert lo <= mean.mean() <= hi, mean.mean()


def test_nis_of_the_position_fixes_is_inside_its_chi_square_bounds(errors):
    _, (_, nis) = errors
    fixes = ~np.isnan(nis)
    steps = fixes.any(axis=0)  # the fix steps (each seed loses its own)
    assert steps.sum() > 30 and 0.9 < fixes[:, steps].mean() < 1.0
    count = fixes[:, steps].sum(axis=0)
    mean = np.nansum(nis[:, steps], axis=0) / count
    lo, hi = bounds(3, count)
    inside = (mean >= lo) & (mean <= hi)
    assert inside.mean() >= 0.9, (inside.mean(), mean.min(), mean.max())
    lo, hi = bounds(3, fixes.sum())
    assert lo <= np.nanmean(nis) <= hi


def _rollout(block, t, u, delay: int, last: int) -> np.ndarray:
    """The filter ``block`` (no latency) over ``u`` to step ``last``, fed the
    fixes that have arrived by then, each at the step it was taken."""
    fed = u.copy()
    fed[:, 10] = 0.0
    for k in np.flatnonzero(u[:last + 1, 10]):
        fed[k - delay, 7:11] = u[k, 7:11]
    block.reset()
    for k in range(last + 1):
        block.step(float(t[k]), *map(float, fed[k]))
    return np.array(block.state[:9])


def test_the_delayed_horizon_filter_is_fed_each_fix_when_it_was_taken(estimated_config,
                                                                      estimated_run):
    """The exact filter of benchmarks/estimation/consistency.py (its Python
    form, 300 steps, a 5 ms latency): at a step, its estimate is that of the
    filter without latency fed the fixes arrived by then at the steps they
    were taken (an independent rollout); without latency it is the law."""
    from benchmarks.estimation.consistency import _replays, horizon_inputs
    cloned, exact = (f.py_func for f in _replays())
    cols, n, d = estimated_run[1], 300, 5
    t = np.asarray(cols["time"][:n])
    cfg = estimated_config.replace(sensors__position_latency=d * 1e-3)
    u = np.array([[v for b in sensor_blocks(cfg).values()
                   for v in b.step(float(t[k]), *(float(cols[i][k]) for i in b.inputs))]
                  for k in range(n)])
    now = estimator_block(cfg.replace(sensors__position_latency=0.0), "estimated")
    law, c = ExtendedKalmanFilter.law, numba_constants(now)
    runs = {}
    for name, delay in (("exact", d), ("exact0", 0), ("law0", 0)):
        xs, ps, nis = np.empty((n, 9)), np.empty((n, 9, 9)), np.zeros(n)
        if name == "law0":
            cloned(law, c, numba_state(now), t, u, xs, ps, nis)
        else:
            shifted, quiet = horizon_inputs(u, delay)
            exact(law, c, numba_state(now), t, shifted, quiet, delay, xs, ps, nis)
        runs[name] = xs, ps, nis
    assert all(np.array_equal(a, b) for a, b in zip(runs["exact0"], runs["law0"]))
    assert u[:, 10].sum() >= 5
    for last in (n // 2, n - 1):
        assert np.array_equal(runs["exact"][0][last], _rollout(now, t, u, d, last))
