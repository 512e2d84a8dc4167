"""The cost of the sensors and the EKF in the compiled engine (figures, not a
timed test; docs/estimation.md, "Cost")::

    PYTHONPATH=. python -m benchmarks.estimation.cost [--repeat 5] [--stop-time 30]

Whole runs (``record="summary"``) of one preset in ``ideal``, ``disturbed``
and ``estimated``, in rounds in one process, the order rotated from round
to round; ``ratio_estimated_to_ideal`` is the median over the rounds of the
two runs' time ratio (the machine's load is shared within a round). Then
the parts of the ``estimated`` run's extra time: the EKF's law alone, jitted
as the engine jits it, replayed over the inputs recorded in an ``estimated``
run (µs per step), the same law translated to C (``cosim.ccode``, the C
loop's flags), and the sensors' construction (their noise tables).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

SCENARIOS = ("ideal", "disturbed", "estimated")


def whole_runs(stop_time: float, repeat: int, preset: str = "fuzzy") -> dict[str, Any]:
    """Wall times (s) of whole compiled runs, per scenario, and their ratios."""
    from cosim import default_config, simulate
    from fmu import build_fmu
    cfg, fmu_path = default_config().replace(simulation__stop_time=stop_time), build_fmu()
    for s in SCENARIOS:  # compile, or load from the cache
        simulate(cfg.replace(simulation__stop_time=0.01), preset, s, fmu_path=fmu_path,
                 engine="compiled", record="summary")
    times: dict[str, list[float]] = {s: [] for s in SCENARIOS}
    for k in range(repeat):
        for s in SCENARIOS[k % 3:] + SCENARIOS[:k % 3]:
            t0 = time.perf_counter()
            simulate(cfg, preset, s, fmu_path=fmu_path, engine="compiled", record="summary")
            times[s].append(time.perf_counter() - t0)
    ratios = [e / i for e, i in zip(times["estimated"], times["ideal"])]
    return {"preset": preset, "stop_time_s": stop_time, "runs_s": times,
            "median_s": {s: statistics.median(v) for s, v in times.items()},
            "ratio_estimated_to_ideal": statistics.median(ratios),
            "ratio_disturbed_to_ideal": statistics.median(
                d / i for d, i in zip(times["disturbed"], times["ideal"]))}


def parts(stop_time: float, repeat: int) -> dict[str, Any]:
    """The EKF's law alone, jitted and in C (µs per step, the fastest of
    ``repeat`` replays), and the sensors' construction (s, the fastest of
    ``repeat``)."""
    from numba import njit

    from cosim import default_config, simulate
    from cosim.compiled.laws import jit_law, numba_constants, numba_state
    from cosim.estimation.ekf import ExtendedKalmanFilter, ekf
    from cosim.scenario import estimator_block, sensor_blocks
    from fmu import build_fmu
    cfg = default_config().replace(simulation__stop_time=stop_time)
    r = simulate(cfg, "fuzzy", "estimated", fmu_path=build_fmu(), engine="compiled")
    inputs = np.column_stack([np.asarray(r[k]) for k in ExtendedKalmanFilter.inputs])
    times = np.asarray(r.time)
    block = estimator_block(cfg, "estimated")
    law, c, s = jit_law(ekf), numba_constants(block), numba_state(block)

    @njit
    def replay(law, c, s, u, t):
        out = 0.0
        for k in range(u.shape[0]):
            v = u[k]
            out += law(c, s, t[k], v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9],
                       v[10], v[11], v[12], v[13], v[14])[0]
        return out

    replay(law, c, s.copy(), inputs[:10], times[:10])
    best, build = float("inf"), float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        replay(law, c, s.copy(), inputs, times)
        best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        sensor_blocks(cfg)
        build = min(build, time.perf_counter() - t0)
    return {"ekf_law_us_per_step": best / len(times) * 1e6, "ekf_law_run_s": best,
            "ekf_c_law_us_per_step": c_law(block, times, inputs, repeat),
            "sensors_build_s": build, "fixes": int(np.sum(r["pos_new"]))}


def c_law(block, times: np.ndarray, inputs: np.ndarray, repeat: int) -> float:
    """The EKF's law translated to C (``cosim.ccode``, the C loop's flags)
    replayed over ``inputs`` (µs per step, the fastest of ``repeat``)."""
    import ctypes

    from cosim.ccode.build import FLAGS, compile_library
    from cosim.ccode.unit import Unit
    unit = Unit("double", "qc")
    b = unit.add_block("ekf", block)
    text = unit.source() + f"""
double qc_replay_ekf(long n, const double *t, const double *in, double *out);
double qc_replay_ekf(long n, const double *t, const double *in, double *out) {{
    double s[{b.n_state}], acc = 0.0;
    long k;
    int i;
    for (i = 0; i < {b.n_state}; i++) s[i] = {b.initial_state}[i];
    for (k = 0; k < n; k++) {{
        if ({b.call("s", "t[k]", f"in + k * {b.n_inputs}", "out")}) return acc;
        acc += out[0];
    }}
    return acc;
}}
"""
    fn = ctypes.CDLL(str(compile_library({"replay.c": text}, flags=FLAGS))).qc_replay_ekf
    ptr = ctypes.POINTER(ctypes.c_double)
    fn.argtypes, fn.restype = (ctypes.c_long, ptr, ptr, ptr), ctypes.c_double
    t, u = np.ascontiguousarray(times, dtype=float), np.ascontiguousarray(inputs, dtype=float)
    out = np.zeros(b.n_outputs)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(len(t), t.ctypes.data_as(ptr), u.ctypes.data_as(ptr), out.ctypes.data_as(ptr))
        best = min(best, time.perf_counter() - t0)
    return best / len(t) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--stop-time", type=float, default=30.0)
    args = parser.parse_args()
    print(json.dumps({"runs": whole_runs(args.stop_time, args.repeat),
                      "parts": parts(args.stop_time, args.repeat)}, indent=2))


if __name__ == "__main__":
    main()
