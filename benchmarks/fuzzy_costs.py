"""Per-call cost of the fuzzy evaluators, on the same random inputs.

* ``fast``: the project's :class:`controllers.fuzzy.FastEvaluator`, one system
  (the 401 x 401 table with triangle interpolation);
* ``scheduler``: one :class:`~controllers.fuzzy.FuzzyGainScheduler` step, Kp
  and Kd from one lookup (what the co-simulation calls, twice a step);
* ``exact``: :meth:`~controllers.fuzzy.RuleBase.evaluate`, one system (the
  closed-form centroid);
* ``numpy_mamdani``: the NumPy peer's textbook Mamdani inference on a
  discretised output universe, one system (``benchmarks/peers``);
* ``skfuzzy``: scikit-fuzzy's ``ControlSystemSimulation``, one system, built
  with the same membership functions and rules (401-point input universes,
  a 2001-point output universe, centroid).

A whole 30 s run with scikit-fuzzy in the loop (four evaluations a step) is
not run: it is extrapolated from the per-call figure (``skfuzzy_run_s``).

:func:`table_build`: the build of the scheduler's pair of lookup tables (Kp
and Kd, 401 x 401 and the cell centres), from the NumPy exact evaluator and
from the numba-compiled one, in the same process, and their ratio (a tuner
builds a pair per trial). ``python -m benchmarks.fuzzy_costs [--processes N]``
prints it, measured in N processes at once (default 1).
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import time
import warnings

import numpy as np

from controllers.fuzzy import (FAST_GRID, FastEvaluator, FuzzyGainScheduler, build_table,
                               default_rule_bases, exact_grid)

#: evaluations a communication step: Kp and Kd for x and for y
EVALUATIONS_PER_STEP = 4


def per_call(fn, points, repeat: int = 3) -> float:
    """Least over ``repeat`` passes of the mean seconds a call of ``fn(*p)``."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for p in points:
            fn(*p)
        best = min(best, (time.perf_counter() - t0) / len(points))
    return best


def skfuzzy_system(name: str = "kp"):
    """``evaluate(e, de)`` for one rule base, built with scikit-fuzzy."""
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    rb = default_rule_bases()[name]
    e = ctrl.Antecedent(np.linspace(*rb.error_range, 401), "e")
    de = ctrl.Antecedent(np.linspace(*rb.error_rate_range, 401), "de")
    out = ctrl.Consequent(np.linspace(*rb.output_range, 2001), name, defuzzify_method="centroid")
    for var, mfs in ((e, rb.error_mfs), (de, rb.error_rate_mfs), (out, rb.output_mfs)):
        for label, shape in mfs:
            var[label] = fuzz.trimf(var.universe, list(shape))
    e_labels = [lab for lab, _ in rb.error_mfs]
    de_labels = [lab for lab, _ in rb.error_rate_mfs]
    rules = [ctrl.Rule(de[de_labels[i]] & e[e_labels[j]], out[rb.rules[i][j]])
             for i in range(len(de_labels)) for j in range(len(e_labels))]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)

    def evaluate(x, y):
        sim.input["e"] = x
        sim.input["de"] = y
        sim.compute()
        return sim.output[name]

    return evaluate


def measure(n_steps: int, points: int = 20_000, seed: int = 0) -> dict[str, float]:
    """Per-call microseconds of each evaluator, and the extrapolated scikit-fuzzy run.

    Parameters
    ----------
    n_steps : int
        Steps of the benchmark's run, for ``skfuzzy_run_s``.
    points : int
        Random (e, de) inputs for the fast evaluators; the exact and NumPy
        evaluators get ``points // 20``, scikit-fuzzy ``points // 400`` (at
        least 20).

    Returns
    -------
    dict
        ``fast_us scheduler_us exact_us numpy_mamdani_us skfuzzy_us`` and
        ``skfuzzy_run_s`` (s, = skfuzzy_us x 4 evaluations x n_steps),
        ``skfuzzy_speedup`` (skfuzzy_us / fast_us). Without scikit-fuzzy
        (a test-only dependency) its three figures are None and
        ``skfuzzy_missing`` says why.
    """
    from benchmarks.peers.equations import mamdani as peer_mamdani

    rng = np.random.default_rng(seed)
    rbs = default_rule_bases()
    kp = rbs["kp"]
    pts = list(zip(rng.uniform(*kp.error_range, points).tolist(),
                   rng.uniform(*kp.error_rate_range, points).tolist()))
    few = pts[: max(points // 20, 20)]
    fast = FastEvaluator((kp,))
    sched = FuzzyGainScheduler(rbs).step
    mamdani = peer_mamdani("kp")
    out = {
        "fast_us": per_call(fast, pts),
        "scheduler_us": per_call(lambda e, de: sched(0.0, e, de, 0.0, 0.0), pts),
        "exact_us": per_call(kp.evaluate, few),
        "numpy_mamdani_us": per_call(mamdani, few),
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scikit-fuzzy's deprecation warnings
        try:
            sk = skfuzzy_system("kp")
        except ImportError as exc:  # a test-only dependency: pip install -e .[test]
            sk = None
            missing = (f"scikit-fuzzy not measured ({exc}); install it with "
                       "pip install -e '.[test]'")
        else:
            out["skfuzzy_us"] = per_call(sk, pts[: max(points // 400, 20)], repeat=1)
    out = {k: v * 1e6 for k, v in out.items()}
    if sk is None:
        out.update(skfuzzy_us=None, skfuzzy_run_s=None, skfuzzy_speedup=None,
                   skfuzzy_missing=missing)
    else:
        out["skfuzzy_run_s"] = out["skfuzzy_us"] * 1e-6 * EVALUATIONS_PER_STEP * n_steps
        out["skfuzzy_speedup"] = out["skfuzzy_us"] / out["fast_us"]
    return out


def table_build(grid: tuple[int, int] = FAST_GRID, repeat: int = 3) -> dict[str, float]:
    """Seconds to build the tables of the default Kp and Kd rule bases, both ways.

    Each of ``repeat`` rounds builds the pair from NumPy, then from numba
    (:func:`controllers.fuzzy.build_table`); the least of each is kept.

    Returns
    -------
    dict
        ``grid``; ``numpy_s`` and ``numba_s`` (s, the pair); ``speedup``
        (``numpy_s / numba_s``); ``numba_first_s`` (s, this process's first
        compiled call on one point: numba's import and the kernel's load from
        its disk cache, or its compilation when the cache is cold).
    """
    rbs = default_rule_bases()
    t0 = time.perf_counter()
    exact_grid(rbs["kp"], [0.0], [0.0])
    first = time.perf_counter() - t0
    best = {True: math.inf, False: math.inf}
    for _ in range(repeat):
        for compiled in (False, True):
            t0 = time.perf_counter()
            for name in ("kp", "kd"):
                build_table(rbs[name], *grid, compiled=compiled)
            best[compiled] = min(best[compiled], time.perf_counter() - t0)
    return {"grid": list(grid), "numpy_s": best[False], "numba_s": best[True],
            "speedup": best[False] / best[True], "numba_first_s": first}


def table_build_line(tb: dict[str, float]) -> str:
    """One line of :func:`table_build`'s figures."""
    n_e, n_de = tb["grid"]
    return (f"fuzzy table build (Kp + Kd, {n_e} x {n_de}): NumPy {tb['numpy_s']:.3f} s, "
            f"numba {tb['numba_s']:.3f} s ({tb['speedup']:.1f}x; numba's first call in the "
            f"process {tb['numba_first_s']:.2f} s)")


def _table_build_in_a_process(_):
    return table_build()


def main(argv=None) -> int:
    """``python -m benchmarks.fuzzy_costs [--processes N]``: :func:`table_build` in
    N processes at once, a line each."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fuzzy_costs",
                                     description=main.__doc__)
    parser.add_argument("--processes", type=int, default=1,
                        help="processes building at once (default 1)")
    args = parser.parse_args(argv)
    if args.processes < 1:
        parser.error(f"--processes must be >= 1, got {args.processes}")
    if args.processes == 1:
        results = [table_build()]
    else:
        with multiprocessing.get_context("spawn").Pool(args.processes) as pool:
            results = pool.map(_table_build_in_a_process, range(args.processes))
    for k, tb in enumerate(results):
        print(f"process {k + 1}/{args.processes}: {table_build_line(tb)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
