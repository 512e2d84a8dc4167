"""One co-simulation run from Python, in one call.

    from cosim import load_config, simulate
    r = simulate(load_config("my.toml"), preset="fuzzy", scenario="ideal")
    r["x"], r["x_ref"], r.rmse()
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .config import Config, check_preset, check_scenario, config_from_dict, load_config
from .diagram import Diagram, paper_diagram
from .master import run_diagram
from .recorder import SimulationResult

__all__ = ["simulate", "as_config", "build_diagram", "divergence", "TILT_LIMIT"]

#: |phi| or |theta| at or beyond this (90 degrees) counts as diverged.
TILT_LIMIT = math.pi / 2


def as_config(config: Config | str | Path | Mapping[str, Any] | None) -> Config:
    """A :class:`Config` from a Config, a TOML path, a dict of tables, or None (defaults)."""
    if isinstance(config, Config):
        return config
    if config is None or isinstance(config, (str, Path)):
        return load_config(config)
    return config_from_dict(dict(config))


def build_diagram(config: Config, preset: str, scenario: str, fmu_path: str | Path | None = None,
                  replace: Mapping[str, Any] | None = None, plant: Any = None) -> Diagram:
    """The paper's diagram for a preset and scenario, with blocks replaced."""
    d = paper_diagram(config, preset, scenario, fmu_path=fmu_path, plant=plant)
    for name, block in (replace or {}).items():
        d.replace(name, block)
    return d


def divergence(result: SimulationResult, max_position_error: float) -> dict[str, Any] | None:
    """The divergence criterion, checked on the recorded rows after a run.

    A run has diverged when the vehicle tilted past 90 degrees (``|phi|`` or
    ``|theta|`` >= pi/2) or a position error ``|x_ref - x|``, ``|y_ref - y|``
    or ``|z_ref - z|`` exceeded ``max_position_error`` (m,
    ``[simulation] max_position_error``). Returns ``{"time", "message"}`` of
    the first row where that happened (the earliest of the signals), or None.
    Signals the result does not have are not checked.
    """
    if not len(result.data):
        return None
    hits = []
    for name in ("phi", "theta"):
        if name in result:
            v = result[name]
            k = np.flatnonzero(np.abs(v) >= TILT_LIMIT)
            if k.size:
                hits.append((int(k[0]), f"|{name}| = {abs(v[k[0]]):.4g} rad >= pi/2 "
                                        "(the vehicle tilted past 90 degrees)"))
    for a in ("x", "y", "z"):
        if a in result and f"{a}_ref" in result:
            e = result[f"{a}_ref"] - result[a]
            k = np.flatnonzero(np.abs(e) > max_position_error)
            if k.size:
                hits.append((int(k[0]), f"|{a}_ref - {a}| = {abs(e[k[0]]):.4g} m > "
                                        f"simulation.max_position_error = {max_position_error:g} m"))
    if not hits:
        return None
    k, what = min(hits, key=lambda h: h[0])
    t = float(result.time[k])
    return {"time": t, "message": f"diverged at t = {t:.6g} s: {what}"}


def simulate(config: Config | str | Path | Mapping[str, Any] | None = None, preset: str = "fuzzy",
             scenario: str = "ideal", *, fmu_path: str | Path | None = None,
             replace: Mapping[str, Any] | None = None, diagram: Diagram | None = None,
             progress: Callable[[int, int], None] | None = None,
             raise_on_error: bool = False) -> SimulationResult:
    """Co-simulate one preset in one scenario and return the recorded arrays.

    Parameters
    ----------
    config : a Config, a TOML file, a dict of tables, or None for the defaults
    preset : a name of ``controllers.presets.PRESETS`` (``fuzzy``, ``pd``, ...)
    scenario : ``ideal`` or ``disturbed``
    fmu_path : the plant FMU (default: ``fmu.build_fmu()``, built if needed)
    replace : block name -> a block with the same ports (your own controller)
    diagram : a ready diagram (then preset/scenario only label the result)
    progress : callback ``(k, n_steps)`` called every 1000 steps
    raise_on_error : raise ``RuntimeError`` instead of returning a partial
        or diverged result

    A complete run that meets the divergence criterion (:func:`divergence`)
    gets ``status = "diverged"`` and ``error = {"time", "message"}`` (the
    first exceedance); its rows are all kept.
    """
    cfg = as_config(config)
    check_preset(preset)
    check_scenario(scenario)
    d = diagram if diagram is not None else build_diagram(cfg, preset, scenario, fmu_path, replace)
    meta = {"preset": preset, "scenario": scenario}
    try:
        result = run_diagram(d, cfg.start_time, cfg.stop_time, cfg.step, progress=progress,
                             meta=meta)
    finally:
        plant = d.blocks.get(d.plant) if d.plant else None
        close = getattr(plant, "close", None)
        if diagram is None and close is not None:
            close()
    if result.complete:
        div = divergence(result, cfg["simulation"]["max_position_error"])
        if div is not None:
            result.status = "diverged"
            result.error = div
    if raise_on_error and not result.complete:
        if result.status == "diverged":
            raise RuntimeError(f"{preset}/{scenario} {result.error['message']}")
        raise RuntimeError(f"{preset}/{scenario} stopped at t = {result.error['time']:.6g} s: "
                           f"{result.error['message']}")
    return result
