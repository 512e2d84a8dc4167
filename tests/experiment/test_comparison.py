"""run_comparison's runs at once: threads of this process for the compiled
engine, worker processes for the Python master; either gives the rows of the
same runs made one by one, bit for bit."""
import numpy as np
import pytest

from cosim import default_config
from cosim.experiment.comparison import run_comparison
from tests.fmu_helpers import fmu_path as built_fmu

CFG = default_config().replace(simulation__stop_time=0.3, compare__presets=["pd", "fuzzy"],
                               compare__scenarios=["ideal", "disturbed"],
                               compare__robustness=[])


def same_runs(a, b, rmse):
    assert list(a) == list(b)
    for s in a:
        assert list(a[s]) == list(b[s])
        for p in a[s]:
            assert a[s][p].status == b[s][p].status == "complete"
            assert np.array_equal(a[s][p].data, b[s][p].data, equal_nan=True), (s, p)
            assert rmse[s][p] == b[s][p].rmse()


@pytest.fixture(scope="module")
def fmu_path():
    return built_fmu()


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_runs_at_once_equal_the_runs_one_by_one(engine, fmu_path, tmp_path):
    alone = run_comparison(CFG, fmu_path, jobs=1, engine=engine)
    lines = []
    together = run_comparison(CFG, fmu_path, jobs=2, engine=engine, log=lines.append,
                              out_dir=tmp_path, record_every=3)
    assert [line.split(" (")[0] for line in lines] == [
        f"[{i}/4] {p}/{s} complete" for i, (s, p) in
        enumerate([(s, p) for s in ("ideal", "disturbed") for p in ("pd", "fuzzy")], start=1)]
    rmse = {s: {p: r.rmse() for p, r in runs.items()} for s, runs in alone.items()}
    for runs in alone.values():  # what record_every=3 keeps: every third row (the figures
        for r in runs.values():  # over every step)
            r.data = np.ascontiguousarray(r.data[::3])
    same_runs(alone, together, rmse)
    assert {r.meta["engine"] for runs in together.values() for r in runs.values()} == {engine}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"{p}-{s}.parquet" for s in ("ideal", "disturbed") for p in ("pd", "fuzzy"))


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_a_run_that_raises_or_an_interruption_ends_the_runs_and_is_raised(engine, fmu_path,
                                                                          tmp_path):
    with pytest.raises(FileNotFoundError, match="no FMU at .*nowhere.fmu"):
        run_comparison(CFG, tmp_path / "nowhere.fmu", jobs=2, engine=engine)

    def interrupt(line):  # as the command's handler raises it, in this thread
        if line.startswith("[4/4]"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_comparison(CFG.replace(simulation__stop_time=0.01), fmu_path, jobs=2, engine=engine,
                       log=interrupt)


def _mark_worker():
    """An initializer: a file named after the worker process, in $MARK_DIR."""
    import os
    from pathlib import Path
    (Path(os.environ["MARK_DIR"]) / str(os.getpid())).touch()


def test_the_python_masters_pool_workers_run_the_initializer(fmu_path, tmp_path, monkeypatch):
    import os
    monkeypatch.setenv("MARK_DIR", str(tmp_path))
    run_comparison(CFG.replace(simulation__stop_time=0.01), fmu_path, jobs=2, engine="python",
                   initializer=_mark_worker)
    marked = {int(p.name) for p in tmp_path.iterdir()}
    assert len(marked) == 2 and os.getpid() not in marked
