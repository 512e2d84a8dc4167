"""The compiled engine over many runs: no leak, no global state, its compile
cached on disk for the next process."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from cosim import default_config, simulate
from cosim.compiled.engine import run_compiled
from cosim.plant import FMUPlant
from cosim.simulation import build_diagram
from tests.fmu_helpers import fmu_path

ROOT = Path(__file__).resolve().parents[2]


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def test_ten_thousand_instantiate_run_free_cycles_do_not_grow_the_memory():
    cfg = default_config().replace(simulation__stop_time=0.01)
    plant = FMUPlant(fmu_path())
    d = build_diagram(cfg, "fuzzy", "disturbed", plant=plant)
    try:
        for _ in range(300):  # warm-up: compile or load, allocator pools
            run_compiled(d, 0.0, 0.01, 1e-3)
        before = _rss_mb()
        for _ in range(10_000):
            r = run_compiled(d, 0.0, 0.01, 1e-3)
        after = _rss_mb()
    finally:
        plant.close()
    assert r.complete and len(r.time) == 11
    assert after - before < 5.0, (before, after)


def _run(seed: int) -> np.ndarray:
    cfg = default_config().replace(simulation__stop_time=3.0, simulation__seed=seed)
    return simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path(), engine="compiled").data


def test_instances_stepped_in_parallel_threads_give_the_serial_results():
    seeds = [0, 1, 2, 3]
    serial = [_run(s) for s in seeds]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(_run, seeds))
    for a, b in zip(serial, parallel):
        assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(serial[0], serial[1], equal_nan=True)


_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from cosim import default_config, simulate
cfg = default_config().replace(simulation__stop_time=0.5, trajectory__kind="square")
r = simulate(cfg, "pd_error_rate", "disturbed", fmu_path=sys.argv[1], engine="compiled")
loop = [m for n, m in sys.modules.items() if n.startswith("quadcosim_loop_")][0].loop
print(json.dumps({"hits": sum(loop.stats.cache_hits.values()),
                  "misses": sum(loop.stats.cache_misses.values()),
                  "x": r["x"].tolist(), "s": time.perf_counter() - t0}))
"""


def test_a_second_process_loads_the_compiled_loop_from_the_disk_cache(tmp_path):
    env = {**os.environ, "QUADCOSIM_CACHE_DIR": str(tmp_path / "cache"),
           "QUADCOSIM_LOOP_TARGET": "numba"}  # the C target's cache: tests/compiled/test_cloop.py
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", _CHILD, str(fmu_path())], cwd=ROOT, env=env,
                             capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    first, second = runs
    assert (first["hits"], first["misses"]) == (0, 1)
    assert (second["hits"], second["misses"]) == (1, 0)
    assert first["x"] == second["x"]
    assert list((tmp_path / "cache").glob("quadcosim_loop_*.py"))
    assert list((tmp_path / "cache" / "__pycache__").glob("*.nbi"))
