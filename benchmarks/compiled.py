"""The project's compiled engine as a contender: ``cosim.simulate(...,
engine="compiled")`` on the FMU, and ``simulate_many`` of summary runs.

:func:`prepare` has the peers' interface: its set-up builds the FMU and the
fuzzy tables and compiles the diagram's loop (or loads it from the disk
cache), so the compile is not part of a run; ``run()`` is one whole
co-simulation as a user does it.
"""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from cosim import simulate
from cosim.simulation import simulate_many

from .project import POSITIONS, PRESET, SCENARIO, config

NAME = "compiled"
DESCRIPTION = ("quadcosim: the compiled engine (its loop in C, or numba without a C compiler), "
               "the same FMU through its C API")


def prepare(stop_time: float, step: float = 1e-3,
            record: str = "full") -> Callable[[], dict[str, np.ndarray]]:
    """Build the FMU, the tables and the compiled loop; return ``run()``.

    ``record="summary"`` runs without rows (``run()`` then returns the RMSE
    only), for the memory figure of a summary run.
    """
    from fmu import build_fmu
    cfg = config(stop_time, step)
    fmu_path = build_fmu()
    simulate(cfg.replace(simulation__stop_time=10 * step), PRESET, SCENARIO, fmu_path=fmu_path,
             engine="compiled", record=record)  # compile, or load from the cache

    def run() -> dict[str, Any]:
        r = simulate(cfg, PRESET, SCENARIO, fmu_path=fmu_path, raise_on_error=True,
                     engine="compiled", record=record)
        if record == "summary":
            return {"rmse": r.rmse()}
        out = {"time": r.time}
        out.update({name: r[name] for name in POSITIONS})
        return out

    return run


def many(stop_time: float, runs: int = 100, step: float = 1e-3) -> dict[str, Any]:
    """``simulate_many`` of ``runs`` summary runs (disturbance seeds 0 ..
    runs - 1 of the ``disturbed`` scenario): wall time, per run, per run-step."""
    from fmu import build_fmu
    cfg = config(stop_time, step)
    fmu_path = build_fmu()
    simulate_many(base=cfg, changes=[{"simulation.seed": 0}], preset=PRESET,
                  scenario="disturbed", fmu_path=fmu_path, engine="compiled")  # warm-up
    t0 = time.perf_counter()
    rows = simulate_many(base=cfg, changes=[{"simulation.seed": s} for s in range(runs)],
                         preset=PRESET, scenario="disturbed", fmu_path=fmu_path,
                         engine="compiled")
    wall = time.perf_counter() - t0
    return {"runs": runs, "wall_s": wall, "per_run_s": wall / runs,
            "us_per_run_step": wall / runs / cfg.n_steps * 1e6,
            "complete": sum(r["status"] == "complete" for r in rows)}


_STARTUP = """
import json, sys, time
from cosim import default_config, simulate
cfg = default_config().replace(simulation__stop_time=0.1)
simulate(cfg, "fuzzy", "ideal", fmu_path=sys.argv[1], engine="python")  # tables, FMU
t0 = time.perf_counter()
simulate(cfg, "fuzzy", "ideal", fmu_path=sys.argv[1], engine="python")
t1 = time.perf_counter()
simulate(cfg, "fuzzy", "ideal", fmu_path=sys.argv[1], engine="compiled")
t2 = time.perf_counter()
print(json.dumps({"python_run_s": t1 - t0, "first_run_s": t2 - t1}))
"""


def startup() -> dict[str, Any]:
    """The compiled engine's start-up in a fresh process, twice with the same
    empty disk cache: the first compiles the paper diagram's loop (``cold``),
    the second loads it (``warm``). Each: ``first_run_s``, the first compiled
    0.1 s run (numba's import, the compile or the load, the run), after the
    fuzzy tables and the FMU were set up by a Python-master run, and
    ``python_run_s``, a second Python-master run for scale."""
    import json
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from fmu import build_fmu
    fmu_path = build_fmu()
    root = Path(__file__).resolve().parents[1]
    out = {}
    with tempfile.TemporaryDirectory(prefix="quadcosim-cache-") as cache:
        env = {**os.environ, "QUADCOSIM_CACHE_DIR": cache}
        for label in ("cold", "warm"):
            proc = subprocess.run([sys.executable, "-c", _STARTUP, str(fmu_path)], cwd=root,
                                  env=env, capture_output=True, text=True, check=True)
            out[label] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out
