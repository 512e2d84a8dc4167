"""The paper's experiment, ``quadcosim compare`` (docs/cosim.md).

``claim`` (the paper's claim, defined once; the ensembles' statistics use
it too), ``comparison`` (the paper's Tables 4 and 5, the runs of every
preset in every scenario, the summary, the robustness rows), ``seeds`` (the
claim over disturbance seeds, an ensemble), ``figures`` (the paper's
figures, also those of ``quadcosim run``), ``report`` (the tables as text
and ``report.md``), ``memory`` (the freed heap handed back to the system)
and ``runner`` (:func:`run_experiment`: all of it into one folder). The
function :func:`~cosim.experiment.claim.claim` is not exported here:
``cosim.experiment.claim`` is its module.
"""
from __future__ import annotations

import importlib

__all__ = ["run_experiment", "run_comparison", "comparison_summary", "claim_verdict",
           "claim_holds", "PAPER", "format_table", "format_robustness", "format_seeds",
           "write_report"]

_WHERE = {"run_experiment": "runner", "run_comparison": "comparison",
          "comparison_summary": "comparison", "PAPER": "comparison", "claim_verdict": "claim",
          "claim_holds": "claim", "format_table": "report", "format_robustness": "report",
          "write_report": "report", "format_seeds": "seeds"}


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'cosim.experiment' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosim.experiment.{mod}"), name)
