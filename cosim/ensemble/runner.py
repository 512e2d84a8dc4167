"""Running an ensemble on Dask: :func:`run_ensemble`.

    from cosim.ensemble import load_spec, run_ensemble
    result = run_ensemble(load_spec("configs/ensemble_seeds.toml"), out="results/seeds")
    result.table            # pyarrow Table, one row per (sample, preset, scenario)
    result.statistics       # cosim.ensemble.statistics.ensemble_statistics

The runs are cut into chunks (``[ensemble] chunk_size`` runs of one preset
and scenario); each chunk is one Dask task, :func:`cosim.ensemble.chunk.run_chunk`,
which runs them with the compiled engine and summary recording. Without a
``client``: a ``LocalCluster`` of ``workers`` processes (default one per
core), or the cluster whose scheduler is at ``scheduler``
(``tcp://host:8786``): the same code. With ``threads=True`` the same tasks
run on a pool of ``workers`` threads of this process instead, no cluster
(what ``quadcosim compare`` does for its seeds: the compiled loop releases
the GIL, one FMU instance per thread, and no worker process pays the
imports, the loops' loads and their memory again); the rows are the same. The FMU travels to the workers as a
task's data (no shared file system); a worker that dies mid-chunk has its
chunk run again elsewhere, and a chunk's rows are kept once, when its result
reaches this process. With ``out``, each finished chunk is written at once
(:mod:`cosim.ensemble.store`), and ``resume=True`` continues an interrupted
ensemble there.
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from ..checks import ConfigError, regular_file
from ..results import OutputError, check_replaceable, versions, write_json
from .chunk import prepare_fmu, run_chunk
from .spec import EnsembleSpec, key_type, load_spec, spec_from_dict
from .store import MAX_FMU_BYTES, STATE, Store, chunk_plan, table_of

__all__ = ["run_ensemble", "EnsembleResult", "dask_client", "columns_of", "open_store"]

#: Seconds to wait for a first worker at a ``scheduler`` address (unless
#: ``$QUADCOSIM_WORKER_TIMEOUT`` says otherwise: :func:`worker_timeout`).
WORKER_TIMEOUT = 60.0


def worker_timeout() -> float:
    """``$QUADCOSIM_WORKER_TIMEOUT`` (s, a finite number > 0), else :data:`WORKER_TIMEOUT`."""
    return _seconds("QUADCOSIM_WORKER_TIMEOUT", WORKER_TIMEOUT)


#: Longest a run on a Dask worker may take (s) before its isolated process
#: is stopped and the run is ``failed`` (unless ``$QUADCOSIM_RUN_TIMEOUT``
#: says otherwise: :func:`run_timeout`); the paper's 60 s run takes about a
#: second with the compiled engine, a minute with the Python master.
RUN_TIMEOUT = 600.0


def run_timeout() -> float:
    """``$QUADCOSIM_RUN_TIMEOUT`` (s, a finite number > 0), else :data:`RUN_TIMEOUT`."""
    return _seconds("QUADCOSIM_RUN_TIMEOUT", RUN_TIMEOUT)


def _seconds(variable: str, default: float) -> float:
    given = os.environ.get(variable)
    if given is None:
        return default
    try:
        value = float(given)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"${variable}", given, "must be a number of seconds > 0")
    return value


@dataclass
class EnsembleResult:
    """What :func:`run_ensemble` returns."""

    spec: EnsembleSpec
    table: Any  # pyarrow.Table
    statistics: dict[str, Any]
    summary: dict[str, Any]
    path: Path | None = None


def columns_of(table) -> dict[str, Any]:
    """A pyarrow Table as ``{column: numpy array}`` (strings as object arrays)."""
    return {name: table[name].to_numpy(zero_copy_only=False) for name in table.column_names}


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, or of a new
    ``LocalCluster`` with ``workers`` single-threaded worker processes
    (default: one per core), closed at the end."""
    from distributed import Client, LocalCluster
    if scheduler is not None:
        timeout = worker_timeout()
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ConfigError("--scheduler", scheduler, f"cannot reach the Dask scheduler: "
                                                        f"{exc}") from None
        try:
            try:
                client.wait_for_workers(1, timeout=timeout)
            except TimeoutError:
                raise ConfigError("--scheduler", scheduler,
                                  f"no worker joined the scheduler within {timeout:g} s "
                                  "(start some with: dask worker ADDRESS)") from None
            yield client
        finally:
            client.close()
        return
    # The processes log nothing below CRITICAL: what a run or a chunk raises is
    # a row of the table, and a worker that outlives the scheduler when the
    # command is interrupted would print a heartbeat traceback.
    # The worker processes ignore SIGINT, which a terminal's Ctrl-C sends to
    # the whole process group: this process ends them (an ignored signal stays
    # ignored in a child, and Python and asyncio then install no handler).
    main = threading.current_thread() is threading.main_thread()
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.CRITICAL)
    finally:
        if main:
            signal.signal(signal.SIGINT, handler)
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def _fmu_data(blob: bytes) -> bytes:
    """The FMU's bytes as a task's result: every chunk depends on it, and the
    scheduler can compute it again if the worker holding it dies."""
    return blob


def _block_fmus(spec: EnsembleSpec) -> dict[str, tuple[bytes, str]]:
    """The base configuration's ``[blocks.<name>]`` FMUs: name -> (bytes, SHA-256)."""
    from ..scenario import fmu_blocks
    out = {}
    for name, table in fmu_blocks(spec.base).items():
        blob = table["fmu"].read_bytes()
        out[name] = (blob, hashlib.sha256(blob).hexdigest())
    return out


def _kept_blocks(store: Store, state: dict[str, Any]) -> dict[str, Any]:
    """The spec's tables with each ``[blocks.<name>]`` FMU the copy kept in
    the store's ``blocks/`` (checked against its SHA-256 in the state)."""
    import copy
    data = copy.deepcopy(state["spec_data"])
    for name, digest in state.get("block_fmus", {}).items():
        kept = store.work / "blocks" / f"{name}.fmu"
        got = _sha256(kept)
        if got != digest:
            raise ConfigError("--resume", str(store.path),
                              f"{kept} is not the FMU of blocks.{name} the ensemble started "
                              f"with (its SHA-256 is {'missing' if got is None else got[:12] + '...'}"
                              f", {STATE} says {digest[:12]}...): start a new ensemble")
        data["blocks"][name]["fmu"] = str(kept)
    return data


def _state(spec: EnsembleSpec, digest: str, plan: list, force: bool,
           blocks: dict[str, tuple[bytes, str]]) -> dict[str, Any]:
    return {"fingerprint": spec.fingerprint(), "fmu_sha256": digest,
            "block_fmus": {name: d for name, (_, d) in blocks.items()}, "spec": spec.describe(),
            "spec_data": spec.given, "chunks": len(plan), "runs": spec.n_runs, "force": force,
            "versions": versions()}


def open_store(spec: EnsembleSpec | None, out: str | Path, force: bool, resume: bool,
               fmu_path: str | Path | None) -> tuple[Store, EnsembleSpec, Path]:
    """The store (claimed: :meth:`Store.release` gives it up), the spec (a
    resumed one from its state) and the FMU to run."""
    store = Store(out, force=force, resume=resume)
    if not resume:
        return store, spec, Path(fmu_path) if fmu_path is not None else None
    try:
        return store, *_resumed(store, spec, force, fmu_path)
    except BaseException:
        store.release()
        raise


def _resumed(store: Store, spec: EnsembleSpec | None, force: bool,
             fmu_path: str | Path | None) -> tuple[EnsembleSpec, Path]:
    """The checks of a resumed store: its spec against the fingerprint, its
    FMU against the SHA-256 (and ``spec``, ``fmu_path`` if given), the folder
    it will replace; the stored spec and FMU."""
    state = store.state()
    stored = spec_from_dict(_kept_blocks(store, state), state["spec"].get("source"))
    if stored.fingerprint() != state["fingerprint"]:
        raise ConfigError("--resume", str(store.path),
                          f"the spec in {store.work if not store.committed else store.path}/"
                          f"{STATE} does not give the fingerprint recorded there: the file was "
                          "edited, or this installation draws other sample points (another "
                          "SciPy or quadcosim version); start a new ensemble")
    if spec is not None and spec.fingerprint() != state["fingerprint"]:
        raise ConfigError("--resume", str(store.path),
                          f"the ensemble there was started from another spec or configuration "
                          f"({state['spec'].get('source')}); resume it without --config, or "
                          "start a new one")
    fmu = store.fmu
    kept = _sha256(fmu)
    if kept != state["fmu_sha256"]:
        raise ConfigError("--resume", str(store.path),
                          f"{fmu} is not the FMU the ensemble started with (its SHA-256 is "
                          f"{'missing' if kept is None else kept[:12] + '...'}, "
                          f"{STATE} says {str(state['fmu_sha256'])[:12]}...): the folder was "
                          "changed; start a new ensemble")
    if fmu_path is not None and _sha256(Path(fmu_path)) != state["fmu_sha256"]:
        raise ConfigError("--fmu", str(fmu_path), f"is not the FMU the ensemble started with "
                                                  f"(SHA-256 {state['fmu_sha256'][:12]}..., kept "
                                                  f"in {fmu}); resume without --fmu")
    store.force = force or state["force"]
    if not store.committed and store.path.exists():
        if not store.force and store.path.is_dir() and any(store.path.iterdir()):
            raise ConfigError("--resume", str(store.path), "that folder exists and is not "
                                                           "empty: pass --force to replace it "
                                                           "at the end")
        try:
            check_replaceable(store.path, store.force)
        except OutputError as exc:
            raise ConfigError("--resume", str(store.path), str(exc)) from None
    return stored, fmu


def _sha256(path: Path) -> str | None:
    """The SHA-256 of a regular file of at most an FMU's bound, else None."""
    try:
        regular_file(path, "FMU", MAX_FMU_BYTES, "an FMU")
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except (ConfigError, OSError):
        return None


def run_ensemble(spec: EnsembleSpec | str | Path | dict | None, client: Any = None, *,
                 out: str | Path | Store | None = None, force: bool = False, resume: bool = False,
                 scheduler: str | None = None, workers: int | None = None,
                 fmu_path: str | Path | None = None, engine: str = "auto",
                 figures: bool = True, threads: bool = False,
                 progress: Callable[[int, int, float], None] | None = None) -> EnsembleResult:
    """Run every sample point of ``spec`` with every preset in every scenario.

    Parameters
    ----------
    spec : an :class:`EnsembleSpec`, a spec file, a dict of tables, or None
        with ``resume=True`` (the spec stored in ``out``)
    client : a ``distributed.Client`` to run on (then ``scheduler`` and
        ``workers`` are not used)
    out : the output folder (:mod:`cosim.ensemble.store`), or its opened
        ``Store``; None keeps the results in memory only (no resume)
    force : replace an existing quadcosim output at ``out`` when complete
    resume : continue the unfinished ensemble at ``out``; the chunks already
        written are not run again
    scheduler : a Dask scheduler address, e.g. ``tcp://host:8786``
    workers : worker processes of the local cluster, or threads with
        ``threads`` (default: one per core)
    fmu_path : the plant FMU (default: ``fmu.build_fmu()``; a resumed
        ensemble runs the copy in its folder)
    engine : as in :func:`cosim.simulate`
    figures : write the figures (with ``out``)
    threads : run the chunks on ``workers`` threads here, not on Dask
    progress : callback ``(runs done, runs, seconds)`` after each chunk

    Returns
    -------
    EnsembleResult
        ``table`` (one row per run, in the plan's order; see
        ``docs/ensembles.md``), ``statistics``, ``summary`` (as in
        ``summary.json``) and ``path`` (the output folder, or None).
    """
    t_start = time.perf_counter()
    spec = _spec_of(spec, resume, threads and (client is not None or scheduler is not None))
    store, spec, fmu_path = _store_of(spec, out, force, resume, fmu_path)
    try:
        return _execute(spec, store, _plant_fmu(fmu_path), (force, resume, engine, figures),
                        (threads, client, scheduler, workers), progress, t_start)
    finally:
        if store is not None and not isinstance(out, Store):  # opened here
            store.release()


def _execute(spec: EnsembleSpec, store: Store | None, fmu_path: Path, options: tuple,
             cluster: tuple, progress: Callable[[int, int, float], None] | None,
             t_start: float) -> EnsembleResult:
    """:func:`run_ensemble` once the store is open: ``options`` its ``force,
    resume, engine, figures``, ``cluster`` its ``threads, client, scheduler,
    workers``."""
    force, resume, engine, figures = options
    plan = chunk_plan(spec.runs, spec.presets, spec.scenarios, spec.chunk_size)
    types = {k: key_type(k) for k in spec.varied}
    if store is not None and store.committed:  # resumed a complete one: read it
        return _read_finished(spec, store)
    blob = fmu_path.read_bytes()
    digest = hashlib.sha256(blob).hexdigest()
    blocks = _block_fmus(spec)
    owner = {"fingerprint": spec.fingerprint(), "fmu_sha256": digest}
    done = _begin(store, spec, (digest, owner, types), plan, force, resume, fmu_path, blocks)
    chunks: dict[int, Any] = {}
    sizes = [b - a for _, _, a, b in plan]
    total = sum(sizes)
    runs_done = sum(sizes[i] for i in done)
    if progress is not None:
        progress(runs_done, total, time.perf_counter() - t_start)

    def keep(i: int, table) -> None:
        """A finished chunk's rows: into the store (or memory), and the progress."""
        nonlocal runs_done
        if store is not None:
            store.write_chunk(i, table, owner)
        else:
            chunks[i] = table
        runs_done += sizes[i]
        if progress is not None:
            progress(runs_done, total, time.perf_counter() - t_start)

    todo = [i for i in range(len(plan)) if i not in done]
    if todo:
        _run_todo((spec, plan, todo, (blob, digest), blocks, engine, types, keep), *cluster)
    if store is None:
        import pyarrow as pa
        return _result(spec, pa.concat_tables([chunks[i] for i in range(len(plan))]), t_start)
    return _finish(spec, store, len(plan), t_start, figures)


def _plant_fmu(fmu_path: str | Path | None) -> Path:
    """The plant FMU to run: ``fmu_path``, or ``fmu.build_fmu()``'s."""
    if fmu_path is None:
        from fmu import build_fmu
        fmu_path = build_fmu()
    return Path(fmu_path)


def _run_todo(args: tuple, threads: bool, client: Any, scheduler: str | None,
              workers: int | None) -> None:
    """The chunks of ``args`` (:func:`_run_chunks`'s arguments after the
    client) on threads here, on the given client, or on a new Dask cluster."""
    if threads:
        _run_chunks_in_threads(workers or os.cpu_count() or 1, *args)
        return
    given = None if client is None else contextlib.nullcontext(client)
    with given or dask_client(scheduler, workers) as c:
        _run_chunks(c, *args)


def _spec_of(spec: EnsembleSpec | str | Path | dict | None, resume: bool,
             threads_on_dask: bool = False) -> EnsembleSpec | None:
    """The spec of a spec file or a dict of tables; None only to resume.
    (Threads run here: not with a client or a scheduler.)"""
    if threads_on_dask:
        raise ValueError("threads=True runs in this process: give no client or scheduler")
    if isinstance(spec, (str, Path)):
        spec = load_spec(spec, key="spec")
    elif isinstance(spec, dict):
        spec = spec_from_dict(spec)
    if spec is None and not resume:
        raise ValueError("give a spec, or resume=True with out")
    return spec


def _store_of(spec: EnsembleSpec | None, out: str | Path | Store | None, force: bool, resume: bool,
              fmu_path: str | Path | None) -> tuple[Store | None, EnsembleSpec, Path | None]:
    """The store of ``out`` (None: in memory), the spec and the FMU to run."""
    if isinstance(out, Store):  # opened and checked by the caller (the command)
        return out, spec, fmu_path
    if out is not None:
        return open_store(spec, out, force, resume, fmu_path)
    if resume:
        raise ValueError("resume=True needs out (the folder of the ensemble)")
    return None, spec, fmu_path


def _begin(store: Store | None, spec: EnsembleSpec, owner: tuple, plan: list, force: bool,
           resume: bool, fmu_path: Path, blocks: dict[str, tuple[bytes, str]]) -> set[int]:
    """Start the store (or find the chunks a resumed one has, each checked:
    :meth:`Store.done`): the chunks done. ``owner``: the FMU's SHA-256, the
    chunks' owner (fingerprint and SHA-256) and the varied keys' types. A
    new store keeps a copy of each block FMU in ``blocks/``."""
    if store is None:
        return set()
    digest, chunk_owner, types = owner
    if resume:
        done = store.done(plan, types, chunk_owner)
    else:
        done = set()
        store.start(_state(spec, digest, plan, force, blocks), fmu_path)
        if blocks:
            (store.work / "blocks").mkdir()
        for name, (blob, _) in blocks.items():
            tmp = store.work / "blocks" / f"{name}.fmu.tmp"
            tmp.write_bytes(blob)
            os.replace(tmp, tmp.with_suffix(""))
    store.left = store.work
    return done


def _run_chunks(c, spec: EnsembleSpec, plan: list, todo: list[int], plant: tuple[bytes, str],
                blocks: dict[str, tuple[bytes, str]], engine: str, types: dict,
                keep: Callable[[int, Any], None]) -> None:
    """Submit the chunks ``todo`` to the client ``c`` and hand each finished
    one's table to ``keep(i, table)``, as they finish; the chunks not
    finished are cancelled on the way out. The FMUs (``plant``, ``blocks``:
    bytes and SHA-256) travel as tasks' data."""
    from distributed import as_completed
    # keys unique to this call: a resume in the same client must not meet the
    # interrupted call's futures, which may still be being cancelled
    tag = f"{spec.fingerprint()[:12]}-{os.urandom(4).hex()}"
    blob, digest = plant
    fmu_data = c.submit(_fmu_data, blob, key=f"quadcosim-fmu-{digest[:16]}-{tag}", pure=False)
    block_data = {name: (c.submit(_fmu_data, b, key=f"quadcosim-fmu-{d[:16]}-{name}-{tag}",
                                  pure=False), d) for name, (b, d) in blocks.items()}
    base = spec.base.data
    limit = run_timeout()  # each run in an isolated child of its worker, within it
    futures = {}
    for i in todo:
        f = c.submit(run_chunk, fmu_data, digest, base, *_task(spec, plan[i]),
                     engine, block_data, limit, key=f"quadcosim-{tag}-chunk-{i:05d}", pure=False)
        futures[f] = i
    try:
        for f in as_completed(list(futures)):
            i = futures[f]
            keep(i, table_of(_rows(f, plan[i], spec), types))
            f.release()
    finally:
        c.cancel(list(futures))
        fmu_data.release()
        for future, _ in block_data.values():
            future.release()


def _task(spec: EnsembleSpec, task: tuple[str, str, int, int]) -> tuple[str, str, list]:
    """A chunk's ``preset, scenario, samples`` as :func:`run_chunk` takes them."""
    scenario, preset, a, b = task
    return preset, scenario, [(k, spec.samples[k]) for k in range(a, b)]


def _run_chunks_in_threads(workers: int, spec: EnsembleSpec, plan: list, todo: list[int],
                           plant: tuple[bytes, str], blocks: dict[str, tuple[bytes, str]],
                           engine: str, types: dict,
                           keep: Callable[[int, Any], None]) -> None:
    """The chunks ``todo`` on ``workers`` threads of this process, each
    finished one's table handed to ``keep(i, table)`` here, as they finish;
    on the way out the chunks not started are cancelled and those running
    end (a chunk is a few seconds at most)."""
    blob, digest = plant
    prepare_fmu(blob, digest)  # written once, before the threads read them
    for name, (b, d) in blocks.items():
        prepare_fmu(b, d, f"{name}.fmu")
    pool = ThreadPoolExecutor(max_workers=max(1, min(workers, len(todo))),
                              thread_name_prefix="quadcosim-chunk")
    try:
        futures = {pool.submit(run_chunk, blob, digest, spec.base.data, *_task(spec, plan[i]),
                               engine, blocks): i for i in todo}
        for f in as_completed(futures):
            i = futures.pop(f)
            keep(i, table_of(_rows(f, plan[i], spec), types))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _rows(future, task: tuple[str, str, int, int], spec: EnsembleSpec) -> list[dict[str, Any]]:
    """The rows of a finished chunk; a chunk whose task raised (not a run: the
    task itself, e.g. a worker that died three times running it) is a row
    ``failed`` per run, with the error."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - recorded in every row of the chunk
        scenario, preset, a, b = task
        return [{"sample": k, "preset": preset, "scenario": scenario, **spec.samples[k],
                 "status": "failed", "message": f"the chunk's task failed: "
                                                f"{type(exc).__name__}: {exc}"}
                for k in range(a, b)]


def _read_finished(spec: EnsembleSpec, store: Store) -> EnsembleResult:
    """A complete ensemble's results, read from its folder."""
    import json

    import pyarrow.parquet as pq
    table = pq.read_table(store.path / "runs.parquet")
    summary = json.loads((store.path / "summary.json").read_text(encoding="utf-8"))
    return EnsembleResult(spec, table, summary["statistics"], summary, store.path)


def _finish(spec: EnsembleSpec, store: Store, chunks: int, t_start: float,
            figures: bool) -> EnsembleResult:
    """Every chunk is written: ``runs.parquet``, the summary, the report and
    the figures, then the folder is committed."""
    import pyarrow.parquet as pq
    table = store.read_chunks(chunks)
    tmp = store.work / "runs.parquet.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, store.work / "runs.parquet")
    result = _result(spec, table, t_start, store, figures)
    result.path = store.commit()
    return result


def _result(spec: EnsembleSpec, table, t_start: float, store: Store | None = None,
            figures: bool = False) -> EnsembleResult:
    """The statistics and the summary; with a store, written into its folder."""
    from .statistics import ensemble_statistics
    cols = columns_of(table)
    # a Sobol study's dimensions are the drawn keys (per_run is not one)
    stats = ensemble_statistics(cols, spec.drawn if spec.sampling == "sobol" else spec.varied,
                                sampling=spec.sampling)
    summary: dict[str, Any] = {
        "status": "complete", "spec": spec.describe(), "statistics": stats,
        "runs_file": "runs.parquet", "wall_s": time.perf_counter() - t_start,
        "versions": versions()}
    if store is not None:
        from .report import ensemble_figures, write_report
        state = store.state()
        summary["fmu_sha256"] = state["fmu_sha256"]
        summary["fingerprint"] = state["fingerprint"]
        summary["figures"] = (ensemble_figures(cols, spec.varied, store.work, stats)
                              if figures else {})
        write_json(store.work / "summary.json", summary)
        write_report(store.work / "report.md", summary)
    return EnsembleResult(spec, table, stats, summary, None)
