"""The paper's claim, defined once: Fuzzy-PD-SMC-HSMC lowers the x and y RMSE
by at least 40 % against PD-SMC-HSMC, with the z RMSE not worse by more
than 10 %.

:func:`meets_claim` is the rule on three improvements; :func:`claim` applies
it per scenario of a comparison (``quadcosim compare``: a scenario whose run
did not complete is undetermined), :func:`claim_holds` per sample of an
ensemble (:mod:`cosim.ensemble.statistics`: a share needs a yes or no). This
module imports nothing of cosim.
"""
from __future__ import annotations

from typing import Any, Mapping

__all__ = ["CLAIM_XY", "CLAIM_Z", "CRITERION", "TOLERANCE", "improvement", "meets_claim", "claim_holds",
           "claim", "claim_verdict"]

CLAIM_XY = 40.0  # %: the paper's claim: x and y RMSE at least 40 % lower than pd's
CLAIM_Z = 10.0   # %: and z RMSE not more than 10 % worse
#: the claim in words (compare's table and report)
CRITERION = (f"x and y RMSE lowered by >= {CLAIM_XY:g} % vs pd; "
             f"z RMSE not worse by more than {CLAIM_Z:g} %")
#: percentage points within which a threshold counts as met (the rounding of
#: the ratio: 0.6 of pd's RMSE is 40 % better)
TOLERANCE = 1e-9


def improvement(base: float, new: float) -> float:
    """Reduction of ``new`` against ``base`` in percent (positive: better)."""
    return 100.0 * (base - new) / base if base else float("nan")


def meets_claim(x: float, y: float, z: float) -> bool:
    """Do the RMSE improvements over the baseline ``x``, ``y``, ``z`` (%,
    :func:`improvement`) meet the claim?

    x and y at least :data:`CLAIM_XY`, z at least ``-CLAIM_Z``, each to
    within :data:`TOLERANCE`; an improvement that cannot be computed (NaN)
    does not.
    """
    return bool(x >= CLAIM_XY - TOLERANCE and y >= CLAIM_XY - TOLERANCE
                and z >= -CLAIM_Z - TOLERANCE)


def claim_holds(base_complete: bool, preset_complete: bool,
                improvement: Mapping[str, float]) -> bool:
    """Does the paper's claim hold for one sample of an ensemble?

    Both runs complete: :func:`meets_claim` on the improvements
    ``improvement["rmse_x"]``, ``["rmse_y"]``, ``["rmse_z"]`` (%, 100 (base -
    preset) / base; NaN where a metric was not measured or the baseline's
    RMSE is 0). The preset's run not complete: not held. The baseline's run
    not complete but the preset's is: held (the preset tracked where the
    baseline did not).
    """
    if not preset_complete:
        return False
    if not base_complete:
        return True
    return meets_claim(improvement["rmse_x"], improvement["rmse_y"], improvement["rmse_z"])


def claim(results, status: dict[str, dict[str, str]] | None = None) -> dict[str, Any]:
    """Does fuzzy lower x, y RMSE by >= 40 % vs pd, with z not worse by > 10 %?

    ``results[scenario][preset]`` is an RMSE dict ``{"x", "y", "z"}``;
    ``status[scenario][preset]`` the run's status (default: all complete).
    A scenario whose ``fuzzy`` or ``pd`` run is not complete (stopped early,
    or diverged) is *undetermined*: its ``holds`` is None, and the claim as a
    whole holds only if every scenario holds. ``holds`` is True, False (a
    scenario that was decided does not hold) or None (undetermined:
    ``reason`` names the runs that did not complete, or the preset missing
    when ``[compare] presets`` leaves out ``fuzzy`` or ``pd``).
    """
    out: dict[str, Any] = {"criterion": CRITERION, "scenarios": {}}
    status = status or {}
    decided_false = False
    incomplete: list[str] = []
    for scenario, runs in results.items():
        if "fuzzy" not in runs or "pd" not in runs:
            continue
        f, b = runs["fuzzy"], runs["pd"]
        imp = {a: improvement(b[a], f[a]) for a in ("x", "y", "z")}
        st = {p: status.get(scenario, {}).get(p, "complete") for p in ("fuzzy", "pd")}
        bad = [p for p in ("fuzzy", "pd") if st[p] != "complete"]
        entry: dict[str, Any] = {"improvement_percent": imp}
        if bad:
            entry["holds"] = None
            entry["reason"] = ("run " + ", ".join(f"{p}/{scenario} ({st[p]})" for p in bad)
                               + " did not complete")
            incomplete += [f"{p}/{scenario}" for p in bad]
        else:
            entry["holds"] = meets_claim(imp["x"], imp["y"], imp["z"])
            decided_false = decided_false or not entry["holds"]
        out["scenarios"][scenario] = entry
    if not out["scenarios"]:
        out["holds"] = None
        missing = [p for p in ("fuzzy", "pd") if not any(p in runs for runs in results.values())]
        out["reason"] = (f"the presets do not include {' and '.join(missing)}: the claim compares "
                         "fuzzy with pd" if missing else "no scenario has both a fuzzy and a pd run")
    elif decided_false:
        out["holds"] = False
    elif incomplete:
        out["holds"] = None
        out["reason"] = f"run {', '.join(incomplete)} did not complete"
    else:
        out["holds"] = True
    return out


def claim_verdict(c: dict[str, Any]) -> str:
    """``HOLDS``, ``DOES NOT HOLD`` or ``UNDETERMINED (<reason>)``."""
    if c["holds"] is None:
        return f"UNDETERMINED ({c.get('reason', 'a run did not complete')})"
    return "HOLDS" if c["holds"] else "DOES NOT HOLD"
