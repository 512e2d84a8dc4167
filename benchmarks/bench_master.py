"""Wall time of the 30 s spiral at 1 ms with the ``fuzzy`` preset, and its shares.

    python benchmarks/bench_master.py [--preset fuzzy] [--scenario ideal] [--repeat 5]

Prints (not a timed test):

* the wall time of the whole run (best of ``--repeat``), as ``simulate`` does it;
* the time inside the plant block (FMU: fmi2SetReal + fmi2DoStep +
  fmi2GetReal through ctypes), inside the controller blocks and inside the
  source blocks (trajectory, disturbance, noise), measured in a second run
  with every block's ``step`` wrapped by a timer (timer cost calibrated and
  subtracted);
* the master's own share: the plain wall time minus the blocks' times
  (each the best of ``--repeat`` runs, so the shares are robust to load);
* as a cross-check, the run with every block replaced by a stub that returns
  a constant tuple (the master's cost plus a bare Python call per block).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from cosim import default_config  # noqa: E402
from cosim.master import run_diagram  # noqa: E402
from cosim.simulation import build_diagram  # noqa: E402

CONTROLLERS = ("scheduler_x", "scheduler_y", "reference_attitude", "reference_derivatives",
               "attitude_smc", "thrust_hsmc", "allocation")
SOURCES = ("trajectory", "disturbance", "noise")


class Timed:
    """Wrap a block's step with a perf_counter accumulator."""

    def __init__(self, block):
        self.block = block
        self.inputs = block.inputs
        self.outputs = block.outputs
        self.total = 0.0
        inner = block.step
        clock = time.perf_counter

        def step(t, *u):
            t0 = clock()
            out = inner(t, *u)
            self.total += clock() - t0
            return out

        self.step = step
        for hook in ("start", "initial_outputs", "finish", "close"):
            if hasattr(block, hook):
                setattr(self, hook, getattr(block, hook))

    def reset(self):
        self.block.reset()


class Stub:
    def __init__(self, block):
        self.inputs = block.inputs
        self.outputs = block.outputs
        self._out = tuple(0.0 for _ in block.outputs)

    def reset(self):
        pass

    def step(self, t, *u):
        return self._out


def timer_cost(n=200000):
    clock = time.perf_counter
    acc = 0.0
    f = lambda t: None  # noqa: E731
    t_a = clock()
    for _ in range(n):
        t0 = clock()
        f(0.0)
        acc += clock() - t0
    return acc / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="fuzzy")
    ap.add_argument("--scenario", default="ideal")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from fmu import build_fmu
    fmu = build_fmu()
    cfg = default_config()
    n = cfg.n_steps

    def fresh():
        return build_diagram(cfg, args.preset, args.scenario, fmu_path=fmu)

    # Plain, instrumented and stub runs interleaved, best of --repeat each,
    # so that all three see the same machine load.
    cost = timer_cost()
    walls: list[float] = []
    best: dict[str, float] = {}
    stub = float("inf")
    for _ in range(args.repeat):
        # 1. plain run
        d = fresh()
        t0 = time.perf_counter()
        r = run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step)
        walls.append(time.perf_counter() - t0)
        d.blocks["plant"].close()
        assert r.complete, r.error
        # 2. every block's step timed
        d = fresh()
        for name in list(d.blocks):
            d.blocks[name] = Timed(d.blocks[name])
        run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step)
        d.blocks["plant"].block.close()
        for name, b in d.blocks.items():
            best[name] = min(best.get(name, float("inf")), b.total)
        # 3. stubs: the master with trivial blocks
        d = fresh()
        d.blocks["plant"].close()
        for name in list(d.blocks):
            d.blocks[name] = Stub(d.blocks[name])
        t0 = time.perf_counter()
        run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step)
        stub = min(stub, time.perf_counter() - t0)
    wall = min(walls)
    calls = {name: n + 1 for name in d.blocks}
    calls["plant"] = n
    inner = {name: max(0.0, best[name] - cost * calls[name]) for name in d.blocks}
    fmu_t = inner["plant"]
    ctl_t = sum(inner[b] for b in CONTROLLERS if b in inner)
    src_t = sum(inner[b] for b in SOURCES if b in inner)
    master_t = wall - fmu_t - ctl_t - src_t

    print(f"30 s spiral, {n} steps of {cfg.step * 1e3:g} ms, preset {args.preset}, "
          f"scenario {args.scenario}, {len(d.blocks)} blocks")
    print(f"wall time (best of {args.repeat}): {wall:.3f} s  "
          f"({wall / n * 1e6:.2f} us per step; all: {', '.join(f'{w:.3f}' for w in walls)})")
    for label, t in (("FMU (plant block)", fmu_t), ("controllers", ctl_t),
                     ("sources (trajectory, disturbance)", src_t), ("master", master_t)):
        print(f"  {label:<34} {t:6.3f} s  {100 * t / wall:5.1f} %  {t / n * 1e6:6.2f} us/step")
    print("  per block:")
    for name, t in sorted(inner.items(), key=lambda kv: -kv[1]):
        print(f"    {name:<24} {t:6.3f} s  {t / calls[name] * 1e6:6.2f} us/call")
    print(f"master with stub blocks (generated loop, recorder, stub calls): {stub:.3f} s "
          f"({stub / n * 1e6:.2f} us/step)")
    print(f"target 0.3 s: {'met' if wall <= 0.3 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
