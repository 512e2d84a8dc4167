"""One structure's optimisation: an optuna study whose trials are small ensembles.

:func:`optimise` runs trials until the study holds ``budget`` complete ones,
``parallel`` at a time (one per Dask worker): the sampler is asked for a
trial in this thread, the trial's training ensemble runs through
:func:`cosim.ensemble.run_ensemble` in a helper thread on the shared Dask
client, and its :func:`objective` is told back here, in the order the
trials were asked. The sampler is CMA-ES (``optuna.samplers.CmaEsSampler``,
from the centre of the search space, in log scale for the log parameters)
when every parameter is continuous, TPE (``optuna.samplers.TPESampler``,
multivariate) when the rule consequents, categorical, are tuned too. The
study's first trial is the published values, so the tuned result is never
worse on the training set than the published one.

The study lives in an optuna storage (an SQLite file by default), which
holds its record: every finished trial, written whole when it is told. The
sampler never runs on the storage: it runs on an in-memory copy re-created
from the seed at every start, asked and told in a fixed order
(:class:`_Sequence`), and a trial the record holds is told its stored
outcome instead of being run again. So the study is a function of the seed
and the outcomes only: whatever order the trials finish in, however often
the command was interrupted (the trials running then are run again, with
the same parameters) and whatever the budget of each start, the same
command gives the same trials. A study remembers the fingerprint of its
objective (:meth:`TuneSpec.objective_fingerprint`) and refuses to continue
with another one.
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

__all__ = ["objective", "open_study", "optimise", "finished_trials", "recorded_trials",
           "trial_changes", "public_url"]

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
    """The study ``name`` in ``storage``: created, or continued when its
    objective is the same."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(study_name=name, storage=storage, direction="minimize",
                                    load_if_exists=True)  # the record (its sampler: _Sequence)
    except Exception as exc:  # noqa: BLE001 - optuna's and SQLAlchemy's (a bad URL, no server)
        raise ConfigError("--storage", public_url(storage), "cannot open the study there: "
                          f"{type(exc).__name__}: {public_text(str(exc), storage)}") from None
    fingerprint = spec.objective_fingerprint(s)
    stored = study.user_attrs.get("fingerprint")
    if stored is None:
        study.set_user_attr("fingerprint", fingerprint)
        study.set_user_attr("structure", s.name)
    elif stored != fingerprint:
        raise ConfigError("--study", name, "that study was started with another objective "
                                           "(base configuration, training set, weights or "
                                           "parameters): choose another --study or --out")
    return study


def finished_trials(study) -> list:
    """The study's complete trials, in order."""
    import optuna
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def recorded_trials(study) -> list:
    """The study's record: its finished trials (complete, or failed with an
    ``error``), in order; trial ``n`` of the record is the sequence's ``n``-th."""
    import optuna
    state = optuna.trial.TrialState
    return [t for t in study.get_trials(deepcopy=False, states=(state.COMPLETE, state.FAIL))
            if t.state == state.COMPLETE or "error" in t.user_attrs]


class _Slot:
    """One trial of the sequence: asked of the sampler, then run (or read from
    the record), then told."""

    def __init__(self, trial, stored):
        self.trial, self.stored, self.future = trial, stored, None


class _Sequence:
    """The study's trials as a sequence that is a function of the seed, the
    ``parallel`` of the study's start and the recorded outcomes only.

    The sampler runs on an in-memory copy of the study, re-created at every
    start: trial ``n`` is asked of it right after trial ``n - parallel`` was
    told (the first ``parallel`` at the start), and trials are told in order.
    A trial the record holds is not run again: its stored outcome is told;
    the others (never run, or running when the command was interrupted) run.
    """

    def __init__(self, spec: TuneSpec, s: Structure, study, parallel: int):
        import optuna
        self.study, self.record = study, recorded_trials(study)
        self.distributions = {p.name: p.distribution() for p in s.parameters}
        self.mirror = optuna.create_study(direction="minimize", sampler=_sampler(spec, s))
        self.mirror.enqueue_trial(s.start())  # the published values first
        self.slots: list[_Slot] = []
        self.asked = 0
        for _ in range(parallel):
            self.ask()

    def ask(self) -> None:
        n, self.asked = self.asked, self.asked + 1
        trial = self.mirror.ask(self.distributions)
        stored = self.record[n] if n < len(self.record) else None
        if stored is not None and stored.params != trial.params:
            raise ConfigError("--study", self.study.study_name,
                              f"its trial {stored.number} is not the one this sampler draws "
                              "there (a study continued by another version, or changed by "
                              "hand): choose another --study or --out")
        self.slots.append(_Slot(trial, stored))

    def tell(self, slot: _Slot, result: dict | None, error: str | None) -> None:
        """Tell ``slot``'s outcome to the sampler and, unless it is recorded
        already, to the storage (one finished trial, written whole)."""
        import optuna
        state = optuna.trial.TrialState
        if slot.stored is None:
            attrs = {"error": error} if result is None else {k: result[k] for k in TRIAL_ATTRS}
            frozen = optuna.trial.create_trial(
                state=state.FAIL if result is None else state.COMPLETE,
                value=None if result is None else result["objective"],
                params=dict(slot.trial.params), distributions=self.distributions,
                user_attrs=attrs)
            with critical():  # a signal waits for the storage's transaction
                self.study.add_trial(frozen)
        if result is None:
            self.mirror.tell(slot.trial, state=state.FAIL)
        else:
            self.mirror.tell(slot.trial, result["objective"])


def _parallel(study, parallel: int) -> int:
    """The ``parallel`` of the study's first start (the sequence depends on it)."""
    stored = study.user_attrs.get("parallel")
    if stored is None:
        study.set_user_attr("parallel", parallel)
        return parallel
    return int(stored)


def optimise(spec: TuneSpec, s: Structure, study, evaluate: Callable[[dict], dict],
             parallel: int, progress: Callable[[int, int, Any, float], None] | None = None
             ) -> None:
    """Run trials of ``s`` until ``study`` has ``spec.budget`` complete ones.

    ``evaluate(params) -> objective dict`` runs one trial's training
    ensemble (in a helper thread), ``parallel`` at a time (the number of the
    study's first start is kept). A trial whose evaluation raises is stored
    failed (its error kept as a user attribute) and does not count; three in
    a row stop the study with that error. A trial is stored when it is told,
    whole; an interruption leaves the finished ones, and the next start asks
    the sampler the same sequence again (:class:`_Sequence`), so that a
    continued study is the study that was never interrupted.
    """
    import optuna
    parallel = _parallel(study, parallel)
    seq = _Sequence(spec, s, study, parallel)
    done, failures, t0 = 0, 0, time.perf_counter()
    pool = cf.ThreadPoolExecutor(max_workers=parallel, thread_name_prefix="quadcosim-trial")
    try:
        while done < spec.budget:
            started = sum(x.stored is not None or x.future is not None for x in seq.slots)
            for slot in seq.slots:  # started in order, as many as the budget needs
                if slot.stored is None and slot.future is None and done + started < spec.budget:
                    slot.future = pool.submit(evaluate, dict(slot.trial.params))
                    started += 1
            slot = seq.slots.pop(0)
            if slot.stored is not None:  # told again as it was
                ok = slot.stored.state == optuna.trial.TrialState.COMPLETE
                result = {"objective": slot.stored.value, **slot.stored.user_attrs} if ok else None
                seq.tell(slot, result, slot.stored.user_attrs.get("error"))
                seq.ask()
                done += ok
                continue
            try:
                result = slot.future.result()
            except Exception as exc:  # noqa: BLE001 - kept in the study, then re-raised
                seq.tell(slot, None, f"{type(exc).__name__}: {exc}")
                seq.ask()
                failures += 1
                if failures >= 3:
                    raise
                continue
            seq.tell(slot, result, None)
            seq.ask()
            done, failures = done + 1, 0
            if progress is not None:
                progress(done, spec.budget, study, time.perf_counter() - t0)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
