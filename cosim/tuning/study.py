"""One structure's optimisation: an optuna study whose trials are small ensembles.

:func:`optimise` runs trials until the study holds ``budget`` finished ones,
``parallel`` at a time (one per Dask worker): optuna is asked for a trial
in this thread, the trial's training ensemble runs through
:func:`cosim.ensemble.run_ensemble` in a helper thread on the shared Dask
client, and its :func:`objective` is told back here, in the order the
trials were asked (so that the same seed gives the same study whatever the
order the trials finish in). The sampler is
CMA-ES (``optuna.samplers.CmaEsSampler``, from the centre of the search
space, in log scale for the log parameters) when every parameter is continuous, TPE (``optuna.samplers.TPESampler``,
multivariate) when the rule consequents, categorical, are tuned too. The
study's first trial is the published values, so the tuned result is never
worse on the training set than the published one.

The study lives in an optuna storage (an SQLite file by default): a trial
is written there when it finishes, so an interrupted study keeps every
finished trial, and running the same command again continues it. A study
remembers the fingerprint of its objective (:meth:`TuneSpec.objective_fingerprint`)
and refuses to continue with another one.
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import time
from typing import Any, Callable

import numpy as np

from ..checks import ConfigError
from ..results import critical
from .spec import TuneSpec
from .structures import Structure

__all__ = ["objective", "open_study", "optimise", "finished_trials", "trial_changes",
           "public_url"]

#: The attributes every finished trial records (besides its value).
TRIAL_ATTRS = ("rmse_xy", "chattering", "not_complete", "runs", "wall_s")


def objective(cols: dict[str, np.ndarray], chattering_weight: float,
              divergence_penalty: float) -> dict[str, float]:
    """The objective of a trial from its ensemble's columns.

    Per run: ``(rmse_x + rmse_y) / 2 + chattering_weight * (chattering_U2 +
    chattering_U3) / 2`` (m), or ``divergence_penalty`` for a run that did
    not complete (diverged, failed) or whose figures are not finite. The
    objective is the mean over the runs. Also returned: ``rmse_xy`` and
    ``chattering`` (means over the complete runs, NaN if none),
    ``not_complete`` and ``runs``.
    """
    xy = 0.5 * (cols["rmse_x"] + cols["rmse_y"])
    chat = 0.5 * (cols["chattering_U2"] + cols["chattering_U3"])
    ok = (cols["status"] == "complete") & np.isfinite(xy) & np.isfinite(chat)
    per_run = np.where(ok, xy + chattering_weight * chat, divergence_penalty)
    return {"objective": float(per_run.mean()),
            "rmse_xy": float(xy[ok].mean()) if ok.any() else math.nan,
            "chattering": float(chat[ok].mean()) if ok.any() else math.nan,
            "not_complete": int((~ok).sum()), "runs": int(ok.size)}


def trial_changes(s: Structure, params: dict[str, Any]) -> dict[str, Any]:
    """The dotted configuration changes of a trial's parameters."""
    own = s.tables(params)["presets"][s.preset]
    return {f"presets.{s.preset}.{k}": v for k, v in own.items()}


def public_url(storage: str) -> str:
    """``storage`` with its password hidden (for files and messages)."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError
    try:
        return make_url(storage).render_as_string(hide_password=True)
    except ArgumentError:
        return storage


def public_text(text: str, storage: str) -> str:
    """``text`` (a driver's or SQLAlchemy's error) with ``storage``'s password
    hidden, as given or URL-encoded, and without SQLAlchemy's "Background on
    this error" lines: the first line only."""
    from urllib.parse import quote

    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError
    first = (text.strip().splitlines() or [""])[0]
    try:
        password = make_url(storage).password
    except ArgumentError:
        return first
    for secret in {str(password), quote(str(password), safe="")} if password else ():
        first = first.replace(secret, "***")
    return first


def _sampler(spec: TuneSpec, s: Structure):
    import optuna
    if s.continuous:
        return optuna.samplers.CmaEsSampler(seed=spec.seed, n_startup_trials=0,
                                            warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=spec.seed, multivariate=True, n_startup_trials=10)


def open_study(spec: TuneSpec, s: Structure, storage: str, name: str):
    """The study ``name`` in ``storage``: created (its first trial the
    published values), or continued when its objective is the same."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(study_name=name, storage=storage, direction="minimize",
                                    sampler=_sampler(spec, s), load_if_exists=True)
    except Exception as exc:  # noqa: BLE001 - optuna's and SQLAlchemy's (a bad URL, no server)
        raise ConfigError("--storage", public_url(storage), "cannot open the study there: "
                          f"{type(exc).__name__}: {public_text(str(exc), storage)}") from None
    fingerprint = spec.objective_fingerprint(s)
    stored = study.user_attrs.get("fingerprint")
    if stored is None:
        study.set_user_attr("fingerprint", fingerprint)
        study.set_user_attr("structure", s.name)
        study.enqueue_trial(s.start())
    elif stored != fingerprint:
        raise ConfigError("--study", name, "that study was started with another objective "
                                           "(base configuration, training set, weights or "
                                           "parameters): choose another --study or --out")
    _close_stale(study)
    return study


def _close_stale(study) -> None:
    """Trials left running by an interrupted process are failed: they never finished."""
    import optuna
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)


def finished_trials(study) -> list:
    """The study's complete trials, in order."""
    import optuna
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def optimise(spec: TuneSpec, s: Structure, study, evaluate: Callable[[dict], dict],
             parallel: int, progress: Callable[[int, int, Any, float], None] | None = None
             ) -> None:
    """Run trials of ``s`` until ``study`` has ``spec.budget`` complete ones.

    ``evaluate(params) -> objective dict`` runs one trial's training
    ensemble (in a helper thread). A trial whose evaluation raises is told
    failed (its error kept as a user attribute) and does not count; three
    in a row stop the study with that error. On an interruption the
    running trials are told failed, and the finished ones stay stored.
    """
    import optuna
    distributions = {p.name: p.distribution() for p in s.parameters}
    done = len(finished_trials(study))
    t0, failures = time.perf_counter(), 0
    running: dict[cf.Future, Any] = {}  # in the order asked
    pool = cf.ThreadPoolExecutor(max_workers=parallel, thread_name_prefix="quadcosim-trial")
    try:
        while done < spec.budget:
            while len(running) < parallel and done + len(running) < spec.budget:
                with critical():  # a signal waits for the storage's transaction
                    trial = study.ask(distributions)
                running[pool.submit(evaluate, dict(trial.params))] = trial
            # told in the order asked, so that a seed gives the same study
            f = next(iter(running))
            cf.wait([f])
            trial = running.pop(f)
            try:
                result = f.result()
            except Exception as exc:  # noqa: BLE001 - kept in the study, then re-raised
                with critical():
                    trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                failures += 1
                if failures >= 3:
                    raise
                continue
            failures = 0
            with critical():
                for k in TRIAL_ATTRS:
                    trial.set_user_attr(k, result[k])
                study.tell(trial, result["objective"])
            done += 1
            if progress is not None:
                progress(done, spec.budget, study, time.perf_counter() - t0)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        for trial in running.values():
            try:
                study.tell(trial, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
            except Exception:  # noqa: BLE001 - e.g. a locked database: failed at the next start
                pass
