"""quadcosim's co-simulation: block diagram, master algorithm, scenarios.

    from cosim import load_config, simulate
    r = simulate(load_config("my.toml"), preset="fuzzy", scenario="ideal")
    r["x"], r["x_ref"], r.time, r.rmse()

The parts: the engine at the top (``checks``, ``signals``, ``schema``,
``config``, ``scenario``, ``diagram``, ``master``, ``plant``, ``recorder``,
``metrics``, ``simulation``), the FMU access layer in ``fmi/``, what is left
on disk in ``results/``, the source blocks in ``sources/``, the paper's
experiment in ``experiment/``, the linearisation in ``analysis/``, the
command line in ``commands/`` (docs/architecture.md). Submodules are imported lazily so that
``quadcosim build-fmu`` does not pay for fmpy or matplotlib.
"""
from __future__ import annotations

import importlib

__all__ = [
    "load_config", "default_config", "config_from_dict", "Config", "ConfigError",
    "simulate", "simulate_many", "build_diagram", "SimulationResult", "Diagram", "paper_diagram",
    "run_diagram", "execution_order", "DiagramError", "FMUPlant", "FMUError",
    "make_trajectory", "Disturbance", "MeasurementNoise", "PayloadSchedule", "Wind",
]

_WHERE = {
    "load_config": "config", "default_config": "config", "config_from_dict": "config",
    "Config": "config", "ConfigError": "checks",
    "simulate": "simulation", "simulate_many": "simulation", "build_diagram": "simulation",
    "SimulationResult": "recorder",
    "Diagram": "diagram", "paper_diagram": "diagram",
    "run_diagram": "master", "execution_order": "master", "DiagramError": "master",
    "FMUPlant": "plant", "FMUError": "fmi.instance",
    "make_trajectory": "sources.trajectories", "Disturbance": "sources.disturbances",
    "MeasurementNoise": "sources.noise", "PayloadSchedule": "sources.payload",
    "Wind": "sources.wind",
}


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosim.{mod}"), name)


def __dir__():
    return sorted(list(globals()) + __all__)
