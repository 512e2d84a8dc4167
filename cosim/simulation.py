"""One co-simulation run from Python, in one call.

    from cosim import load_config, simulate
    r = simulate(load_config("my.toml"), preset="fuzzy", scenario="ideal")
    r["x"], r["x_ref"], r.rmse()
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

from .config import Config, check_preset, check_scenario, config_from_dict, load_config
from .diagram import Diagram, paper_diagram
from .master import run_diagram
from .recorder import SimulationResult

__all__ = ["simulate", "as_config", "build_diagram"]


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
    raise_on_error : raise ``RuntimeError`` instead of returning a partial result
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
    if raise_on_error and not result.complete:
        raise RuntimeError(f"{preset}/{scenario} stopped at t = {result.error['time']:.6g} s: "
                           f"{result.error['message']}")
    return result
