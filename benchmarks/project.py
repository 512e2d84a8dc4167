"""The project as a contender: ``cosim.simulate`` on the FMU, and where its time goes.

:func:`prepare` has the peers' interface (``benchmarks/peers``): it returns a
zero-argument ``run()`` doing one whole co-simulation the way a user does it,
``simulate(cfg, "fuzzy", "ideal")`` (diagram built, FMU instantiated, the
master's loop, the divergence check), and the positions it recorded.

:func:`split` runs the same work twice more: once with every block's ``step``
wrapped by a timer (the timer's own cost calibrated and subtracted) and once
with every block replaced by a stub that returns constants. It reports the
time inside the plant block (fmi2SetReal + fmi2DoStep + fmi2GetReal through
ctypes), the controller blocks, the source blocks (trajectory, disturbance)
and, by difference from a plain run, the master itself: its loop and
recording, and the per-run set-up that ``simulate`` does (the diagram, the
FMU's instantiation and initialisation, the result's arrays; about 4 ms).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from cosim import default_config, simulate
from cosim.master import run_diagram
from cosim.simulation import build_diagram

NAME = "project"
DESCRIPTION = "quadcosim: Python master, FMU plant through fmpy (cosim.simulate)"
PRESET = "fuzzy"
SCENARIO = "ideal"

CONTROLLERS = ("scheduler_x", "scheduler_y", "reference_attitude", "reference_derivatives",
               "attitude_smc", "thrust_hsmc", "allocation")
SOURCES = ("trajectory", "disturbance")
POSITIONS = ("x", "y", "z", "x_ref", "y_ref", "z_ref")


def config(stop_time: float, step: float = 1e-3):
    """The benchmark's work: the default configuration (the paper's spiral),
    with the horizon and the communication step given (s)."""
    return default_config().replace(simulation__stop_time=stop_time, simulation__step=step)


def prepare(stop_time: float, step: float = 1e-3) -> Callable[[], dict[str, np.ndarray]]:
    """Build the FMU (if needed) and the fuzzy lookup tables; return ``run()``.

    ``stop_time`` and ``step`` (s) are validated by the configuration
    (``cosim.ConfigError`` names a bad value).
    """
    from cosim.scenario import controller_blocks
    from fmu import build_fmu
    cfg = config(stop_time, step)
    fmu_path = build_fmu()
    controller_blocks(cfg, PRESET)  # builds the fuzzy lookup tables (cached in memory)

    def run() -> dict[str, np.ndarray]:
        r = simulate(cfg, PRESET, SCENARIO, fmu_path=fmu_path, raise_on_error=True,
                     engine="python")
        out = {"time": r.time}
        out.update({name: r[name] for name in POSITIONS})
        return out

    return run


class _Timed:
    """A block whose ``step`` adds its own duration to ``total`` (s)."""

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


class _Stub:
    """A block with the same ports that returns zeros and does nothing else."""

    def __init__(self, block):
        self.inputs = block.inputs
        self.outputs = block.outputs
        self._out = tuple(0.0 for _ in block.outputs)

    def reset(self):
        pass

    def step(self, t, *u):
        return self._out


def _timer_cost(n: int = 200_000) -> float:
    """Seconds one _Timed wrapper adds around a call (two clock reads, one add)."""
    clock = time.perf_counter
    acc = 0.0
    f = lambda t: None  # noqa: E731
    for _ in range(n):
        t0 = clock()
        f(0.0)
        acc += clock() - t0
    return acc / n


def split(stop_time: float, wall_s: float, repeat: int, step: float = 1e-3) -> dict:
    """Where the project's run time goes.

    Parameters
    ----------
    stop_time, step : float
        The work's horizon and communication step (s).
    wall_s : float
        The plain run's wall time (s) measured by the caller; the master's
        share is what remains of it after the blocks' times.
    repeat : int
        Instrumented and stub runs; each block's time is the least over them.

    Returns
    -------
    dict
        ``fmu_s controllers_s sources_s master_s`` (s per run), the same per
        step in microseconds (``*_us_per_step``), ``per_block_us`` (block ->
        microseconds per call) and ``stub_master_s`` (the whole run with stub
        blocks: the master's loop, the recorder and one trivial call a block).
    """
    from fmu import build_fmu
    cfg = config(stop_time, step)
    fmu_path = build_fmu()
    n = cfg.n_steps
    cost = _timer_cost()
    best: dict[str, float] = {}
    stub = float("inf")
    for _ in range(repeat):
        d = build_diagram(cfg, PRESET, SCENARIO, fmu_path=fmu_path)
        for name in list(d.blocks):
            d.blocks[name] = _Timed(d.blocks[name])
        r = run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step)
        d.blocks["plant"].close()
        if not r.complete:
            raise RuntimeError(f"instrumented run stopped: {r.error}")
        for name, b in d.blocks.items():
            best[name] = min(best.get(name, float("inf")), b.total)
        d = build_diagram(cfg, PRESET, SCENARIO, fmu_path=fmu_path)
        d.blocks["plant"].close()
        for name in list(d.blocks):
            d.blocks[name] = _Stub(d.blocks[name])
        t0 = time.perf_counter()
        run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step)
        stub = min(stub, time.perf_counter() - t0)
    # the plant steps n times; every other block also at the last point
    calls = {name: (n if name == "plant" else n + 1) for name in best}
    inner = {name: max(0.0, best[name] - cost * calls[name]) for name in best}
    shares = {
        "fmu_s": inner["plant"],
        "controllers_s": sum(inner[b] for b in CONTROLLERS),
        "sources_s": sum(inner[b] for b in SOURCES if b in inner),
    }
    shares["master_s"] = max(0.0, wall_s - sum(shares.values()))
    out = dict(shares)
    for key, t in shares.items():
        out[key.replace("_s", "_us_per_step")] = t / n * 1e6
    out["per_block_us"] = {name: inner[name] / calls[name] * 1e6 for name in inner}
    out["stub_master_s"] = stub
    return out
