"""Per-call cost of the fuzzy evaluators and of one full controller step.

Prints figures (not a timed test):

* the fast fuzzy evaluator (the scheduler's step: Kp and Kd from one lookup,
  and FastEvaluator for one system), the exact evaluator, and scikit-fuzzy on
  the same inputs, with the ratios; targets: fast <= 2 us a call and >= 1000x
  faster than scikit-fuzzy;
* one full controller step of the ``fuzzy`` and ``pd`` presets (both
  schedulers, reference attitude, reference derivatives, attitude SMC, thrust
  HSMC, allocation); target <= 7 us.

Run: ``.venv/bin/python benchmarks/bench_controllers.py [--quick]``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.fuzzy import FastEvaluator, FuzzyGainScheduler, default_rule_bases  # noqa: E402
from controllers.presets import build_controller_blocks  # noqa: E402


def per_call(fn, points, repeat=5):
    """Best-of-``repeat`` mean seconds per call of fn(*p) over the points."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for p in points:
            fn(*p)
        best = min(best, (time.perf_counter() - t0) / len(points))
    return best


def skfuzzy_kp():
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    rb = default_rule_bases()["kp"]
    e = ctrl.Antecedent(np.linspace(-1, 1, 401), "e")
    de = ctrl.Antecedent(np.linspace(-10, 10, 401), "de")
    out = ctrl.Consequent(np.linspace(0.8, 1.3, 2001), "kp", defuzzify_method="centroid")
    for var, mfs in ((e, rb.error_mfs), (de, rb.error_rate_mfs), (out, rb.output_mfs)):
        for label, shape in mfs:
            var[label] = fuzz.trimf(var.universe, list(shape))
    labels = [lab for lab, _ in rb.error_mfs]
    rules = [ctrl.Rule(de[labels[i]] & e[labels[j]], out[rb.rules[i][j]])
             for i in range(5) for j in range(5)]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)

    def evaluate(x, y):
        sim.input["e"] = x
        sim.input["de"] = y
        sim.compute()
        return sim.output["kp"]

    return evaluate


def controller_step(blocks):
    """A closure doing one full controller step with fixed, realistic inputs."""
    sx, sy = blocks["scheduler_x"].step, blocks["scheduler_y"].step
    ra, rd = blocks["reference_attitude"].step, blocks["reference_derivatives"].step
    smc, hsmc = blocks["attitude_smc"].step, blocks["thrust_hsmc"].step
    alloc = blocks["allocation"].step

    def step(t, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r):
        x_ref, y_ref, z_ref = math.sin(0.6 * t), -1 + math.cos(0.6 * t), 0.5 * t
        vx_ref, vy_ref, vz_ref = 0.6, -0.1, 0.5
        kp_x, kd_x, _, _ = sx(t, x_ref, vx_ref, x, vx)
        kp_y, kd_y, _, _ = sy(t, y_ref, vy_ref, y, vy)
        phi_ref, theta_ref = ra(t, x_ref, y_ref, vx_ref, vy_ref, x, y, vx, vy, psi,
                                kp_x, kd_x, kp_y, kd_y)
        pd, pdd, td, tdd = rd(t, phi_ref, theta_ref)
        U2, U3, U4, _, _, _ = smc(t, phi, theta, psi, p, q, r, phi_ref, pd, pdd,
                                  theta_ref, td, tdd, 0.5, 0.0, 0.0)
        U1, _, _ = hsmc(t, x, y, z, vx, vy, vz, phi, theta, psi, x_ref, y_ref, z_ref,
                     vx_ref, vy_ref, vz_ref, -0.3, 0.2, 0.0)
        return alloc(t, U1, U2, U3, U4)

    return step


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer points")
    args = ap.parse_args(argv)
    n = 20_000 if args.quick else 200_000
    n_sk = 50 if args.quick else 300
    rng = np.random.default_rng(0)
    pts = list(zip(rng.uniform(-1, 1, n).tolist(), rng.uniform(-10, 10, n).tolist()))
    rbs = default_rule_bases()

    t0 = time.perf_counter()
    sched = FuzzyGainScheduler(rbs)
    build = time.perf_counter() - t0
    ev1 = FastEvaluator((rbs["kp"],))
    sstep = sched.step
    t_sched = per_call(lambda e, d: sstep(0.0, e, d, 0.0, 0.0), pts)
    t_fast1 = per_call(ev1, pts)
    t_exact = per_call(rbs["kp"].evaluate, pts[: n // 20], repeat=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk = skfuzzy_kp()
        t_sk = per_call(sk, pts[:n_sk], repeat=1)

    print(f"fast table build (Kp + Kd, 401 x 401, once per rule base): {build:.2f} s")
    print(f"{'evaluator':48s} {'per call':>10s} {'vs scikit-fuzzy':>16s}")
    rows = [
        ("fast: scheduler.step (Kp and Kd, one lookup)", t_sched, 2 * t_sk),
        ("fast: FastEvaluator, one system", t_fast1, t_sk),
        ("exact: RuleBase.evaluate, one system", t_exact, t_sk),
        ("scikit-fuzzy 0.5 ControlSystemSimulation", t_sk, t_sk),
    ]
    for name, t, ref in rows:
        print(f"{name:48s} {t * 1e6:8.2f} us {ref / t:14.0f}x")
    per_system = t_sched / 2
    ok = per_system <= 2e-6 and t_sk / per_system >= 1000 and t_sched <= 2e-6
    print(f"target fast <= 2 us a call and >= 1000x scikit-fuzzy: "
          f"{'met' if ok else 'NOT met'} (scheduler step {t_sched * 1e6:.2f} us for two "
          f"systems, {t_sk / per_system:.0f}x per system)")

    state_pts = [(k * 1e-3, *rng.normal(0, 0.3, 12).tolist()) for k in range(n // 10)]
    for preset in ("fuzzy", "pd"):
        step = controller_step(build_controller_blocks(preset, 1e-3))
        t_full = per_call(step, state_pts)
        print(f"full controller step, preset {preset!r} (7 blocks, both axes): "
              f"{t_full * 1e6:.2f} us (target <= 7 us: {'met' if t_full <= 7e-6 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
