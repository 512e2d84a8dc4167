"""The ensembles' figures of ``quadcosim bench``: 1000 runs end to end, scaling, memory.

:func:`end_to_end` times ``quadcosim ensemble`` as a user runs it, in a fresh
process: ``runs`` summary runs of the 30 s spiral (``fuzzy``, ``disturbed``,
seeds 0 .. runs - 1) on a local cluster of 2 workers, the cluster's start
and the results folder included; ``warm`` with the compile cache (numba's
loops and the fuzzy tables) as it is, ``cold`` with an empty one.

:func:`scaling` runs the same ensemble on a local cluster of 1 and of 2
worker processes whose workers have already run a chunk (so that only the
runs are timed): runs per second, the parallel efficiency (the 2-worker rate
over twice the 1-worker rate), and each worker's peak memory afterwards (``benchmarks.memory``'s ``VmHWM``).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PRESET = "fuzzy"
SCENARIO = "disturbed"


def spec_text(runs: int, stop_time: float) -> str:
    return (f'[ensemble]\nruns = {runs}\npresets = ["{PRESET}"]\nscenarios = ["{SCENARIO}"]\n'
            f'[ensemble.vary]\n"simulation.seed" = "per_run"\n'
            f"[simulation]\nstop_time = {stop_time!r}\n")


def _cli_run(runs: int, stop_time: float, workers: int, cache: str | None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="quadcosim-bench-ensemble-") as tmp:
        spec = Path(tmp) / "spec.toml"
        spec.write_text(spec_text(runs, stop_time))
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        if cache is not None:
            env["QUADCOSIM_CACHE_DIR"] = cache
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "cosim.commands.cli", "ensemble",
                               "--config", str(spec), "--out", str(Path(tmp) / "out"),
                               "--workers", str(workers), "--no-plots"],
                              cwd=tmp, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"quadcosim ensemble failed ({proc.returncode}): {proc.stderr}")
        import pyarrow.parquet as pq
        table = pq.read_table(Path(tmp) / "out" / "runs.parquet")
        complete = sum(s == "complete" for s in table["status"].to_pylist())
    return {"runs": runs, "workers": workers, "wall_s": wall, "runs_per_s": runs / wall,
            "complete": complete}


def end_to_end(runs: int = 1000, stop_time: float = 30.0, workers: int = 2,
               cold: bool = True, fill: bool = True) -> dict[str, Any]:
    """``quadcosim ensemble`` in a fresh process: ``warm`` (the cache as it
    is, after one small ensemble filled it when ``fill``) and, with ``cold``,
    an empty cache."""
    if fill:
        _cli_run(2 * workers, min(stop_time, 0.1), workers, None)
    out = {"warm": _cli_run(runs, stop_time, workers, None)}
    if cold:
        with tempfile.TemporaryDirectory(prefix="quadcosim-cache-") as cache:
            out["cold"] = _cli_run(runs, stop_time, workers, cache)
    return out


def scaling(runs: int = 1000, stop_time: float = 30.0) -> dict[str, Any]:
    """The ensemble's runs on 1 and 2 warmed-up workers (the module docstring)."""
    import logging

    from distributed import Client, LocalCluster

    from benchmarks.memory import _peak_mb
    from cosim.ensemble.runner import run_ensemble
    from cosim.ensemble.spec import spec_from_dict
    from fmu import build_fmu
    import tomllib
    fmu_path = build_fmu()
    spec = spec_from_dict(tomllib.loads(spec_text(runs, stop_time)))
    out: dict[str, Any] = {"runs": runs}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            warm = spec_from_dict(tomllib.loads(spec_text(2 * workers, 0.1).replace(
                "[ensemble]\n", "[ensemble]\nchunk_size = 1\n")))
            run_ensemble(warm, client, fmu_path=fmu_path)
            t0 = time.perf_counter()
            r = run_ensemble(spec, client, fmu_path=fmu_path)
            wall = time.perf_counter() - t0
            peaks = client.run(_peak_mb)
        out[str(workers)] = {"wall_s": wall, "runs_per_s": runs / wall,
                             "complete": r.statistics["overall"]["complete"],
                             "worker_peak_mb": max(peaks.values())}
    out["efficiency"] = out["2"]["runs_per_s"] / (2 * out["1"]["runs_per_s"])
    return out


PLANNED_VARY = {"simulation.seed": "per_run", "plant.m": {"uniform": [1.35, 1.65]},
                "plant.Ix": {"normal": [0.0015, 0.0001], "clip": [0.001, 0.002]},
                "trajectory.kind": {"choice": ["spiral", "figure_eight"]}}


def planning(runs: int = 100_000, peer: int = 500) -> dict[str, Any]:
    """Seconds per 10^5 sample points to check a spec (``spec_from_dict`` of
    docs/ensembles.md's example: two drawn plant keys, a choice, a per_run
    seed), against its peer in the same process: building every sample's
    configuration (``Config.with_values``, the check before the column-wise
    one of ``cosim.ensemble.samplecheck``), timed on ``peer`` samples."""
    from cosim.ensemble.samplecheck import refusal
    from cosim.ensemble.spec import spec_from_dict
    t0 = time.perf_counter()
    spec = spec_from_dict({"ensemble": {"runs": runs, "vary": PLANNED_VARY}})
    columnwise = (time.perf_counter() - t0) / runs * 1e5
    t0 = time.perf_counter()
    for i, sample in enumerate(spec.samples[:peer]):
        refusal(spec.base, sample, i)
    per_sample = (time.perf_counter() - t0) / peer * 1e5
    return {"runs": runs, "columnwise_s_per_1e5": columnwise,
            "per_sample_s_per_1e5": per_sample, "speedup": per_sample / columnwise}


def measure(runs: int = 1000, stop_time: float = 30.0, cold: bool = True) -> dict[str, Any]:
    """Both figures: ``end_to_end`` and ``scaling``."""
    return {"runs": runs, "stop_time": stop_time, "preset": PRESET, "scenario": SCENARIO,
            "end_to_end": end_to_end(runs, stop_time, cold=cold),
            "scaling": scaling(runs, stop_time)}


if __name__ == "__main__":  # pragma: no cover - a quick look: python -m benchmarks.ensemble
    if sys.argv[1:2] == ["planning"]:  # python -m benchmarks.ensemble planning [RUNS]
        print(json.dumps(planning(*map(int, sys.argv[2:3])), indent=1))
    else:
        print(json.dumps(measure(int(sys.argv[1]) if len(sys.argv) > 1 else 1000), indent=1))
