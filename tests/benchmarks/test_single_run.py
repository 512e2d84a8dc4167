"""benchmarks/single_run.py's driver: one `quadcosim run` in a fresh process,
its split, and what it reads from the caches (the structure, not the times)."""
import json
import os
import subprocess
import sys
from pathlib import Path

from benchmarks import single_run

ROOT = Path(__file__).resolve().parents[2]


def driver(tmp_path, env, engine="python"):
    config = tmp_path / "run.toml"
    config.write_text("[simulation]\nstop_time = 0.2\n")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", single_run.DRIVER, "run", "--preset",
                           "fuzzy", "--scenario", "ideal", "--no-plots", "--config", str(config),
                           "--out", str(out), "--force", "--engine", engine],
                          cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    figures = json.loads(proc.stdout.strip().splitlines()[-1])
    run = json.loads((out / "summary.json").read_text())["results"]["ideal"]["fuzzy"]
    return figures, {k: v for k, v in run.items() if k != "run"}  # "run": its wall time


def test_the_first_process_builds_the_tables_the_next_reads_them_without_numba(tmp_path):
    """With an empty cache the Python master's run builds Kp and Kd (numba's
    kernel); the next process reads them, imports none of numba, SciPy, dask,
    matplotlib ..., and runs to the same figures."""
    env = {**os.environ, "QUADCOSIM_CACHE_DIR": str(tmp_path / "cache")}
    first, results = driver(tmp_path, env)
    again, results_again = driver(tmp_path, env)
    assert first["status"] == again["status"] == 0
    assert first["tables_built"] == 2 and "numba" in first["imported"]
    assert again["tables_built"] == 0 and "numba" not in again["imported"]
    assert again["imported"] == []  # nor SciPy: the default filter's constants are kept
    assert results_again == results
    parts = ("imports_s", "inputs_s", "tables_s", "simulation_s", "writing_s")
    for figures in (first, again):
        assert all(figures[k] > 0 for k in parts)
        assert sum(figures[k] for k in parts) <= figures["driver_s"] * (1 + 1e-9)
    assert again["tables_s"] < first["tables_s"]


def test_a_failed_command_is_an_error_naming_it_and_its_message():
    import pytest
    with pytest.raises(RuntimeError, match=r"python -c DRIVER run --preset nope failed "
                                           r"\(exit 2\): .*--scenario"):
        single_run._timed(["-c", single_run.DRIVER, "run", "--preset", "nope"])
