"""The paper's comparison run as SSP archives in libcosim and fmpy (docs/ssp.md).

For each preset (fuzzy, pd) and scenario (ideal, disturbed) it exports the
loop (``cosim.ccode.ssp.export_ssp``), runs it in libcosim
(``CosimExecution.from_ssp_file``) and in fmpy (``simulate_ssp``), and
prints the x/y/z tracking RMSE of both against quadcosim's own run, and the
largest difference of each tool's x, y, z from quadcosim's master with the
same one-step delay (``delayed_diagram``; fmpy's with its zero start too)::

    PYTHONPATH=. python -m benchmarks.export.ssp_loop [--stop-time 30] [--out build/ssp] [--ticks 10]

Figures, not a timed test: tests/ccode/test_ssp.py runs a short version.
"""
from __future__ import annotations

import argparse
import math
import zipfile
from pathlib import Path

import numpy as np

AXES = ("x", "y", "z")


def run_libcosim(ssp: Path, n_steps: int) -> np.ndarray:
    """The plant's x, y, z (m) after each of ``n_steps`` steps of libcosim's
    fixed-step master on the archive (its step from the SSD's annotation),
    recorded by a time-series observer."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer)
    plant = execution.slave_index_from_instance_name("plant")
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    for a in AXES:
        observer.start_time_series(plant, refs[a], CosimVariableType.REAL)
    execution.step(n_steps)
    columns = [observer.time_series_real_samples(plant, refs[a], 1, n_steps) for a in AXES]
    assert all(list(steps) == list(range(1, n_steps + 1)) for _, steps, _ in columns)
    return np.column_stack([values for _, _, values in columns])


def run_fmpy(ssp: Path, start_time: float, stop_time: float, step: float,
             n_steps: int) -> np.ndarray:
    """The plant's x, y, z (m) after each of the first ``n_steps`` steps of
    fmpy's ``simulate_ssp`` (which reads no parameter binding: the plant's
    ``.ssv`` is passed as its parameter set)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    parameters = None
    with zipfile.ZipFile(ssp) as zf:
        if "resources/plant.ssv" in zf.namelist():
            parameters = read_ssv(str(ssp), "resources/plant.ssv")
            for p in parameters.parameters:
                p.name = f"plant.{p.name}"
    result = simulate_ssp(str(ssp), start_time=start_time, stop_time=stop_time,
                          step_size=step, parameter_set=parameters)
    return np.column_stack([result[f"plant.{a}"] for a in AXES])[:n_steps]


def compare(preset: str, scenario: str, cfg, folder: Path, ticks: int = 1,
            tools: tuple[str, ...] = ("libcosim", "fmpy"), check_delay: bool = True) -> dict:
    """quadcosim's run and ``tools``' runs of one loop, exported with ``ticks``
    (``export_ssp``: the archive's step is the run's / ``ticks``), and with
    ``check_delay`` the delayed master's runs: ``{"rmse": {run: (x, y, z)},
    "delay_check": {tool: max |difference| (m)}}``. The tools' rows are
    taken at the run's communication points."""
    from cosim.ccode.ssp import delayed_diagram, export_ssp
    from cosim.master import run_diagram
    from cosim.simulation import build_diagram
    sim = cfg["simulation"]
    ssp = export_ssp(preset, scenario, folder / f"{preset}_{scenario}_{ticks}.ssp", config=cfg,
                     ticks=ticks)
    fine = sim["step"] / ticks

    def quadcosim(delay: bool, zero_start: bool = False):
        d = build_diagram(cfg, preset, scenario)
        if delay:
            delayed_diagram(d, zero_start, ticks)
        r = run_diagram(d, sim["start_time"], sim["stop_time"], fine if delay else sim["step"])
        return np.column_stack([r[a] for a in AXES]), np.column_stack([r[f"{a}_ref"] for a in AXES])

    own, ref = quadcosim(False)
    n = (len(own) - 1) * ticks
    run = {"libcosim": lambda: run_libcosim(ssp, n),
           "fmpy": lambda: run_fmpy(ssp, sim["start_time"], sim["stop_time"], fine, n)}
    rows = {t: run[t]() for t in tools}

    def rmse(x):
        return tuple(float(math.sqrt(np.mean((ref[:, i] - x[:, i]) ** 2))) for i in range(3))

    runs = {"quadcosim": own}
    for tool, r in rows.items():  # row 0: the plant's start, the same in every run
        runs[tool] = np.vstack([own[:1], r[ticks - 1::ticks]])
    checks = {}
    if check_delay:
        for tool, r in rows.items():
            delayed = quadcosim(True, tool == "fmpy")[0]
            checks[tool] = float(np.max(np.abs(delayed[1:] - r)))
    return {"rmse": {k: rmse(v) for k, v in runs.items()}, "delay_check": checks}


def table(results: dict) -> str:
    """The Markdown table of :func:`compare`'s results by (preset, scenario)."""
    lines = ["| preset | scenario | run | RMSE x (m) | RMSE y (m) | RMSE z (m) | "
             "vs quadcosim x/y/z | max abs diff to the delayed master (m) |",
             "|---|---|---|---|---|---|---|---|"]
    for (preset, scenario), r in results.items():
        own = r["rmse"]["quadcosim"]
        for run, e in r["rmse"].items():
            rel = " ".join(f"{(a / b - 1) * 100:+.2f} %" for a, b in zip(e, own))
            check = f"{r['delay_check'][run]:.1e}" if run in r["delay_check"] else ""
            lines.append(f"| {preset} | {scenario} | {run} | {e[0]:.6f} | {e[1]:.6f} | "
                         f"{e[2]:.6f} | {rel} | {check} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=30.0)
    parser.add_argument("--out", type=Path, default=Path("build/ssp"))
    parser.add_argument("--ticks", type=int, default=10,
                        help="the archive's steps per communication step (default 10)")
    args = parser.parse_args(argv)
    from cosim import default_config
    cfg = default_config().replace(simulation__stop_time=args.stop_time)
    results = {(p, s): compare(p, s, cfg, args.out, args.ticks)
               for s in ("ideal", "disturbed") for p in ("fuzzy", "pd")}
    print(table(results))
    for s in ("ideal", "disturbed"):
        for run in ("quadcosim", "libcosim", "fmpy"):
            f, p = results[("fuzzy", s)]["rmse"][run], results[("pd", s)]["rmse"][run]
            print(f"{s} {run}: fuzzy's x/y RMSE {(1 - f[0] / p[0]) * 100:.1f} % / "
                  f"{(1 - f[1] / p[1]) * 100:.1f} % lower than pd's")
    return 0


if __name__ == "__main__":  # pragma: no cover - the command line
    raise SystemExit(main())
