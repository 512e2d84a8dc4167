"""run_ensemble on a local Dask cluster: every run once, each equal to the same
run made alone by simulate(), the store's files, resume after an interruption,
failed and diverged runs as rows."""
from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim import simulate
from cosim.checks import ConfigError
from cosim.ensemble import chunk as chunk_module
from cosim.ensemble import runner as runner_module
from cosim.ensemble.chunk import run_chunk
from cosim.ensemble.runner import columns_of, run_ensemble
from cosim.ensemble.spec import spec_from_dict
from cosim.ensemble.store import PARTIAL, Store
from cosim.results import OutputError

SPEC = {"ensemble": {"runs": 6, "presets": ["fuzzy", "pd"], "scenarios": ["disturbed"],
                     "chunk_size": 2, "seed": 4,
                     "vary": {"simulation.seed": "per_run",
                              "plant.m": {"uniform": [1.4, 1.6]}}},
        "simulation": {"stop_time": 2.0}}
#: what a resumed table may differ in: the measured wall time
MEASURED = ("wall_s",)


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster
    import logging
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def reference(client, fmu_path):
    """The spec run once, uninterrupted, in memory."""
    return run_ensemble(spec_from_dict(SPEC), client, fmu_path=fmu_path)


def same_table(a, b):
    for name in a.column_names:
        if name in MEASURED:
            continue
        x, y = a[name].to_pylist(), b[name].to_pylist()
        assert x == y or np.array_equal(np.array(x, dtype=float), np.array(y, dtype=float),
                                        equal_nan=True), name
    assert a.column_names == b.column_names


def test_every_run_appears_once_and_equals_the_same_run_made_alone(reference, fmu_path):
    t = columns_of(reference.table)
    keys = list(zip(t["sample"], t["preset"], t["scenario"]))
    assert len(keys) == len(set(keys)) == 12
    assert set(t["status"]) == {"complete"}
    spec = reference.spec
    for i in (0, 5):
        for preset in ("fuzzy", "pd"):
            row = [k for k, key in enumerate(keys) if key == (i, preset, "disturbed")][0]
            alone = simulate(spec.config_of(i), preset, "disturbed", record="summary",
                             fmu_path=fmu_path).metrics()
            for a in "xyz":
                assert t[f"rmse_{a}"][row] == alone["rmse"][a]
            assert t["chattering_U1"][row] == alone["chattering"]["U1"]
            # common random numbers: both presets ran the same draws
            assert t["plant.m"][row] == spec.samples[i]["plant.m"]
            assert t["simulation.seed"][row] == i


def test_threads_of_this_process_give_the_rows_of_the_dask_cluster_bit_for_bit(reference,
                                                                            fmu_path, tmp_path):
    """compare's seeds run on threads (run_ensemble(threads=True)): the same
    chunks, the same rows as on the cluster's worker processes, and a store."""
    threaded = run_ensemble(spec_from_dict(SPEC), fmu_path=fmu_path, threads=True, workers=2,
                            out=tmp_path / "threads", figures=False)
    same_table(threaded.table, reference.table)
    measured = ("wall_s_total", "wall_s_mean")
    for stats in (threaded.statistics, reference.statistics):
        assert all(stats["overall"].pop(k) > 0 for k in measured)
    assert threaded.statistics == reference.statistics
    same_table(pq.read_table(tmp_path / "threads" / "runs.parquet"), reference.table)


def test_threads_refuse_a_cluster(client):
    with pytest.raises(ValueError, match="threads=True runs in this process"):
        run_ensemble(spec_from_dict(SPEC), client, threads=True)
    with pytest.raises(ValueError, match="threads=True runs in this process"):
        run_ensemble(spec_from_dict(SPEC), scheduler="tcp://127.0.0.1:1", threads=True)


def test_the_statistics_are_those_of_the_table(reference):
    t = columns_of(reference.table)
    pd_rows = t["preset"] == "pd"
    g = reference.statistics["groups"]["disturbed"]["pd"]["metrics"]["rmse_x"]
    assert g["mean"] == pytest.approx(np.mean(t["rmse_x"][pd_rows]), rel=1e-12)
    assert reference.summary["spec"]["runs"] == 6 and reference.path is None


def test_the_store_holds_the_chunks_the_table_the_fmu_and_the_spec(client, fmu_path, tmp_path,
                                                                  reference):
    seen = []
    r = run_ensemble(spec_from_dict(SPEC), client, out=tmp_path / "e", fmu_path=fmu_path,
                     progress=lambda d, n, t: seen.append((d, n)))
    assert r.path == tmp_path / "e" and not (tmp_path / f"e{PARTIAL}").exists()
    assert seen[0] == (0, 12) and seen[-1] == (12, 12) and len(seen) == 7
    assert len(list((r.path / "runs").glob("chunk-*.parquet"))) == 6
    same_table(pq.read_table(r.path / "runs.parquet"), reference.table)
    state = json.loads((r.path / "ensemble.json").read_text())
    assert state["fingerprint"] == reference.spec.fingerprint()
    assert (r.path / "Quadcopter.fmu").read_bytes() == fmu_path.read_bytes()
    summary = json.loads((r.path / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["runs_file"] == "runs.parquet"
    assert (r.path / "report.md").is_file() and summary["figures"]
    assert all((r.path / name).is_file() for name in summary["figures"].values())
    assert not list(r.path.rglob("*.tmp"))
    # resuming a complete ensemble reads it: nothing runs
    again = run_ensemble(None, None, out=r.path, resume=True)
    same_table(again.table, reference.table)


def test_an_interrupted_ensemble_resumes_to_the_same_table(client, fmu_path, tmp_path, reference):
    out = tmp_path / "e"

    def stop_after_two_chunks(done, total, elapsed):
        if done >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_ensemble(spec_from_dict(SPEC), client, out=out, fmu_path=fmu_path, figures=False,
                     progress=stop_after_two_chunks)
    work = tmp_path / f"e{PARTIAL}"
    kept = sorted(p.name for p in (work / "runs").glob("*.parquet"))
    assert len(kept) == 2 and not out.exists()
    # a new ensemble there is refused: the unfinished one is named
    with pytest.raises(OutputError, match="--resume"):
        run_ensemble(spec_from_dict(SPEC), client, out=out, fmu_path=fmu_path)
    mtimes = {n: (work / "runs" / n).stat().st_mtime_ns for n in kept}
    seen = []
    r = run_ensemble(None, client, out=work, resume=True, figures=False,
                     progress=lambda d, n, t: seen.append(d))
    assert seen[0] == 4  # the finished chunks are not run again
    assert {n: (out / "runs" / n).stat().st_mtime_ns for n in kept} == mtimes
    same_table(r.table, reference.table)


def test_resume_refuses_another_spec_or_fmu(client, fmu_path, tmp_path):
    out = tmp_path / "e"
    with pytest.raises(KeyboardInterrupt):
        run_ensemble(spec_from_dict(SPEC), client, out=out, fmu_path=fmu_path, figures=False,
                     progress=lambda d, n, t: (_ for _ in ()).throw(KeyboardInterrupt()))
    other = {**SPEC, "ensemble": {**SPEC["ensemble"], "seed": 5}}
    with pytest.raises(ConfigError, match="another spec"):
        run_ensemble(spec_from_dict(other), client, out=out, resume=True)
    fake = tmp_path / "other.fmu"
    fake.write_bytes(b"not the FMU")
    with pytest.raises(ConfigError, match="not the FMU the ensemble started with"):
        run_ensemble(None, client, out=out, resume=True, fmu_path=fake)
    with pytest.raises(ConfigError, match="no unfinished ensemble"):
        run_ensemble(None, client, out=tmp_path / "nothing", resume=True)
    # the FMU kept in the folder swapped for another, or the recorded SHA-256 edited
    work = out.with_name(out.name + ".partial")
    kept = (work / "Quadcopter.fmu").read_bytes()
    (work / "Quadcopter.fmu").write_bytes(kept + b"another plant")
    with pytest.raises(ConfigError, match=r"Quadcopter.fmu is not the FMU the ensemble started "
                                          r"with \(its SHA-256 is [0-9a-f]{12}\.\.\."):
        run_ensemble(None, client, out=out, resume=True)
    (work / "Quadcopter.fmu").write_bytes(kept)
    state = json.loads((work / "ensemble.json").read_text())
    (work / "ensemble.json").write_text(json.dumps({**state, "fmu_sha256": "0" * 64}))
    with pytest.raises(ConfigError, match="ensemble.json says 000000000000"):
        run_ensemble(None, client, out=out, resume=True)
    (work / "Quadcopter.fmu").unlink()
    with pytest.raises(ConfigError, match="its SHA-256 is missing"):
        run_ensemble(None, client, out=out, resume=True)


def test_an_existing_folder_is_kept_unless_forced_and_a_quadcosim_output(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(OutputError, match="already exists"):
        Store(tmp_path / "mine")
    with pytest.raises(OutputError, match="not a quadcosim output"):
        Store(tmp_path / "mine", force=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        Store(tmp_path / "file")


def test_a_diverged_run_is_a_row_with_its_status(client, fmu_path):
    spec = spec_from_dict({"ensemble": {"runs": 2, "presets": ["pd"], "chunk_size": 2,
                                        "vary": {"disturbance.amplitude": {"choice": [
                                            [1.0, 1e-3, 1e-3, 5e-4], [1.5, 0.02, 0.02, 5e-4]]}}},
                           "simulation": {"stop_time": 5.0}})
    r = run_ensemble(spec, client, fmu_path=fmu_path)
    t = columns_of(r.table)
    big = [json.loads(v)[0] == 1.5 for v in t["disturbance.amplitude"]]
    assert [s for s, b in zip(t["status"], big) if b] == ["diverged"]
    assert [s for s, b in zip(t["status"], big) if not b] == ["complete"]
    assert "diverged at t = " in t["message"][big.index(True)]


def test_a_run_that_raises_is_a_failed_row_and_the_others_run(fmu_path, monkeypatch):
    from cosim import simulation
    real = simulation.simulate_many

    def flaky(*, changes, **kw):
        if any(c["simulation.seed"] == 1 for c in changes):
            raise RuntimeError("the FMU fell over")
        return real(changes=changes, **kw)

    monkeypatch.setattr(simulation, "simulate_many", flaky)
    blob = fmu_path.read_bytes()
    import hashlib
    digest = hashlib.sha256(blob).hexdigest()
    base = spec_from_dict(SPEC).base.data
    rows = run_chunk(blob, digest, base, "fuzzy", "ideal",
                     [(k, {"simulation.seed": k}) for k in range(3)])
    assert [r["status"] for r in rows] == ["complete", "failed", "complete"]
    assert rows[1]["message"] == "RuntimeError: the FMU fell over"
    assert [r["sample"] for r in rows] == [0, 1, 2]
    with pytest.raises(ValueError, match="damaged on the way"):
        chunk_module.prepare_fmu(blob[:-1], digest + "0")


def test_a_chunk_whose_task_fails_is_failed_rows_not_the_end(fmu_path, monkeypatch):
    from distributed import Client
    def broken(*args):
        if args[5][0][0] == 0:  # the chunk of samples 0..2
            raise MemoryError("worker out of memory")
        return run_chunk(*args)

    monkeypatch.setattr(runner_module, "run_chunk", broken)
    spec = spec_from_dict({**SPEC, "ensemble": {**SPEC["ensemble"], "presets": ["fuzzy"],
                                                "chunk_size": 3}})
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as c:
        on_dask = run_ensemble(spec, c, fmu_path=fmu_path)
    on_threads = run_ensemble(spec, fmu_path=fmu_path, threads=True, workers=2)
    for r in (on_dask, on_threads):
        t = columns_of(r.table)
        failed = t["status"] == "failed"
        assert failed.sum() == 3 and (~failed).sum() == 3
        assert all("the chunk's task failed: MemoryError: worker out of memory" in m
                   for m in t["message"][failed])
        assert np.isnan(t["rmse_x"][failed]).all()


def test_bad_calls_are_refused():
    with pytest.raises(ValueError, match="give a spec"):
        run_ensemble(None)
    with pytest.raises(ValueError, match="resume=True needs out"):
        run_ensemble(spec_from_dict(SPEC), resume=True)


def test_a_spec_file_or_dict_runs_and_the_fmu_is_built_when_none_is_given(client, tmp_path,
                                                                          reference):
    small = {**SPEC, "ensemble": {**SPEC["ensemble"], "runs": 2}}
    from_dict = run_ensemble(small, client)
    f = tmp_path / "s.toml"
    f.write_text('[ensemble]\nruns = 2\npresets = ["fuzzy", "pd"]\nchunk_size = 2\nseed = 4\n'
                 '[ensemble.vary]\n"simulation.seed" = "per_run"\n'
                 '"plant.m" = {uniform = [1.4, 1.6]}\n[simulation]\nstop_time = 2.0\n')
    same_table(run_ensemble(f, client).table, from_dict.table)
    # the first two sample points of the reference: the same draws, the same runs
    ref = reference.table.filter(pc_less(reference.table["sample"], 2))
    same_table(from_dict.table, ref)


def pc_less(column, value):
    import pyarrow.compute as pc
    return pc.less(column, value)


def test_resume_checks_the_stored_state_and_the_folder_it_will_replace(client, fmu_path,
                                                                     tmp_path, reference):
    out = tmp_path / "e"
    with pytest.raises(KeyboardInterrupt):
        run_ensemble(spec_from_dict(SPEC), client, out=out, fmu_path=fmu_path, figures=False,
                     progress=lambda d, n, t: (_ for _ in ()).throw(KeyboardInterrupt()))
    work = tmp_path / f"e{PARTIAL}"
    state = json.loads((work / "ensemble.json").read_text())
    # another SciPy could draw other points from the same spec: refused, not mixed
    (work / "ensemble.json").write_text(json.dumps({**state, "fingerprint": "0" * 64}))
    with pytest.raises(ConfigError, match="draws other sample points"):
        run_ensemble(None, client, out=out, resume=True)
    (work / "ensemble.json").write_text(json.dumps(state))
    # the final folder appeared meanwhile: not replaced without --force
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with pytest.raises(ConfigError, match="pass --force"):
        run_ensemble(None, client, out=out, resume=True)
    # and with --force only if it is a quadcosim output: a user's folder is kept
    with pytest.raises(ConfigError, match="is not a quadcosim output"):
        run_ensemble(None, client, out=out, resume=True, force=True)
    (out / ".quadcosim-output").write_text("{}")
    # a damaged chunk file is named, not run again silently; removed, it runs again
    (work / "runs").mkdir(exist_ok=True)
    damaged = work / "runs" / "chunk-00000.parquet"
    damaged.write_bytes(b"PAR1 damaged")
    with pytest.raises(ConfigError, match=f"{damaged} is not a Parquet chunk file"):
        run_ensemble(None, client, out=out, resume=True, force=True)
    damaged.unlink()
    r = run_ensemble(None, client, out=out, resume=True, force=True, figures=False)
    same_table(r.table, reference.table)
    assert not list(tmp_path.glob("e.old-*"))


def test_force_replaces_an_old_output_only_at_the_end_and_fills_an_empty_folder(
        client, fmu_path, tmp_path, reference):
    old = tmp_path / "old"
    old.mkdir()
    (old / ".quadcosim-output").write_text("{}")
    (old / "report.md").write_text("the old one")
    r = run_ensemble(spec_from_dict(SPEC), client, out=old, force=True, fmu_path=fmu_path,
                     figures=False)
    assert not (old / "report.md").read_text() == "the old one"
    same_table(pq.read_table(old / "runs.parquet"), reference.table)
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run_ensemble(spec_from_dict(SPEC), client, out=empty, fmu_path=fmu_path, figures=False)
    assert r.path == empty and (empty / "runs.parquet").is_file()


def test_the_store_names_its_state_for_an_interruption(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = Store(".")
    assert s.path == tmp_path and s.work == tmp_path.with_name(tmp_path.name + PARTIAL)
    assert s.interrupted_text() == "nothing was written"
    s.left = s.work
    assert "continue with quadcosim ensemble --resume" in s.interrupted_text()
    s.committed = True
    assert s.interrupted_text() == f"the output in {tmp_path} is complete"


def test_the_rows_of_a_partial_run_say_failed_and_the_package_exports_the_api():
    from cosim.ensemble.chunk import row_of
    row = row_of({"run": 0, "status": "partial", "message": "FMU error"}, 3, "pd", "ideal",
                 {"plant.m": 1.5})
    assert row == {"sample": 3, "preset": "pd", "scenario": "ideal", "plant.m": 1.5,
                   "status": "failed", "message": "FMU error"}
    import cosim.ensemble as ensemble
    assert ensemble.run_ensemble is run_ensemble and ensemble.spec_from_dict is spec_from_dict
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        ensemble.nothing


def test_a_sobol_ensemble_gives_the_indices_of_its_drawn_keys(client, fmu_path, tmp_path):
    spec = spec_from_dict({"ensemble": {"runs": 6, "sampling": "sobol", "presets": ["fuzzy"],
                                        "chunk_size": 3,
                                        "vary": {"simulation.seed": "per_run",
                                                 "plant.m": {"uniform": [1.4, 1.6]}}},
                           "simulation": {"stop_time": 1.0}})
    r = run_ensemble(spec, client, out=tmp_path / "s", fmu_path=fmu_path)
    sobol = r.statistics["sobol"]["disturbed"]["fuzzy"]["rmse_z"]
    assert set(sobol) == {"plant.m"} and set(sobol["plant.m"]) >= {"S1", "ST"}
    assert "sobol" in " ".join(r.summary["figures"])


@pytest.mark.parametrize("given", ["abc", "-1", "0", "inf", "nan", ""])
def test_a_worker_timeout_that_is_no_duration_is_named(given, monkeypatch):
    monkeypatch.setenv("QUADCOSIM_WORKER_TIMEOUT", given)
    with pytest.raises(ConfigError, match=r"environment variable 'QUADCOSIM_WORKER_TIMEOUT': "
                                          r"must be a number of seconds > 0 \(got "):
        runner_module.worker_timeout()
    with pytest.raises(ConfigError, match="QUADCOSIM_WORKER_TIMEOUT"):
        with runner_module.dask_client("tcp://127.0.0.1:1", None):
            pass  # refused before any connection is tried


def test_the_worker_timeout_comes_from_the_environment_or_the_default(monkeypatch):
    monkeypatch.setenv("QUADCOSIM_WORKER_TIMEOUT", "2.5")
    assert runner_module.worker_timeout() == 2.5
    monkeypatch.delenv("QUADCOSIM_WORKER_TIMEOUT")
    assert runner_module.worker_timeout() == runner_module.WORKER_TIMEOUT == 60.0
