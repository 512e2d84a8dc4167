"""Peak memory and wall time of a whole command, worker processes included.

    python -m benchmarks.peak_memory [--interval S] [--json FILE] -- COMMAND [ARGS ...]
    python -m benchmarks.peak_memory [--interval S] [--json FILE] compare [COMPARE ARGS ...]

runs COMMAND and samples, every ``--interval`` seconds (default 0.2), the
proportional set size (PSS, ``Pss:`` of ``/proc/PID/smaps_rollup``) of the
command's process and of every process below it (a Dask cluster's nannies
and workers, a multiprocessing pool), summed: memory shared between them
(the interpreter, numpy's and numba's libraries, forked pages) is counted
once over the tree, not once per process as the sum of RSS counts it. It
prints the peak of that sum and when it occurred, what each process held
then, the peak of the summed RSS beside it, and the wall time. (PSS divides
a page among all its sharers, processes outside the tree included: another
interpreter of the same venv lowers the figure slightly. A peak shorter than
the interval can be missed.)

The form ``compare ARGS`` runs ``quadcosim compare ARGS`` through
:data:`DRIVER` (``runpy``, exactly as the command line runs it) in a fresh
interpreter, which marks when each of the experiment's parts starts and
ends: the 42 runs (``runs``), the ``figures``, the seeds' ensemble
(``seeds``, and inside it ``seeds.chunks``, the chunks' runs, and
``seeds.finish``: ``runs.parquet``, the statistics, the figures, the report),
the linearisation (``linearization``), ``summary.json`` and ``report.md``
(``writing``) and ``report.html``; ``rest`` is what none covers (the
interpreter, the imports, the input checks, the FMU probe, the tables
printed). Each part is given with its wall time and the peak PSS sampled
while it ran, and the CPU time the process that ran it (its threads, not
its worker processes) spent in it; ``cpu_s`` is the whole tree's. The
figures and the linearisation run in a forked child beside the seeds'
ensemble: their CPU time is the child's, and ``rest`` is the wall time
that no part covers (parts that overlap count once).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

#: The experiment's parts the driver marks: (part, module, function).
PARTS = (("runs", "cosim.experiment.runner", "run_comparison"),
         ("figures", "cosim.experiment.runner", "_figures"),
         ("seeds", "cosim.experiment.runner", "seed_ensemble"),
         ("seeds.chunks", "cosim.ensemble.runner", "_run_chunks"),
         ("seeds.chunks", "cosim.ensemble.runner", "_run_chunks_in_threads"),
         ("seeds.finish", "cosim.ensemble.runner", "_finish"),
         ("linearization", "cosim.experiment.runner", "_linearization"),
         ("writing", "cosim.experiment.runner", "write_json"),
         ("writing", "cosim.experiment.runner", "write_report"),
         ("report.html", "cosim.report", "write_report_html"))

DRIVER = f"""
import functools, importlib.util, json, os, runpy, sys, time
marks = open(os.environ["QUADCOSIM_MARKS"], "a", encoding="utf-8")
parts = {{}}
for part, module, name in {PARTS!r}:
    parts.setdefault(module, []).append((part, name))

def marked(part, fn):
    @functools.wraps(fn)
    def run(*a, **kw):
        t0, c0 = time.monotonic(), time.process_time()
        try:
            return fn(*a, **kw)
        finally:
            marks.write(json.dumps([part, t0, time.monotonic(), c0, time.process_time()])
                        + "\\n")
            marks.flush()
    return run

class Marker:  # wraps the functions when their module is imported, not before
    def find_spec(self, name, path=None, target=None):
        if name not in parts:
            return None
        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        run_module = spec.loader.exec_module

        def exec_module(module):
            run_module(module)
            for part, fn in parts[name]:
                if hasattr(module, fn):  # another version of the code may lack one
                    setattr(module, fn, marked(part, getattr(module, fn)))
        spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, Marker())
sys.argv = ["quadcosim", "compare", *sys.argv[1:]]
runpy.run_module("cosim.commands.cli", run_name="__main__", alter_sys=True)
"""


def _children() -> dict[int, list[int]]:
    """Every process's children: ppid -> [pid]."""
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                stat = fh.read()
        except OSError:  # ended meanwhile
            continue
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        tree.setdefault(ppid, []).append(int(entry))
    return tree


def _tree(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    tree, found, todo = _children(), [], [pid]
    while todo:
        p = todo.pop()
        found.append(p)
        todo.extend(tree.get(p, ()))
    return found


def _rollup(pid: int) -> tuple[int, int]:
    """(PSS, RSS) of ``pid`` in bytes; (0, 0) for a process that ended."""
    pss = rss = 0
    try:
        with open(f"/proc/{pid}/smaps_rollup", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Pss:"):
                    pss = int(line.split()[1]) * 1024  # the kernel's kB are KiB
                elif line.startswith("Rss:"):
                    rss = int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return pss, rss


def sample(pid: int) -> tuple[float, int, int, int, dict[int, int]]:
    """(time.monotonic(), summed PSS, summed RSS, processes, PSS of each
    process by pid) of ``pid``'s tree."""
    t = time.monotonic()
    pids = _tree(pid)
    sizes = [_rollup(p) for p in pids]
    return (t, sum(s[0] for s in sizes), sum(s[1] for s in sizes), len(pids),
            {p: s[0] for p, s in zip(pids, sizes)})


def measure(argv: list[str], interval: float = 0.2, env: dict[str, str] | None = None,
            marks: Path | None = None) -> dict[str, Any]:
    """Run ``argv`` and sample its process tree every ``interval`` s.

    Returns
    -------
    dict
        ``status``, ``wall_s``, ``cpu_s`` (user and system, the whole tree),
        ``peak_pss_mb`` (MB, 10^6 bytes) and
        ``peak_at_s`` (seconds after the start), ``peak_processes`` (what
        the peak is made of: ``[who, PSS MB]`` per process, largest first,
        ``who`` ``"command"`` or ``"child PID"``), ``peak_rss_mb`` (the summed
        RSS's peak), ``most_processes``, ``samples``, ``timeline`` (every
        sample's seconds and PSS, MB), ``stdout`` and ``stderr``; with ``marks`` (the
        file the driver appends to), ``parts``: per part ``wall_s``,
        ``cpu_s`` (the command's process), ``peak_pss_mb`` and ``spans``
        (its start and end, seconds after the start), and ``rest_s``.
    """
    t0, cpu0 = time.monotonic(), _children_cpu()
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    samples = []
    while proc.poll() is None:
        samples.append(sample(proc.pid))
        time.sleep(interval)
    out, err = proc.communicate()
    wall, cpu = time.monotonic() - t0, _children_cpu() - cpu0
    peak = max(samples, key=lambda s: s[1], default=(t0, 0, 0, 0, {}))
    figures: dict[str, Any] = {
        "command": argv, "status": proc.returncode, "wall_s": wall, "cpu_s": cpu,
        "peak_pss_mb": peak[1] / 1e6, "peak_at_s": peak[0] - t0,
        "peak_processes": [["command" if p == proc.pid else f"child {p}", size / 1e6]
                           for p, size in sorted(peak[4].items(), key=lambda i: -i[1])],
        "peak_rss_mb": max((s[2] for s in samples), default=0) / 1e6,
        "most_processes": max((s[3] for s in samples), default=0), "samples": len(samples),
        "timeline": [[round(s[0] - t0, 2), round(s[1] / 1e6, 1)] for s in samples],
        "stdout": out, "stderr": err[-4000:]}
    if marks is not None:
        figures.update(_parts(marks, samples, wall, t0))
    return figures


def _children_cpu() -> float:
    """User and system CPU seconds of the ended children (and theirs, waited for)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _parts(marks: Path, samples: list, wall: float, t0: float) -> dict[str, Any]:
    """Each marked part's wall time and peak PSS (a part marked twice adds up)."""
    parts: dict[str, dict[str, float]] = {}
    top = []  # the spans of the parts that do not nest in another
    lines = marks.read_text(encoding="utf-8").splitlines() if marks.is_file() else []
    for part, a, b, c0, c1 in (json.loads(line) for line in lines):
        p = parts.setdefault(part, {"wall_s": 0.0, "cpu_s": 0.0, "peak_pss_mb": 0.0,
                                    "spans": []})
        p["wall_s"] += b - a
        p["spans"].append([round(a - t0, 2), round(b - t0, 2)])
        p["cpu_s"] += c1 - c0
        during = [s[1] for s in samples if a <= s[0] <= b]
        p["peak_pss_mb"] = max(p["peak_pss_mb"], max(during, default=0) / 1e6)
        if "." not in part:
            top.append((a, b))
    return {"parts": parts, "rest_s": wall - covered(top)}


def covered(spans: list[tuple[float, float]]) -> float:
    """The length of the union of the ``(start, end)`` spans: the parts that
    run at once (the figures and the linearisation beside the seeds) count once."""
    total, end = 0.0, -math.inf
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def measure_compare(args: list[str], interval: float = 0.2) -> dict[str, Any]:
    """:func:`measure` of ``quadcosim compare ARGS`` through :data:`DRIVER`,
    with its parts."""
    with tempfile.TemporaryDirectory(prefix="quadcosim-peak-memory-") as tmp:
        marks = Path(tmp) / "marks.jsonl"
        env = {**os.environ, "QUADCOSIM_MARKS": str(marks)}
        return measure([sys.executable, "-c", DRIVER, *args], interval, env, marks)


def lines(figures: dict[str, Any]) -> list[str]:
    """The figures as the lines printed."""
    out = [f"wall {figures['wall_s']:.1f} s, CPU {figures['cpu_s']:.1f} s, peak PSS {figures['peak_pss_mb']:.0f} MB at "
           f"{figures['peak_at_s']:.1f} s (summed RSS {figures['peak_rss_mb']:.0f} MB), "
           f"at most {figures['most_processes']} processes, {figures['samples']} samples, "
           f"exit {figures['status']}"]
    if len(figures["peak_processes"]) > 1:
        out.append("  at the peak: " + ", ".join(f"{who} {mb:.0f} MB"
                                                 for who, mb in figures["peak_processes"]))
    for part, p in figures.get("parts", {}).items():
        out.append(f"  {part:<14} {p['wall_s']:6.1f} s  CPU here {p['cpu_s']:6.1f} s  "
                   f"peak PSS {p['peak_pss_mb']:5.0f} MB")
    if "rest_s" in figures:
        out.append(f"  {'rest':<14} {figures['rest_s']:6.1f} s")
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.peak_memory",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--interval", type=float, default=0.2, metavar="S")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the figures (and the command's output) there")
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give a COMMAND, or compare [ARGS]")
    if command[0] == "compare":
        figures = measure_compare(command[1:], args.interval)
    else:
        figures = measure(command, args.interval)
    print("\n".join(lines(figures)))
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=1), encoding="utf-8")
    return 0 if figures["status"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
