"""The fast evaluator's table caches stay bounded (a tuner builds a rule base
per trial): at most MAX_CACHED_TABLES tables in memory, the least recently
used evicted, and at most MAX_STORED_TABLES files in the folder of
keep_tables_in, the least recently used (by modification time) deleted."""
from __future__ import annotations

import os
import time

import pytest

import controllers.fuzzy as fuzzy
from controllers.fuzzy import FastEvaluator, keep_tables_in, load_rule_bases

# the 5 x 5 tables are coarse on purpose (fast): their build warns so
pytestmark = pytest.mark.filterwarnings("ignore:fast fuzzy table")


def rule_base(k: int):
    """A distinct Kp rule base per k (its output range)."""
    return load_rule_bases({"kp": {"output_range": [0.5, 1.0 + k / 100]}})["kp"]


@pytest.fixture
def builds(monkeypatch):
    """The rule bases tabulated (each a call of exact_grid on the grid)."""
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    monkeypatch.setattr(fuzzy, "_TABLE_FOLDER", None)
    seen = []
    real = fuzzy.exact_grid

    def counting(rb, *a, **kw):
        seen.append(rb)
        return real(rb, *a, **kw)

    monkeypatch.setattr(fuzzy, "exact_grid", counting)
    return seen


def table(rb):
    return FastEvaluator([rb], 5, 5)


def test_memory_keeps_the_tables_used_last(builds):
    assert fuzzy.MAX_CACHED_TABLES == 16
    rbs = [rule_base(k) for k in range(20)]
    for rb in rbs[:16]:
        table(rb)
    assert len(fuzzy._TABLE_CACHE) == 16 and len(builds) == 2 * 16  # grid and cell centres
    first = table(rbs[0])  # used again: from memory, now the most recently used
    assert len(builds) == 32
    for rb in rbs[16:]:
        table(rb)
    assert len(fuzzy._TABLE_CACHE) == 16
    kept = [key[0] for key in fuzzy._TABLE_CACHE]
    assert kept == rbs[5:16] + [rbs[0]] + rbs[16:]  # rbs[1..4] evicted; oldest first
    again = table(rbs[0])
    assert len(builds) == 2 * 20 and again.tables[0][0] is first.tables[0][0]
    table(rbs[1])  # evicted: built again
    assert len(builds) == 2 * 21 and len(fuzzy._TABLE_CACHE) == 16


def stored(folder):
    return sorted(folder.glob("fuzzy-table-*.npz"))


def test_the_folder_keeps_the_tables_used_last(builds, tmp_path):
    assert fuzzy.MAX_STORED_TABLES == 64
    keep_tables_in(tmp_path)
    try:
        past = time.time_ns() - 10**12  # modification times 1000 s ago, 1 s apart
        files = []
        for k in range(70):
            table(rule_base(k))
            new = [f for f in stored(tmp_path) if f not in files]
            assert len(new) == 1
            files.append(new[0])
            os.utime(new[0], ns=(past + k * 10**9, past + k * 10**9))
            assert len(stored(tmp_path)) == min(k + 1, 64)
        assert stored(tmp_path) == sorted(files[6:])  # the six oldest deleted
        # a table read from the folder is renewed: the last to be deleted
        fuzzy._TABLE_CACHE.clear()
        n = len(builds)
        table(rule_base(6))
        assert len(builds) == n  # read, not built
        assert files[6].stat().st_mtime_ns > past + 69 * 10**9
        table(rule_base(70))  # one more: the oldest now is rule base 7's
        assert files[6].exists() and not files[7].exists()
        assert len(stored(tmp_path)) == 64
        (tmp_path / "other.txt").write_text("not a table")  # other files are left alone
        table(rule_base(71))
        assert (tmp_path / "other.txt").exists() and len(stored(tmp_path)) == 64
    finally:
        keep_tables_in(None)
