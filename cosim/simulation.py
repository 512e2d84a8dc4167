"""Co-simulation runs from Python, in one call.

    from cosim import load_config, simulate
    r = simulate(load_config("my.toml"), preset="fuzzy", scenario="ideal")
    r["x"], r["x_ref"], r.rmse()

Two engines run the same declared diagram: ``"python"``, the master
algorithm of :mod:`cosim.master` (the reference; it runs any block), and
``"compiled"``, the loop that :mod:`cosim.compiled` generates from the same
schedule and numba compiles (every block needs a compiled form). ``"auto"``
(the default) takes the compiled engine when it can run the diagram.
:func:`simulate_many` runs many configurations in one process.
"""
from __future__ import annotations

import time as _time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .config import Config, config_from_dict, controller_inputs, load_config
from .diagram import CONTROLLER_SIDE, Diagram, paper_diagram
from .master import DiagramError, run_diagram
from .metrics import AXES, INPUTS, divergence, summarize
from .recorder import SimulationResult
from .scenario import Scenario, controller_blocks, fmu_blocks, plant_ports, scenario_of
from .schema import check_preset, check_scenario, policy_presets

__all__ = ["simulate", "simulate_many", "as_config", "build_diagram", "choose_engine", "ENGINES",
           "RECORD_MODES"]

ENGINES = ("auto", "python", "compiled")
RECORD_MODES = ("full", "summary")


def as_config(config: Config | str | Path | Mapping[str, Any] | None) -> Config:
    """A :class:`Config` from a Config, a TOML path, a dict of tables, or None (defaults)."""
    if isinstance(config, Config):
        return config
    if config is None or isinstance(config, (str, Path)):
        return load_config(config)
    return config_from_dict(dict(config))


def build_diagram(config: Config, preset: str, scenario: str | Scenario,
                  fmu_path: str | Path | None = None, replace: Mapping[str, Any] | None = None,
                  plant: Any = None, controllers: Mapping[str, Any] | None = None) -> Diagram:
    """The paper's diagram for a preset and scenario (its name, or the
    ``Scenario`` resolved from ``config``), with blocks replaced;
    ``controllers``: the preset's blocks, built already (``paper_diagram``)."""
    d = paper_diagram(config, preset, scenario, fmu_path=fmu_path, plant=plant,
                      controllers=controllers)
    for name, block in (replace or {}).items():
        d.replace(name, block)
    return d


def choose_engine(d: Diagram, engine: str = "auto") -> str:
    """``"python"`` or ``"compiled"``: the engine that runs ``d`` for the
    requested ``engine``. ``"compiled"`` raises :class:`DiagramError` naming
    the blocks without a compiled form; ``"auto"`` falls back to the Python
    master for them (and when numba is not installed)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "python":
        return "python"
    try:
        from .compiled.engine import missing_compiled_forms
    except ImportError as exc:  # numba missing
        if engine == "compiled":
            raise DiagramError(f"the compiled engine needs numba: {exc}") from None
        return "python"
    missing = missing_compiled_forms(d)
    if not missing:
        return "compiled"
    if engine == "compiled":
        raise DiagramError("engine='compiled' cannot run block" + "s" * (len(missing) > 1) + " "
                           + ", ".join(f"{m!r} ({type(d.blocks[m]).__name__})" for m in missing)
                           + ": no compiled form; use engine='auto' or 'python'")
    return "python"


def _check_recording(record: str, record_every: int) -> None:
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    if record == "summary" and record_every != 1:
        raise ValueError(f"record_every = {record_every!r} has no effect with record='summary' "
                         "(no row is kept)")


def run(d: Diagram, cfg: Config, engine: str, *, record: str = "full", record_every: int = 1,
        progress: Callable[[int, int], None] | None = None,
        meta: dict[str, Any] | None = None) -> SimulationResult:
    """Run a ready diagram with the chosen engine (``"python"`` or
    ``"compiled"``), and mark a complete run that diverged."""
    sim = cfg["simulation"]
    max_err = sim["max_position_error"]
    meta = {**(meta or {}), "engine": engine}
    if engine == "compiled":
        from .compiled.engine import run_compiled
        result = run_compiled(d, cfg.start_time, cfg.stop_time, cfg.step, record=record,
                              record_every=record_every, max_position_error=max_err,
                              progress=progress, meta=meta)
    else:
        result = run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step, progress=progress,
                             meta=meta)
        result.meta.update(record=record, record_every=record_every, max_position_error=max_err)
        if record != "full" or record_every > 1:  # the figures from every row, then the rows kept
            result.summary = summarize(result, max_err)
            result.data = result.data[::record_every] if record == "full" else result.data[:0]
    if result.complete:
        div = (result.summary["divergence"] if result.summary is not None
               else divergence(result, max_err))
        if div is not None:
            result.status = "diverged"
            result.error = div
    return result


def simulate(config: Config | str | Path | Mapping[str, Any] | None = None, preset: str = "fuzzy",
             scenario: str = "ideal", *, fmu_path: str | Path | None = None,
             replace: Mapping[str, Any] | None = None, diagram: Diagram | None = None,
             progress: Callable[[int, int], None] | None = None,
             raise_on_error: bool = False, engine: str = "auto", record: str = "full",
             record_every: int = 1) -> SimulationResult:
    """Co-simulate one preset in one scenario and return the recorded arrays.

    Parameters
    ----------
    config : a Config, a TOML file, a dict of tables, or None for the defaults
    preset : a name of ``controllers.presets.PRESETS`` (``fuzzy``, ``pd``, ...)
    scenario : ``ideal``, ``disturbed`` (the paper's), ``payload``, ``mismatch``
        (an unknown load), ``wind`` or ``realistic`` (the plant options and the
        wind): ``cosim.schema.SCENARIOS``, each a ``[scenarios.<name>]`` table
    fmu_path : the plant FMU (default: ``fmu.build_fmu()``, built if needed)
    replace : block name -> a block with the same ports (your own controller)
    diagram : a ready diagram (then preset/scenario only label the result)
    progress : callback ``(k, n_steps)`` called every 1000 steps
    raise_on_error : raise ``RuntimeError`` instead of returning a partial
        or diverged result
    engine : ``"auto"`` (compiled when every block has a compiled form, else
        the Python master), ``"python"`` or ``"compiled"``; the result's
        ``meta["engine"]`` says which ran
    record : ``"full"`` (the rows) or ``"summary"`` (no rows: the figures of
        :mod:`cosim.metrics` in ``result.summary``; with the compiled engine
        the memory does not grow with the run's length)
    record_every : with ``"full"``, keep every k-th row (the figures are
        still computed over every communication point)

    A complete run that meets the divergence criterion
    (:func:`cosim.metrics.divergence`) gets ``status = "diverged"`` and
    ``error = {"time", "message"}`` (the first exceedance); its rows are all
    kept.
    """
    cfg = as_config(config)
    check_preset(preset, tables=cfg["presets"])
    check_scenario(scenario)
    _check_recording(record, record_every)
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    d = diagram if diagram is not None else build_diagram(cfg, preset, scenario, fmu_path, replace)
    try:
        chosen = choose_engine(d, engine)
        result = run(d, cfg, chosen, record=record, record_every=record_every, progress=progress,
                     meta={"preset": preset, "scenario": scenario})
    finally:
        plant = d.blocks.get(d.plant) if d.plant else None
        close = getattr(plant, "close", None)
        if diagram is None and close is not None:
            close()
    if raise_on_error and not result.complete:
        if result.status == "diverged":
            raise RuntimeError(f"{preset}/{scenario} {result.error['message']}")
        raise RuntimeError(f"{preset}/{scenario} stopped at t = {result.error['time']:.6g} s: "
                           f"{result.error['message']}")
    return result


def summary_row(result: SimulationResult) -> dict[str, Any]:
    """One run as a flat row: status, message, wall time and the figures of
    :mod:`cosim.metrics` (``rmse_x``, ``max_err_x``, ``rms_U1``,
    ``chattering_U1``, ..., ``saturated_steps``, ``guarded_steps``,
    ``divergence_time``)."""
    m = result.metrics()
    row: dict[str, Any] = {"status": result.status,
                           "message": (result.error or {}).get("message", ""),
                           "wall_s": float(result.meta.get("wall_time", float("nan"))),
                           "engine": result.meta.get("engine")}
    for a in AXES:
        row[f"rmse_{a}"] = m["rmse"][a]
    for a in AXES:
        row[f"max_err_{a}"] = m["max_abs_error"][a]
    for u in INPUTS:
        row[f"rms_{u}"] = m["rms_applied"][u]
    for u in INPUTS:
        row[f"chattering_{u}"] = m["chattering"][u]
    row["saturated_steps"] = m["saturated_steps"]
    row["guarded_steps"] = m["guarded_steps"]
    div = m["divergence"]
    row["divergence_time"] = div["time"] if div else float("nan")
    return row


def simulate_many(configs: Iterable[Config | str | Path | Mapping[str, Any]] | None = None,
                  preset: str = "fuzzy", scenario: str = "ideal", *,
                  base: Config | str | Path | Mapping[str, Any] | None = None,
                  changes: Sequence[Mapping[str, Any]] | None = None,
                  fmu_path: str | Path | None = None, engine: str = "auto",
                  record: str = "summary",
                  progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run many configurations of one preset and scenario in one process.

    Give either ``configs`` (Configs, TOML paths or dicts of tables) or
    ``base`` and ``changes`` (one ``{"table.key": value}`` dict per run, e.g.
    ``{"plant.m": 1.65, "simulation.seed": 7}``). Every configuration is
    validated before the first run. The FMU is extracted and its library
    loaded once; each run gets its own instance, freed after it.

    Returns
    -------
    list of dict
        One row per run, in order (:func:`summary_row`, plus ``run``, the
        run's index): status, message, wall time, engine and the figures.
        A run that fails or diverges is a row with its status, not an error.
    progress : callback ``(runs done, runs)`` after each run
    """
    if (configs is None) == (changes is None):
        raise ValueError("give either configs or base and changes")
    if configs is not None:
        cfgs = [as_config(c) for c in configs]
    else:
        b = as_config(base)
        cfgs = [b.with_values(c) for c in changes]
    check_preset(preset, tables=cfgs[0]["presets"] if cfgs else None)
    check_scenario(scenario)
    _check_recording(record, 1)
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    from .plant import FMUPlant
    if fmu_path is None:
        from fmu import build_fmu
        fmu_path = build_fmu()
    plant = FMUPlant(fmu_path)
    rows = []
    built: dict[str, Any] = {}  # what the controllers are built from -> the preset's blocks
    try:
        for i, cfg in enumerate(cfgs):
            t0 = _time.perf_counter()
            sc = scenario_of(cfg, scenario)  # resolved once per run
            ports = plant_ports(cfg, sc)
            if (plant.inputs, plant.outputs) != ports:  # a plant option changed the ports
                plant.close()
                plant = FMUPlant(fmu_path, inputs=ports[0], outputs=ports[1])
            plant.set_parameters(dict(sc.plant))
            d = build_diagram(cfg, preset, sc, plant=plant, controllers=_controllers(
                built, cfg, preset, sc))
            result = run(d, cfg, choose_engine(d, engine), record=record,
                         meta={"preset": preset, "scenario": scenario})
            row = {"run": i, **summary_row(result)}
            row["wall_s"] = _time.perf_counter() - t0
            rows.append(row)
            if progress is not None:
                progress(i + 1, len(cfgs))
    finally:
        plant.close()
    return rows


def _controllers(built: dict[str, Any], cfg: Config, preset: str, sc: Scenario
                 ) -> dict[str, Any] | None:
    """The controller blocks of ``preset`` in ``cfg``: those of the previous
    run (``built``) while what they are built from stays the same (a seed
    changes, a trajectory: every engine resets the blocks before a run);
    None for a policy preset or a controller-side FMU (no preset blocks)."""
    if preset in policy_presets(cfg["presets"]) or CONTROLLER_SIDE in fmu_blocks(cfg, preset):
        return None
    key = controller_inputs(cfg.data)
    if key not in built:
        built.clear()
        built[key] = controller_blocks(cfg, preset, sc)
    return built[key]
