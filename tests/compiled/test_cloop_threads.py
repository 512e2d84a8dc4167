"""The C loop built from several threads at once (compare runs its runs in
threads): one build per loop, every thread gets its library and the same
rows (CPython 3.11's ast.parse is not safe in threads at once)."""
from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

from cosim import default_config, simulate
from cosim.compiled import cloop, engine
from tests.compiled.test_engine import assert_same
from tests.fmu_helpers import fmu_path


def test_threads_that_need_one_loop_build_it_once(monkeypatch, tmp_path):
    monkeypatch.setenv("QUADCOSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "c")
    monkeypatch.setattr(engine, "_PLANS", {})
    builds, inside, overlap = [], threading.Semaphore(), []
    real_build = cloop._build

    def slow_build(*args):
        if not inside.acquire(blocking=False):
            overlap.append(True)
        builds.append(threading.get_ident())
        time.sleep(0.2)  # long enough for the other threads to arrive
        try:
            return real_build(*args)
        finally:
            inside.release()

    monkeypatch.setattr(cloop, "_build", slow_build)
    cfg = default_config().replace(simulation__stop_time=0.5)
    with ThreadPoolExecutor(3) as pool:
        runs = list(pool.map(lambda _: simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path(),
                                                engine="compiled"), range(3)))
    assert len(builds) == 1 and not overlap
    assert all(r.meta["engine_target"] == "c" for r in runs)
    for r in runs[1:]:
        assert_same(runs[0], r)
