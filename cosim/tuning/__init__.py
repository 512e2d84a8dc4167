"""Tuning the controller structures on equal terms, on optuna (docs/tuning.md).

``structures`` (what each structure tunes: parameters, bounds, published
values), ``spec`` (the TOML tune spec: the objective, the training and the
held-out test sets), ``study`` (one structure's optuna study, its trials
run as ensembles on Dask), ``runner`` (:func:`tune`) and ``report``
(best.toml, summary.json, report.md, the history figure).
"""
from __future__ import annotations

import importlib

__all__ = ["tune", "TuneResult", "load_tune_spec", "tune_spec_from_dict", "TuneSpec",
           "STRUCTURES"]

_WHERE = {"tune": "runner", "TuneResult": "runner", "load_tune_spec": "spec",
          "tune_spec_from_dict": "spec", "TuneSpec": "spec", "STRUCTURES": "structures"}


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'cosim.tuning' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosim.tuning.{mod}"), name)
