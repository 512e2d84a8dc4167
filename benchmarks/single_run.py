"""The time a user waits for one ``quadcosim run``, and where it goes.

:data:`DRIVER` is a program for a fresh interpreter,

    python -c DRIVER run ARGUMENTS

that runs the command line exactly as ``python -m cosim.commands.cli run
ARGUMENTS`` does (``runpy``; :func:`measure`: ``--preset fuzzy --scenario
ideal --no-plots``) after a prelude that times two library functions and the
import of the command's module, and prints one JSON line last: the time from
the prelude's start to the command's end split into ``imports_s`` (the
command's modules: ``cosim.commands.run`` and what it imports, the fuzzy
tables' module and ``cosim.simulation``, which the command imports anyway),
``inputs_s`` (the dispatcher's own import and the arguments, the
configuration and its checks, the FMU probe, the output folder),
``tables_s`` (every :class:`~controllers.fuzzy.FastEvaluator` table read or
built, wherever it happens), ``simulation_s`` (``simulate`` without its
tables: the diagram, the loop's library loaded from its cache (the C
target: no numba; the numba target: numba's import too), the loop), ``writing_s`` (from ``simulate``'s return to the command's end: the
signals file, the summary, the line), and ``reported_s``, the run's own wall
time (what the command prints, ``meta["wall_time"]``) and ``target``, the loop's
target (``meta["engine_target"]``: ``c`` or ``numba``); ``tables_built``, the
tables built (not read from a cache); ``imported``, which of :data:`HEAVY`
the command imported. The timers are a call each a table and a run: nothing
measurable. (A program in a child, like a user's ``quadcosim``: the
benchmarks import nothing of ``cosim.commands``.)

:func:`measure` runs it in a fresh interpreter ``repeat`` times after a
warm-up (a warm installation: the FMU built, the loop and the tables in
their caches) and keeps the fastest; ``interpreter_s`` is the rest of the
process's wall time (the interpreter's start-up and exit). Beside it, in the
same session: ``python -c "import numpy, fmpy"`` (the floor of a Python tool
on fmpy) and ``quadcosim --help``, the fastest of ``repeat`` each.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.project import PRESET, SCENARIO

ROOT = Path(__file__).resolve().parents[1]
#: the packages reported when the command imported them: those a run without
#: figures must not import (pandas: pyarrow's ``pa.array`` would), then numba (the
#: compiled engine's numba target, or a table built) and SciPy
HEAVY = ("dask", "distributed", "optuna", "SALib", "pyarrow.dataset", "matplotlib", "pandas",
         "numba", "scipy")

DRIVER = f"""
import importlib, json, runpy, sys, time
clock = time.perf_counter
t0 = clock()
from controllers.fuzzy import tables
from cosim import simulation
spent = {{"imports": clock() - t0, "tables": 0.0, "built": 0}}
marks = {{}}
read_or_build, build = tables.FastEvaluator._table, tables.build_table
simulate, import_module = simulation.simulate, importlib.import_module

def timed_table(self, rb):
    t = clock()
    try:
        return read_or_build(self, rb)
    finally:
        spent["tables"] += clock() - t

def counted_build(*a, **kw):
    spent["built"] += 1
    return build(*a, **kw)

def timed_simulate(*a, **kw):
    marks["start"], marks["tables_before"] = clock(), spent["tables"]
    result = simulate(*a, **kw)
    marks["end"], marks["reported"] = clock(), result.meta["wall_time"]
    marks["target"] = result.meta.get("engine_target")
    return result

def timed_import(name, *a):  # the dispatcher's import of the command's module only
    t = clock()
    try:
        return import_module(name, *a)
    finally:
        if name == "cosim.commands.run":
            spent["imports"] += clock() - t

tables.FastEvaluator._table, tables.build_table = timed_table, counted_build
simulation.simulate, importlib.import_module = timed_simulate, timed_import
try:
    runpy.run_module("cosim.commands.cli", run_name="__main__", alter_sys=True)
except SystemExit as exc:
    if exc.code:  # the command failed: its status, its message on stderr
        raise
    status = exc.code
end = clock()
print(json.dumps({{
    "status": status, "driver_s": end - t0, "imports_s": spent["imports"],
    "inputs_s": marks["start"] - t0 - spent["imports"] - marks["tables_before"],
    "tables_s": spent["tables"], "tables_built": spent["built"],
    "simulation_s": marks["end"] - marks["start"] - (spent["tables"] - marks["tables_before"]),
    "writing_s": end - marks["end"], "reported_s": marks["reported"],
    "target": marks["target"],
    "imported": [m for m in {HEAVY!r} if m in sys.modules]}}))
"""


def _timed(args: list[str]) -> tuple[float, str]:
    """Wall time (s) and standard output of a fresh interpreter run with ``args``."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        shown = " ".join("DRIVER" if a == DRIVER else a for a in args)
        raise RuntimeError(f"python {shown} failed (exit {proc.returncode}): "
                           f"{proc.stderr.strip()[-2000:]}")
    return wall, proc.stdout


def measure(stop_time: float = 30.0, repeat: int = 5, engine: str = "auto") -> dict[str, Any]:
    """The wall time of ``quadcosim run`` (fastest of ``repeat`` fresh processes
    after a warm-up) and its split; ``stop_time`` (s) is the run's horizon.

    Returns
    -------
    dict
        ``stop_time engine target wall_s wall_s_all``; ``breakdown`` (the fastest
        run's: ``interpreter_s imports_s inputs_s tables_s simulation_s
        writing_s``, which add up to ``wall_s``, and ``reported_s``);
        ``tables_built``, ``imported`` (the driver's); ``import_numpy_fmpy_s``,
        ``help_s`` and ``ratio_to_import`` (``wall_s / import_numpy_fmpy_s``).
    """
    runs = []
    with tempfile.TemporaryDirectory(prefix="quadcosim-single-run-") as tmp:
        config = Path(tmp) / "run.toml"
        config.write_text(f"[simulation]\nstop_time = {float(stop_time)!r}\n", encoding="utf-8")
        args = ["-c", DRIVER, "run", "--preset", PRESET, "--scenario", SCENARIO,
                "--no-plots", "--config", str(config), "--out", str(Path(tmp) / "out"),
                "--force", "--engine", engine]
        _timed(args)  # the warm-up: the loop compiled, the tables built, if not yet
        for _ in range(repeat):
            wall, out = _timed(args)
            runs.append((wall, json.loads(out.strip().splitlines()[-1])))
    wall, child = min(runs, key=lambda r: r[0])
    parts = ("imports_s", "inputs_s", "tables_s", "simulation_s", "writing_s")
    breakdown = {"interpreter_s": wall - child["driver_s"], **{k: child[k] for k in parts},
                 "reported_s": child["reported_s"]}
    floor = min(_timed(["-c", "import numpy, fmpy"])[0] for _ in range(repeat))
    help_s = min(_timed(["-m", "cosim.commands.cli", "--help"])[0] for _ in range(repeat))
    return {"command": f"quadcosim run --preset {PRESET} --scenario {SCENARIO} --no-plots",
            "stop_time": stop_time, "engine": engine, "target": child["target"], "wall_s": wall,
            "wall_s_all": [w for w, _ in runs], "breakdown": breakdown,
            "tables_built": max(c["tables_built"] for _, c in runs),
            "imported": child["imported"], "import_numpy_fmpy_s": floor, "help_s": help_s,
            "ratio_to_import": wall / floor}


def lines(figures: dict[str, Any]) -> list[str]:
    """The report's lines of :func:`measure`'s figures."""
    b = figures["breakdown"]
    parts = ", ".join(f"{label} {b[key]:.3f} s" for label, key in (
        ("interpreter", "interpreter_s"), ("imports", "imports_s"), ("inputs", "inputs_s"),
        ("tables", "tables_s"), ("simulation", "simulation_s"), ("writing", "writing_s")))
    return ["", f"{figures['command']} ({figures['stop_time']:g} s, engine "
                f"{figures['engine']}, loop target {figures['target']}), fastest of "
                f"{len(figures['wall_s_all'])} fresh processes: {figures['wall_s']:.3f} s wall, "
                f"{figures['ratio_to_import']:.1f}x python -c \"import numpy, fmpy\" "
                f"({figures['import_numpy_fmpy_s']:.3f} s); the run's own time "
                f"{b['reported_s']:.3f} s",
            f"  {parts}; tables built {figures['tables_built']}; quadcosim --help "
            f"{figures['help_s']:.3f} s"]
