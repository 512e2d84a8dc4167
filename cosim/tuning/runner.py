"""Tuning the structures on equal terms: :func:`tune`.

    from cosim.tuning import tune
    result = tune("configs/tune.toml", out="results/tune")
    result.best["fuzzy"]         # the tuned values of each structure
    result.summary["table"]      # training and held-out test, tuned and published

Each structure of the spec is tuned by its own optuna study
(:mod:`cosim.tuning.study`) with the same budget, objective and training
set. Then the tuned and the published parameters of every structure run the
training and the held-out test sets as four ensembles (``train-tuned``,
``train-published``, ``test-tuned``, ``test-published``, each an ensemble
folder), and the output folder gets ``best.toml``, ``summary.json``,
``report.md`` and the history figure (:mod:`cosim.tuning.report`).
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..checks import ConfigError, read_text
from ..results import OutputError, versions, write_json
from .spec import TuneSpec, load_tune_spec, tune_spec_from_dict
from .structures import Structure
from .study import open_study, optimise, public_url, trial_changes

__all__ = ["tune", "TuneResult", "default_storage", "SETS"]

#: The four evaluation ensembles: (set, parameters).
SETS = (("train", "tuned"), ("train", "published"), ("test", "tuned"), ("test", "published"))
STATE_FILE = "tune.json"


@dataclass
class TuneResult:
    """What :func:`tune` returns."""

    spec: TuneSpec
    best: dict[str, dict[str, Any]]   # structure -> its best trial's parameters
    summary: dict[str, Any]
    path: Path


def default_storage(out: str | Path) -> str:
    """The default optuna storage: ``study.db`` in the output folder."""
    return f"sqlite:///{(Path(out) / 'study.db').resolve()}"


def _check_out(out: Path, spec: TuneSpec) -> None:
    """A new folder, or one this spec's tuning started (then it continues)."""
    state = out / STATE_FILE
    if state.is_file():
        try:
            text = read_text(state, str(state), what="a tuning state")
            stored = json.loads(text)["fingerprints"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputError(f"{state} is damaged ({exc}); choose another --out") from None
        for s in spec.structures:
            fp = stored.get(s.name)
            if fp is not None and fp != spec.objective_fingerprint(s):
                raise ConfigError("--out", str(out),
                                  f"holds a tuning of {s.name} with another objective (base "
                                  "configuration, training set, weights or parameters): "
                                  "choose another --out")
    elif out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise OutputError(f"output folder {out} exists and is not a quadcosim tuning folder "
                          f"(no {STATE_FILE}); choose another --out")


def _write_state(out: Path, spec: TuneSpec, storage: str, study: str) -> None:
    state = out / STATE_FILE
    fingerprints = {}
    if state.is_file():
        fingerprints = json.loads(read_text(state, str(state), what="a tuning state"))[
            "fingerprints"]
    fingerprints.update({s.name: spec.objective_fingerprint(s) for s in spec.structures})
    write_json(state, {"spec": spec.describe(), "spec_data": spec.given,
                       "storage": public_url(storage),
                       "study": study, "fingerprints": fingerprints, "versions": versions()})


#: The lookup table of a tuned rule base is usually off by more than the
#: default's 1e-3 of the output range at some cell centre (the membership
#: corners are off the grid): the local workers do not warn once per trial.
QUIET_TABLES = "ignore:fast fuzzy table:RuntimeWarning"


@contextlib.contextmanager
def _quiet_tables(dask_client, scheduler, workers):
    """A local cluster whose workers ignore the lookup tables' accuracy warning."""
    old = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, (old, QUIET_TABLES)))
    try:
        cm = dask_client(scheduler, workers)
        client = cm.__enter__()
    finally:
        if old is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = old
    try:
        yield client
    finally:
        cm.__exit__(None, None, None)


def _evaluator(spec: TuneSpec, s: Structure, client, fmu_path: Path, engine: str):
    from ..ensemble.runner import columns_of, run_ensemble
    from .study import objective

    def evaluate(params: dict[str, Any]) -> dict[str, Any]:
        t0 = time.perf_counter()
        result = run_ensemble(spec.trial_spec(s, trial_changes(s, params)), client,
                              fmu_path=fmu_path, engine=engine, figures=False)
        out = objective(columns_of(result.table), spec.chattering_weight,
                        spec.divergence_penalty)
        out["wall_s"] = time.perf_counter() - t0
        return out

    return evaluate


def tune(spec: TuneSpec | str | Path | dict | None = None, client: Any = None, *,
         out: str | Path = "results/tune", storage: str | None = None,
         study: str = "quadcosim", scheduler: str | None = None, workers: int | None = None,
         fmu_path: str | Path | None = None, engine: str = "auto", figures: bool = True,
         progress: Callable[[str, int, int, Any, float], None] | None = None,
         stage: Callable[[str], None] | None = None) -> TuneResult:
    """Tune every structure of ``spec``, then evaluate them on the held-out set.

    Parameters
    ----------
    spec : a :class:`TuneSpec`, a tune spec file, a dict of tables, or None
        (the defaults, :data:`cosim.tuning.spec.DEFAULT_TUNE`)
    client : a ``distributed.Client`` (then ``scheduler`` and ``workers`` are not used)
    out : the output folder; the same folder continues the same tuning
    storage : an optuna storage URL (default: ``sqlite:///<out>/study.db``);
        one URL shared by several machines shares their studies
    study : the studies' name prefix: structure ``s`` is the study ``<study>-<s>``
    scheduler, workers : the Dask cluster, as in :func:`cosim.ensemble.run_ensemble`
    fmu_path : the plant FMU (default: ``fmu.build_fmu()``)
    engine : as in :func:`cosim.simulate`
    figures : write the history figure
    progress : callback ``(structure, trials done, budget, study, seconds)``
    stage : callback ``(what is being done)``, for the command's messages

    Returns
    -------
    TuneResult
    """
    from ..ensemble.runner import dask_client
    if spec is None or isinstance(spec, (str, Path)):
        spec = load_tune_spec(spec, key="spec")
    elif isinstance(spec, dict):
        spec = tune_spec_from_dict(spec)
    out = Path(out).expanduser()
    _check_out(out, spec)
    storage = storage or default_storage(out)
    if fmu_path is None:
        from fmu import build_fmu
        fmu_path = build_fmu()
    fmu_path = Path(fmu_path)
    t0 = time.perf_counter()
    stage = stage or (lambda text: None)
    made = _first_made(out)
    studies = _open_studies(spec, out, storage, study, made)
    context = contextlib.nullcontext(client) if client is not None else \
        _quiet_tables(dask_client, scheduler, workers)
    with contextlib.ExitStack() as stack:
        try:
            c = stack.enter_context(context)
        except ConfigError:  # a cluster refused (a Dask setting): no folder left either
            _remove(made)
            raise
        parallel = max(1, sum(c.nthreads().values()))
        for s in spec.structures:
            stage(f"tuning {s.name}")
            show = (lambda d, n, st, t, name=s.name: progress(name, d, n, st, t)) \
                if progress is not None else None
            optimise(spec, s, studies[s.name], _evaluator(spec, s, c, fmu_path, engine),
                     parallel, show)
        best = {s.name: dict(studies[s.name].best_trial.params) for s in spec.structures}
        stage("running the training and test sets")
        ensembles = _evaluate_sets(spec, best, c, out, fmu_path, engine)
    from .report import write_outputs
    summary = write_outputs(out, spec, studies, best, ensembles, storage, study,
                            time.perf_counter() - t0, figures)
    return TuneResult(spec, best, summary, out)


def _first_made(out: Path) -> Path | None:
    """The first of the folders up to ``out`` that do not exist yet (None: ``out`` exists)."""
    if out.exists():
        return None
    made = out.absolute()
    while not made.parent.exists():
        made = made.parent
    return made


def _remove(made: Path | None) -> None:
    if made is not None:
        shutil.rmtree(made, ignore_errors=True)


def _open_studies(spec: TuneSpec, out: Path, storage: str, study: str,
                  made: Path | None) -> dict[str, Any]:
    """Every structure's study, each checked before any trial runs, and
    ``tune.json``; a study refused leaves no output folder that this call
    made (``made``, the first of them)."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        studies = {s.name: open_study(spec, s, storage, f"{study}-{s.name}")
                   for s in spec.structures}
    except ConfigError:
        _remove(made)
        raise
    _write_state(out, spec, storage, study)
    return studies


def _evaluate_sets(spec: TuneSpec, best: dict, client, out: Path, fmu_path: Path,
                   engine: str) -> dict[tuple[str, str], Any]:
    """The four evaluation ensembles, each written as an ensemble folder in ``out``."""
    from ..ensemble.runner import run_ensemble
    from ..ensemble.spec import spec_from_dict
    from ..ensemble.store import PARTIAL, STATE
    tables = spec.tuned_tables(best)
    results = {}
    for name, which in SETS:
        ensemble = getattr(spec, name)
        if which == "tuned":  # a spec of its own, so that its folder can be resumed
            ensemble = spec_from_dict({**tables, "ensemble": ensemble.given["ensemble"]},
                                      spec.source)
        folder = out / f"{name}-{which}"
        stale = folder.with_name(folder.name + PARTIAL)
        if (stale / STATE).is_file():  # left by an interrupted tuning: run it again
            shutil.rmtree(stale)
        results[name, which] = run_ensemble(ensemble, client, out=folder, force=True,
                                            fmu_path=fmu_path, engine=engine, figures=False)
    return results
