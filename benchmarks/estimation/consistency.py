"""The EKF's consistency at a position-fix latency: its delayed update by
stochastic cloning against the exact recomputation (figures, not a timed test;
docs/estimation.md, "Consistency at latency")::

    PYTHONPATH=. python -m benchmarks.estimation.consistency [--seeds 100]
        [--latencies 0 0.05 0.2] [--figure docs/figures/estimation_nees_latency.png]

Bar-Shalom's Monte Carlo test of tests/estimation/test_consistency.py (the
truth of one recorded 2 s ``estimated`` run; each seed its own sensors, the
scale factors 0 as the filter's model has them unless ``--scale-factors``,
and an initial error drawn from P0), for each latency and two filters on
the same measurements:

- ``cloned``: the EKF's law as the scenario runs it (the fix's innovation
  against the clone of the position taken when the fix was, its gain on
  the state and the clones: stochastic cloning);
- ``exact``: the same law without latency on a delayed horizon, each fix
  applied at the step it was taken, and at every step the estimate
  predicted from there to now with the IMU (the barometer's and the yaw's
  samples of that stretch applied too, the fixes not yet arrived left out):
  the optimal use of a delayed fix, as PX4's EKF2 runs it. The two differ
  only by where the model is linearised (the clone's filter predicts from
  the estimate without the fix, the exact one from the estimate with it).

Per filter: the mean over the run of the seeds' mean NEES (9 kinematic
states), the share of steps whose seed mean is inside the two-sided 95 %
chi-square bounds, and the fixes' mean NIS.
"""
from __future__ import annotations

import argparse
import functools
import json
import time
from typing import Any

import numpy as np

KINEMATIC = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")  # the filter's order


@functools.cache
def _replays():
    """The jitted replays: the law over inputs (``cloned``) and the
    delayed-horizon filter (``exact``), each writing the state's x and P
    rows after every step and the NIS of every fix."""
    from numba import njit

    from cosim.estimation.ekf import _P, ROW

    @njit
    def cloned(law, c, s, t, u, xs, ps, nis):
        for k in range(u.shape[0]):
            v = u[k]
            nis[k] = law(c, s, t[k], v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9],
                         v[10], v[11], v[12], v[13], v[14])[12]
            xs[k] = s[:9]
            for i in range(9):
                ps[k, i] = s[_P + ROW * i:_P + ROW * i + 9]

    @njit
    def exact(law, c, s, t, shifted, quiet, delay, xs, ps, nis):
        horizon = s.copy()  # the filter at step k - delay, every fix taken by then applied
        for k in range(shifted.shape[0]):
            j = k - delay
            if j >= 0:
                v = shifted[j]
                nis[j] = law(c, horizon, t[j], v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7],
                             v[8], v[9], v[10], v[11], v[12], v[13], v[14])[12]
                now = horizon.copy()
            else:
                now = s.copy()
            for i in range(max(j + 1, 0), k + 1):  # predicted to now: no fix arrived from there
                v = quiet[i]
                law(c, now, t[i], v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9],
                    v[10], v[11], v[12], v[13], v[14])
            xs[k] = now[:9]
            for i in range(9):
                ps[k, i] = now[_P + ROW * i:_P + ROW * i + 9]

    return cloned, exact


def horizon_inputs(u: np.ndarray, delay: int) -> tuple[np.ndarray, np.ndarray]:
    """The delayed-horizon filter's inputs from the EKF's (steps x 15): each
    fix at the step it was taken (``delay`` steps before it arrives; the last
    ``delay`` steps' fixes have not arrived), and the same without fixes."""
    shifted, quiet = u.copy(), u.copy()
    shifted[:, 7:11] = 0.0
    shifted[:len(u) - delay, 7:11] = u[delay:, 7:11]
    quiet[:, 10] = 0.0
    return shifted, quiet


def _nees(xs: np.ndarray, ps: np.ndarray, truth: np.ndarray) -> np.ndarray:
    e = truth - xs
    return np.einsum("ki,ki->k", e, np.linalg.solve(ps, e[:, :, None])[:, :, 0])


def monte_carlo(cfg, cols: dict, latency: float, seeds: int,
                scale_factors: bool = False) -> dict[str, Any]:
    """The NEES (seeds x steps) of both filters and their fixes' NIS (NaN
    without a fix) at ``latency`` (s); ``scale_factors``: the IMU's as
    ``[sensors]`` has them (the filter does not model them), else 0."""
    from cosim.compiled.laws import jit_law, numba_constants, numba_state
    from cosim.estimation.ekf import ExtendedKalmanFilter
    from cosim.scenario import estimator_block, sensor_blocks
    cloned, exact = _replays()
    law = jit_law(ExtendedKalmanFilter.law)
    cfg = cfg.replace(sensors__position_latency=latency)
    if not scale_factors:
        cfg = cfg.replace(sensors__gyro_scale_factor=0.0, sensors__accel_scale_factor=0.0)
    truth = np.column_stack([cols[k] for k in KINEMATIC])
    t = np.asarray(cols["time"], dtype=float)
    n = len(t)
    out = {k: np.full((seeds, n), np.nan) for k in ("nees_cloned", "nees_exact", "nis_cloned",
                                                    "nis_exact")}
    for seed in range(seeds):
        c = cfg.replace(sensors__seed=4 * seed)
        sensors, late, now = (sensor_blocks(c), estimator_block(c, "estimated"),
                              estimator_block(c.replace(sensors__position_latency=0.0),
                                              "estimated"))
        u = np.array([[v for b in sensors.values()
                       for v in b.step(float(t[k]), *(float(cols[i][k]) for i in b.inputs))]
                      for k in range(n)])
        error = np.random.default_rng(seed).standard_normal(9) * np.sqrt(late.P0[:9])
        d = late.delay_steps
        shifted, quiet = horizon_inputs(u, d)
        for name, block in (("cloned", late), ("exact", now)):
            s = numba_state(block)
            s[:9] += error
            xs, ps, nis = np.empty((n, 9)), np.empty((n, 9, 9)), np.zeros(n)
            if name == "cloned":
                cloned(law, numba_constants(block), s, t, u, xs, ps, nis)
                fixes = u[:, 10] != 0
            else:
                exact(law, numba_constants(block), s, t, shifted, quiet, d, xs, ps, nis)
                fixes = shifted[:, 10] != 0
            out[f"nees_{name}"][seed] = _nees(xs, ps, truth)
            out[f"nis_{name}"][seed, fixes] = nis[fixes]
    return out


def summary(mc: dict, seeds: int) -> dict[str, Any]:
    """Per filter: the mean NEES, its range over the run, the share of steps
    inside the 95 % bounds, and the mean NIS with its bounds."""
    from scipy.stats import chi2
    lo, hi = chi2.ppf(0.025, 9 * seeds) / seeds, chi2.ppf(0.975, 9 * seeds) / seeds
    out: dict[str, Any] = {"nees_bounds": [lo, hi]}
    for name in ("cloned", "exact"):
        mean = mc[f"nees_{name}"].mean(axis=0)
        nis = mc[f"nis_{name}"][~np.isnan(mc[f"nis_{name}"])]
        out[name] = {"nees_mean": float(mean.mean()), "nees_min": float(mean.min()),
                     "nees_max": float(mean.max()),
                     "steps_inside": float(np.mean((mean >= lo) & (mean <= hi))),
                     "nis_mean": float(nis.mean()), "fixes": int(nis.size),
                     "nis_bounds": [chi2.ppf(0.025, 3 * nis.size) / nis.size,
                                    chi2.ppf(0.975, 3 * nis.size) / nis.size]}
    return out


def figure(results: dict, curves: dict, path: str) -> None:
    """The seeds' mean NEES over the run, per latency and filter, with the bounds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4))
    for latency, (t, mc) in curves.items():
        for name, style in (("cloned", "-"), ("exact", "--")):
            ax.plot(t, mc[f"nees_{name}"].mean(axis=0), style, lw=1,
                    label=f"{latency * 1e3:g} ms, {name}")
    lo, hi = next(iter(results.values()))["nees_bounds"]
    ax.axhspan(lo, hi, color="0.85", label="95 % bounds")
    ax.set_xlabel("time (s)")
    ax.set_yscale("log")
    ax.set_ylabel("mean NEES over the seeds (9 states)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--latencies", type=float, nargs="+", default=[0.0, 0.05, 0.2])
    parser.add_argument("--rate", type=float, default=0.0, help="the fix's rate (Hz; 0: [sensors]')")
    parser.add_argument("--scale-factors", action="store_true",
                        help="the IMU's scale factors as [sensors] has them (default: 0)")
    parser.add_argument("--figure", default="")
    args = parser.parse_args()
    from cosim import default_config, simulate
    from fmu import build_fmu
    cfg = default_config().replace(simulation__stop_time=2.0)
    if args.rate:
        cfg = cfg.replace(sensors__position_rate=args.rate)
    r = simulate(cfg, "fuzzy", "estimated", fmu_path=build_fmu(), engine="compiled")
    cols = {k: np.asarray(r.data[:, i]) for i, k in enumerate(r.names)}
    results, curves = {}, {}
    for latency in args.latencies:
        t0 = time.perf_counter()
        mc = monte_carlo(cfg, cols, latency, args.seeds, args.scale_factors)
        results[f"{latency:g}"] = {**summary(mc, args.seeds), "s": time.perf_counter() - t0}
        curves[latency] = (cols["time"], mc)
    if args.figure:
        figure(results, curves, args.figure)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
