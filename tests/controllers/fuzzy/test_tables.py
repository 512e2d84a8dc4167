"""The fast evaluator's tables (controllers/fuzzy/tables.py): within 1e-3 of the
exact evaluator, one lookup shared with the scheduler's law, the centre-error
check, and the bounded caches in memory and in a folder."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from controllers.fuzzy import tables
from controllers.fuzzy import (FAST_GRID, FastEvaluator, FuzzyGainScheduler, default_rule_bases,
                               evaluate_exact, keep_tables_in, load_rule_bases)
from tests.fixtures import unmeasured

RB = default_rule_bases()


# ----------------------------------------------------------------- fast evaluator
def test_fast_evaluator_within_1e3_of_range_on_dense_grid():
    """|fast - exact| <= 1e-3 of the output range on a grid twice as dense as the
    table (every table node, cell centre and edge midpoint, so the range edges and
    corners too) and on 300 000 random points."""
    sched = FuzzyGainScheduler()
    e = np.linspace(-1, 1, 2 * (FAST_GRID[0] - 1) + 1)
    d = np.linspace(-10, 10, 2 * (FAST_GRID[1] - 1) + 1)
    rng = np.random.default_rng(7)
    E, D = np.meshgrid(e, d)
    E = np.concatenate([E.ravel(), rng.uniform(-1, 1, 300_000)])
    D = np.concatenate([D.ravel(), rng.uniform(-10, 10, 300_000)])
    step = sched.step

    def law(E, D):
        return np.array([step(0.0, a, b, 0.0, 0.0)[:2] for a, b in zip(E.tolist(), D.tolist())])

    # every 50th point measured, the rest with the tracer stopped (it took 60 % of the time)
    measured = np.arange(E.size) % 50 == 0
    fast = np.empty((E.size, 2))
    fast[measured] = law(E[measured], D[measured])
    with unmeasured():
        fast[~measured] = law(E[~measured], D[~measured])
    worst = {}
    for k, name in enumerate(("kp", "kd")):
        exact = evaluate_exact(RB[name], E, D)
        width = RB[name].output_range[1] - RB[name].output_range[0]
        worst[name] = np.abs(fast[:, k] - exact).max() / width
    assert max(worst.values()) <= 1e-3, worst
    # measured: about 3.3e-4 (Kp) and 1.7e-4 (Kd) of the range with the 401 x 401 table
    assert max(worst.values()) <= 5e-4, worst


def test_fast_evaluator_finer_check_near_the_origin():
    """Four points per cell where the Kp surface is sharpest (its VS peak at 0, 0)."""
    sched = FuzzyGainScheduler()
    h_e, h_d = 2.0 / (FAST_GRID[0] - 1), 20.0 / (FAST_GRID[1] - 1)
    e = np.arange(-40, 41) * h_e / 4
    d = np.arange(-40, 41) * h_d / 4
    E, D = (a.ravel() for a in np.meshgrid(e, d))
    fast = np.array([sched.step(0.0, a, b, 0.0, 0.0)[:2] for a, b in zip(E, D)])
    for k, name in enumerate(("kp", "kd")):
        assert np.abs(fast[:, k] - evaluate_exact(RB[name], E, D)).max() <= 1e-3 * 0.5


#: the docs' example (wider Kd range, trapezoidal error sets): other cells, other splits
EXAMPLE_TABLE = {"kd": {
    "output_range": [0.2, 0.9],
    "error_mf": {"NB": [-1.0, -1.0, -0.7, -0.4], "NS": [-0.8, -0.4, 0.0],
                 "Z": [-0.3, 0.0, 0.3], "PS": [0.0, 0.4, 0.8], "PB": [0.4, 0.7, 1.0, 1.0]},
}}


def _scheduler_vs_evaluator_points(sched, rng, n):
    """Random points (inside, outside, on the clip edges), every node, and
    points on the cell diagonals and edges, where the triangle branch flips."""
    ev = sched.evaluator
    e_lo, e_hi, d_lo, d_hi = ev.e_lo, ev.e_hi, ev.d_lo, ev.d_hi
    we, wd = e_hi - e_lo, d_hi - d_lo
    pts = list(zip(rng.uniform(e_lo - 0.5 * we, e_hi + 0.5 * we, n),
                   rng.uniform(d_lo - 0.5 * wd, d_hi + 0.5 * wd, n)))
    pts += list(zip(rng.uniform(e_lo, e_hi, n), rng.uniform(d_lo, d_hi, n)))
    he, hd = we / (ev.n_e - 1), wd / (ev.n_de - 1)
    i = rng.integers(0, ev.n_e - 1, n)
    j = rng.integers(0, ev.n_de - 1, n)
    f = rng.uniform(0.0, 1.0, n)
    for ii, jj, ff in zip(i, j, f):
        e0, d0 = e_lo + ii * he, d_lo + jj * hd
        pts += [(e0, d0), (e0 + ff * he, d0 + ff * hd),            # main diagonal
                (e0 + ff * he, d0 + (1.0 - ff) * hd),              # anti-diagonal
                (e0 + ff * he, d0), (e0, d0 + ff * hd)]            # cell edges
    pts += [(e_lo, d_lo), (e_hi, d_hi), (e_lo, d_hi), (e_hi, d_lo)]
    return pts


@pytest.mark.parametrize("case", ["default", "example", "coarse"])
def test_fast_evaluator_class_equals_scheduler(case):
    """The scheduler's law and FastEvaluator share locate/interpolate:
    bit-identical Kp and Kd (not just close) over the whole table."""
    if case == "default":
        sched = FuzzyGainScheduler()
    elif case == "example":
        sched = FuzzyGainScheduler(load_rule_bases(EXAMPLE_TABLE))
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sched = FuzzyGainScheduler(grid=(23, 17))
    ev = sched.evaluator
    assert any(ev.tables[0][1]) and any(ev.tables[1][1])  # both splits occur
    assert not all(ev.tables[0][1][:-ev.n_e])
    rng = np.random.default_rng(11)
    points = [(float(e), float(d)) for e, d in _scheduler_vs_evaluator_points(sched, rng, 20000)]
    assert len(points) > 100000

    def check(points):
        for e, d in points:
            kp, kd, _, _ = sched.step(0.0, e, d, 0.0, 0.0)
            assert ev(e, d) == (kp, kd), (e, d)

    # every 25th point measured, the rest with the tracer stopped (3/4 of the time)
    check(points[::25])
    with unmeasured():
        check([p for k, p in enumerate(points) if k % 25])


def test_fast_table_centre_error_is_reported(monkeypatch):
    ev = FastEvaluator((RB["kp"], RB["kd"]))
    assert all(0 < err < 5e-4 for err in ev.centre_error), ev.centre_error
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})  # warned when built, not when cached
    with pytest.warns(RuntimeWarning, match="finer grid"):
        FastEvaluator((RB["kp"],), 9, 9)


def test_fast_table_is_cached():
    FuzzyGainScheduler()
    key = (RB["kp"], FAST_GRID[0], FAST_GRID[1])
    assert key in tables._TABLE_CACHE
    a = FuzzyGainScheduler()
    b = FuzzyGainScheduler()
    assert a.constants[1] is b.constants[1]  # the Kp table, shared


# ------------------------------------------------ the tables kept in a folder
# read back bit for bit, never built again; a damaged or unwritable folder falls back

# the 9 x 9 tables are coarse on purpose (fast): their build warns so
pytestmark_tables = pytest.mark.filterwarnings("ignore:fast fuzzy table")


@pytest.fixture
def table_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})
    monkeypatch.setattr(tables, "_TABLE_FOLDER", tables._TABLE_FOLDER)  # put back afterwards
    keep_tables_in(tmp_path)
    return tmp_path


def build_tables():
    rbs = default_rule_bases()
    return FastEvaluator([rbs["kp"], rbs["kd"]], n_e=9, n_de=9)


@pytestmark_tables
def test_a_kept_table_is_read_back_bit_for_bit_without_building(table_folder, monkeypatch):
    first = build_tables()
    assert len(list(table_folder.glob("fuzzy-table-*.npz"))) == 2
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})
    monkeypatch.setattr(tables, "exact_grid", lambda *a: pytest.fail("built again"))
    again = build_tables()
    assert [t[0].tobytes() for t in again.tables] == [t[0].tobytes() for t in first.tables]
    assert [t[1] for t in again.tables] == [t[1] for t in first.tables]
    assert again.centre_error == first.centre_error
    assert again(0.3, -0.2) == first(0.3, -0.2)


@pytestmark_tables
def test_a_damaged_or_foreign_file_is_built_again(table_folder, monkeypatch):
    first = build_tables()
    files = sorted(table_folder.glob("*.npz"))
    files[0].write_bytes(b"not a table")
    with open(files[1], "wb") as fh:  # a table of another size
        np.savez(fh, values=np.zeros(4), anti=np.zeros(4, bool), centre_error=0.0)
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})
    again = build_tables()
    assert [t[0].tobytes() for t in again.tables] == [t[0].tobytes() for t in first.tables]


@pytestmark_tables
def test_a_folder_that_cannot_be_made_keeps_the_tables_in_memory(table_folder):
    (table_folder / "file").write_text("x")
    keep_tables_in(table_folder / "file" / "sub")
    t = build_tables()
    assert t(0.0, 0.0) == build_tables()(0.0, 0.0)
    assert not list(table_folder.glob("file/**/*.npz"))


# ------------------------------------------------------- bounded caches (a tuner builds
# a rule base per trial): at most MAX_CACHED_TABLES tables in memory, the least recently
# used evicted; at most MAX_STORED_TABLES files in the folder of keep_tables_in, the least
# recently used (by modification time, which a read renews) deleted
def rule_base(k: int):
    """A distinct Kp rule base per k (its output range)."""
    return load_rule_bases({"kp": {"output_range": [0.5, 1.0 + k / 100]}})["kp"]


@pytest.fixture
def builds(monkeypatch):
    """The rule bases tabulated (each a call of exact_grid on the grid)."""
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})
    monkeypatch.setattr(tables, "_TABLE_FOLDER", None)
    seen = []
    real = tables.exact_grid

    def counting(rb, *a, **kw):
        seen.append(rb)
        return real(rb, *a, **kw)

    monkeypatch.setattr(tables, "exact_grid", counting)
    return seen


def one_table(rb):
    return FastEvaluator([rb], 5, 5)


@pytestmark_tables
def test_memory_keeps_the_tables_used_last(builds):
    assert tables.MAX_CACHED_TABLES == 16
    rbs = [rule_base(k) for k in range(20)]
    for rb in rbs[:16]:
        one_table(rb)
    assert len(tables._TABLE_CACHE) == 16 and len(builds) == 2 * 16  # grid and cell centres
    first = one_table(rbs[0])  # used again: from memory, now the most recently used
    assert len(builds) == 32
    for rb in rbs[16:]:
        one_table(rb)
    assert len(tables._TABLE_CACHE) == 16
    kept = [key[0] for key in tables._TABLE_CACHE]
    assert kept == rbs[5:16] + [rbs[0]] + rbs[16:]  # rbs[1..4] evicted; oldest first
    again = one_table(rbs[0])
    assert len(builds) == 2 * 20 and again.tables[0][0] is first.tables[0][0]
    one_table(rbs[1])  # evicted: built again
    assert len(builds) == 2 * 21 and len(tables._TABLE_CACHE) == 16


def stored(folder):
    return sorted(folder.glob("fuzzy-table-*.npz"))


@pytestmark_tables
def test_the_folder_keeps_the_tables_used_last(builds, tmp_path):
    assert tables.MAX_STORED_TABLES == 64
    keep_tables_in(tmp_path)
    try:
        past = time.time_ns() - 10**12  # modification times 1000 s ago, 1 s apart
        files = []
        for k in range(70):
            one_table(rule_base(k))
            new = [f for f in stored(tmp_path) if f not in files]
            assert len(new) == 1
            files.append(new[0])
            os.utime(new[0], ns=(past + k * 10**9, past + k * 10**9))
            assert len(stored(tmp_path)) == min(k + 1, 64)
        assert stored(tmp_path) == sorted(files[6:])  # the six oldest deleted
        # a table read from the folder is renewed: the last to be deleted
        tables._TABLE_CACHE.clear()
        n = len(builds)
        one_table(rule_base(6))
        assert len(builds) == n  # read, not built
        assert files[6].stat().st_mtime_ns > past + 69 * 10**9
        one_table(rule_base(70))  # one more: the oldest now is rule base 7's
        assert files[6].exists() and not files[7].exists()
        assert len(stored(tmp_path)) == 64
        (tmp_path / "other.txt").write_text("not a table")  # other files are left alone
        one_table(rule_base(71))
        assert (tmp_path / "other.txt").exists() and len(stored(tmp_path)) == 64
    finally:
        keep_tables_in(None)


@pytestmark_tables
def test_the_default_rule_bases_tables_are_deleted_last(builds, tmp_path):
    """A tuner's 64 newer tables do not push the default tables out of the folder."""
    keep_tables_in(tmp_path)
    defaults = [tmp_path / f"fuzzy-table-{tables.table_digest(RB[n], *FAST_GRID)}.npz"
                for n in ("kp", "kd")]
    past = time.time_ns() - 10**12
    for k, f in enumerate(defaults):  # the oldest files of the folder
        f.write_bytes(b"a default table")
        os.utime(f, ns=(past + k, past + k))
    for k in range(64):
        one_table(rule_base(k))
    assert len(stored(tmp_path)) == 64 and all(f.exists() for f in defaults)
    assert len(builds) == 2 * 64


# --------------------------------------- the folder by default, and the tables' names
def test_the_default_folder_is_the_compiled_loops_cache(tmp_path, monkeypatch):
    from cosim.compiled.codegen import cache_dir
    monkeypatch.delenv("QUADCOSIM_CACHE_DIR", raising=False)
    root = Path(tables.__file__).resolve().parents[2]
    assert tables.default_folder() == root / "build" / "compiled" / "fuzzy"
    assert tables.default_folder() == cache_dir() / "fuzzy"
    monkeypatch.setattr(os, "access", lambda *a: False)  # an installation not writable
    assert tables.default_folder() == Path.home() / ".cache/quadcosim/compiled/fuzzy"
    assert tables.default_folder() == cache_dir() / "fuzzy"
    monkeypatch.setenv("QUADCOSIM_CACHE_DIR", str(tmp_path))
    assert tables.default_folder() == tmp_path / "fuzzy" == cache_dir() / "fuzzy"


def test_a_tables_name_changes_with_everything_it_depends_on(monkeypatch):
    """The rule base, the grid, the numba and llvmlite releases, the JIT switch,
    NumPy's version: each gives another name."""
    names = {tables.table_digest(RB["kp"], 401, 401), tables.table_digest(RB["kd"], 401, 401),
             tables.table_digest(RB["kp"], 401, 201), tables.table_digest(RB["kp"], 201, 401)}
    assert tables.table_digest(RB["kp"], 401, 401) == tables.table_digest(
        load_rule_bases({})["kp"], 401, 401)  # equal rule bases: one name
    changes = [lambda: monkeypatch.setattr(tables, "_release", lambda p: p.encode()),
               lambda: monkeypatch.setenv("NUMBA_DISABLE_JIT", "1"),
               lambda: monkeypatch.setattr(np, "__version__", "0.0")]
    try:
        for change in changes:
            change()
            tables._builder_digest.cache_clear()
            names.add(tables.table_digest(RB["kp"], 401, 401))
    finally:
        monkeypatch.undo()
        tables._builder_digest.cache_clear()
    assert len(names) == 4 + 3


def test_the_compilers_releases_are_read_without_importing_them():
    from importlib.metadata import version
    for package in ("numba", "llvmlite"):
        assert version(package).encode() in tables._release(package)
    assert tables._release("no_such_package_of_quadcosim") == b""


FRESH_PROCESS = """
import hashlib, sys
from controllers.fuzzy import FuzzyGainScheduler
tabs = FuzzyGainScheduler().evaluator.tables
print(hashlib.sha256(b"".join(bytes(v) + a for v, a in tabs)).hexdigest(), "numba" in sys.modules)
"""


def test_a_fresh_process_reads_the_tables_bit_for_bit_without_numba(tmp_path):
    """The first process builds the default tables into the folder (numba's
    kernel); a second reads them, bit for bit the kernel's, and never imports numba."""
    env = {**os.environ, "QUADCOSIM_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", FRESH_PROCESS], env=env, check=True,
                           capture_output=True, text=True).stdout.split() for _ in range(2)]
    kernel = [tables.build_table(RB[n], *FAST_GRID) for n in ("kp", "kd")]
    digest = hashlib.sha256(b"".join(bytes(v) + a for v, a, _ in kernel)).hexdigest()
    assert runs == [[digest, "True"], [digest, "False"]]
    assert len(stored(tmp_path / "fuzzy")) == 2
