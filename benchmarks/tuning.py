"""The tuning's figures of ``quadcosim bench``: trials per second of a study.

:func:`measure` tunes each structure of ``STRUCTURES`` for ``trials`` trials
with :func:`cosim.tuning.tune`, on a local cluster of 2 workers (started
once, not timed), with the default training set (20 runs of the 30 s
spiral, ``disturbed``) and a 2-run test set. It reports, per structure:

``trials_s``
    the wall time of the trials, from the first ask to the last tell (the
    optuna storage, an SQLite file, included);
``s_per_trial``
    that over the trials: the time one trial of 20 runs costs in a study;
``trial_latency_s``
    the median of the trials' own wall times (one trial runs on one worker
    while the other worker runs the next, so this is the latency under load).
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

STRUCTURES = ("pd", "fuzzy")
TRIALS = 200
TRAIN_RUNS = 20


def spec(structure: str, trials: int, stop_time: float) -> dict[str, Any]:
    from cosim.tuning.spec import DEFAULT_TUNE
    return {"simulation": {"stop_time": stop_time},
            "tune": {"structures": [structure], "budget": trials,
                     "train": {**DEFAULT_TUNE["train"], "runs": TRAIN_RUNS},
                     "test": {**DEFAULT_TUNE["test"], "runs": 2}}}


def measure(trials: int = TRIALS, stop_time: float = 30.0) -> dict[str, Any]:
    """Tune each structure for ``trials`` trials; the figures of the module docstring."""
    import optuna

    from cosim.ensemble.runner import dask_client
    from cosim.tuning import tune
    from fmu import build_fmu
    fmu_path = build_fmu()
    out: dict[str, Any] = {"trials": trials, "train_runs": TRAIN_RUNS, "stop_time": stop_time,
                           "workers": 2}
    with dask_client(workers=2) as client, tempfile.TemporaryDirectory(
            prefix="quadcosim-bench-tune-") as tmp:
        for name in STRUCTURES:
            marks: list[float] = []
            t0 = time.perf_counter()
            result = tune(spec(name, trials, stop_time), client, out=Path(tmp) / name,
                          fmu_path=fmu_path, figures=False,
                          progress=lambda s, d, n, st, t: marks.append(time.perf_counter()))
            study = optuna.load_study(study_name=f"quadcosim-{name}",
                                      storage=result.summary["storage"])
            walls = [t.user_attrs["wall_s"] for t in study.trials if "wall_s" in t.user_attrs]
            trials_s = marks[-1] - t0 if marks else float("nan")
            out[name] = {"trials_s": trials_s, "s_per_trial": trials_s / trials,
                         "trial_latency_s": statistics.median(walls),
                         "best_objective": result.summary["structures"][name]["best"]["objective"],
                         "published_objective":
                             result.summary["structures"][name]["published_objective"]}
    return out


def lines(report: dict[str, Any]) -> list[str]:
    """The terminal lines of the figures."""
    out = ["", f"quadcosim tune, {report['trials']} trials of {report['train_runs']} runs "
               f"({report['stop_time']:g} s, disturbed) per structure on 2 workers:"]
    for name in STRUCTURES:
        e = report[name]
        out.append(f"  {name}: {e['trials_s']:.0f} s, {e['s_per_trial']:.2f} s a trial "
                   f"(one trial's own wall time {e['trial_latency_s']:.2f} s); objective "
                   f"{e['published_objective']:.4g} published -> {e['best_objective']:.4g} m")
    return out
