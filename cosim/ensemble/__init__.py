"""Ensembles: many runs over sampled configurations, on Dask (docs/ensembles.md).

``spec`` (the TOML spec and its sampling), ``chunk`` (one task: a chunk of
runs on a worker), ``store`` (the Parquet results folder that survives an
interruption), ``runner`` (:func:`run_ensemble`), ``statistics`` (means,
confidence intervals, paired improvements, Sobol indices) and ``report``
(report.md and the figures).
"""
from __future__ import annotations

import importlib

__all__ = ["run_ensemble", "EnsembleResult", "load_spec", "spec_from_dict", "EnsembleSpec"]

_WHERE = {"run_ensemble": "runner", "EnsembleResult": "runner", "load_spec": "spec",
          "spec_from_dict": "spec", "EnsembleSpec": "spec"}


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'cosim.ensemble' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosim.ensemble.{mod}"), name)
