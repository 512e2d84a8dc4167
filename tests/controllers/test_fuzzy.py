"""Fuzzy gain scheduler: exact evaluator vs scikit-fuzzy, symmetries, fast table, data."""
from __future__ import annotations

import math
import os
import time
import warnings

import numpy as np
import pytest

from controllers import fuzzy
from controllers.fuzzy import (FAST_GRID, keep_tables_in, TABLE_KD, TABLE_KP, FastEvaluator, FixedGains,
                               FuzzyGainScheduler, RuleBase, default_rule_bases,
                               evaluate_exact, load_rule_bases)

RB = default_rule_bases()

# scikit-fuzzy 0.5 calls np.maximum with three positional arguments.
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


# ----------------------------------------------------------------- scikit-fuzzy oracle
def skfuzzy_system(rb: RuleBase, n_out: int = 4001):
    """The same Mamdani system in scikit-fuzzy (min AND/implication, max, centroid)."""
    skfuzzy = pytest.importorskip("skfuzzy")
    pytest.importorskip("networkx")
    from skfuzzy import control as ctrl

    def universe(rng, mfs, n):
        pts = {v for _, s in mfs for v in s if rng[0] <= v <= rng[1]}
        return np.unique(np.concatenate([np.linspace(*rng, n), sorted(pts)]))

    def mf(u, shape):
        if len(shape) == 3:
            return skfuzzy.trimf(u, list(shape))
        return skfuzzy.trapmf(u, list(shape))

    e = ctrl.Antecedent(universe(rb.error_range, rb.error_mfs, 401), "e")
    de = ctrl.Antecedent(universe(rb.error_rate_range, rb.error_rate_mfs, 401), "de")
    out = ctrl.Consequent(universe(rb.output_range, rb.output_mfs, n_out), "out",
                          defuzzify_method="centroid")
    for var, mfs in ((e, rb.error_mfs), (de, rb.error_rate_mfs), (out, rb.output_mfs)):
        for label, shape in mfs:
            var[label] = mf(var.universe, shape)
    e_labels = [lab for lab, _ in rb.error_mfs]
    d_labels = [lab for lab, _ in rb.error_rate_mfs]
    rules = [ctrl.Rule(de[d_labels[i]] & e[e_labels[j]], out[rb.rules[i][j]])
             for i in range(len(d_labels)) for j in range(len(e_labels))]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)

    def evaluate(x, y):
        sim.input["e"] = x
        sim.input["de"] = y
        sim.compute()
        return float(sim.output["out"])

    return evaluate


def oracle_points(rb: RuleBase, n_random: int, seed: int):
    rng = np.random.default_rng(seed)
    (e0, e1), (d0, d1) = rb.error_range, rb.error_rate_range
    pts = [(e, d) for e in (e0, e1) for d in (d0, d1)]                       # corners
    for s in np.linspace(0.0, 1.0, 21):                                          # edges
        e = e0 + s * (e1 - e0)
        d = d0 + s * (d1 - d0)
        pts += [(e, d0), (e, d1), (e0, d), (e1, d)]
    pts += list(zip(rng.uniform(e0, e1, n_random), rng.uniform(d0, d1, n_random)))
    return np.array(pts)


@pytest.mark.parametrize("name", ["kp", "kd"])
def test_exact_matches_scikit_fuzzy(name):
    rb = RB[name]
    sk = skfuzzy_system(rb)
    pts = oracle_points(rb, 200, seed=1 if name == "kp" else 2)
    ours = evaluate_exact(rb, pts[:, 0], pts[:, 1])
    theirs = np.array([sk(e, d) for e, d in pts])
    err = np.abs(ours - theirs)
    assert err.max() < 2e-3, (err.max(), pts[err.argmax()])
    # In fact the agreement is much closer (scikit-fuzzy samples the output).
    assert err.max() < 1e-4


def test_exact_matches_scikit_fuzzy_with_trapezoids_and_other_rules():
    table = {"kp": {
        "output_range": [0.0, 2.0],
        "error_mf": {"N": [-1, -1, -0.6, 0.0], "Z": [-0.5, 0.0, 0.5], "P": [0.0, 0.4, 1, 1]},
        "error_rate_mf": {"N": [-10, -10, -2], "Z": [-6, -1, 1, 6], "P": [2, 10, 10]},
        "output_mf": {"LO": [0.0, 0.0, 0.3, 1.2], "MID": [0.5, 1.0, 1.5],
                      "HI": [0.7, 1.8, 2.0, 2.0]},
        "rules": [["HI", "MID", "LO"], ["MID", "LO", "MID"], ["LO", "HI", "HI"]],
    }}
    rb = load_rule_bases(table)["kp"]
    sk = skfuzzy_system(rb)
    pts = oracle_points(rb, 200, seed=3)
    ours = evaluate_exact(rb, pts[:, 0], pts[:, 1])
    theirs = np.array([sk(e, d) for e, d in pts])
    assert np.abs(ours - theirs).max() < 2e-3


def test_known_values():
    # Only rule (Z, Z) fires at the origin: the VS triangle (0.8, 0.8, 0.925),
    # centroid 0.8 + 0.125 / 3; the same for Kd on (0.3, 0.3, 0.425).
    assert RB["kp"].evaluate(0.0, 0.0) == pytest.approx(0.8 + 0.125 / 3, abs=1e-14)
    assert RB["kd"].evaluate(0.0, 0.0) == pytest.approx(0.3 + 0.125 / 3, abs=1e-14)
    # At a corner (PB, PB) -> VL, triangle (1.175, 1.3, 1.3): centroid 1.3 - 0.125/3.
    assert RB["kp"].evaluate(1.0, 10.0) == pytest.approx(1.3 - 0.125 / 3, abs=1e-14)
    # Clipping: far outside equals the corner.
    assert RB["kp"].evaluate(7.0, 1e6) == RB["kp"].evaluate(1.0, 10.0)


def _grid(n=81):
    e = np.linspace(-1, 1, n)
    d = np.linspace(-10, 10, n)
    E, D = np.meshgrid(e, d)
    return E, D


def test_surfaces_keep_table_symmetries():
    E, D = _grid()
    f = {k: (lambda a, b, k=k: evaluate_exact(RB[k], a.ravel(), b.ravel())) for k in RB}
    kp = f["kp"](E, D)
    # Table 1: T[i][j] = T[4-i][4-j] and T = T^T  ->  Kp(e, de) = Kp(-e, -de) = Kp(de/10, 10 e)
    assert np.abs(kp - f["kp"](-E, -D)).max() < 1e-12
    assert np.abs(kp - f["kp"](D / 10, E * 10)).max() < 1e-12
    kd = f["kd"](E, D)
    # Table 2: symmetric in each sign and transposition.
    for other in (f["kd"](-E, D), f["kd"](E, -D), f["kd"](D / 10, 10 * E)):
        assert np.abs(kd - other).max() < 1e-12
    # and inside the output ranges
    assert kp.min() >= 0.8 and kp.max() <= 1.3 and kd.min() >= 0.3 and kd.max() <= 0.8


def test_tables_are_the_papers():
    assert RB["kp"].rules == TABLE_KP and RB["kd"].rules == TABLE_KD
    assert TABLE_KP[0] == ("VL", "VL", "L", "M", "S")
    assert TABLE_KD[2] == ("M", "S", "VS", "S", "M")
    assert [lab for lab, _ in RB["kp"].error_mfs] == ["NB", "NS", "Z", "PS", "PB"]
    assert dict(RB["kp"].error_rate_mfs)["NS"] == (-10.0, -5.0, 0.0)
    assert dict(RB["kd"].output_mfs)["VL"] == (0.675, 0.8, 0.8)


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
    fast = np.array([step(0.0, a, b, 0.0, 0.0)[:2] for a, b in zip(E.tolist(), D.tolist())])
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
    n = 0
    for e, d in _scheduler_vs_evaluator_points(sched, rng, 20000):
        e, d = float(e), float(d)
        kp, kd, _, _ = sched.step(0.0, e, d, 0.0, 0.0)
        assert ev(e, d) == (kp, kd), (e, d)
        n += 1
    assert n > 100000


def test_fast_table_centre_error_is_reported(monkeypatch):
    ev = FastEvaluator((RB["kp"], RB["kd"]))
    assert all(0 < err < 5e-4 for err in ev.centre_error), ev.centre_error
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})  # warned when built, not when cached
    with pytest.warns(RuntimeWarning, match="finer grid"):
        FastEvaluator((RB["kp"],), 9, 9)


def test_fast_table_is_cached():
    FuzzyGainScheduler()
    key = (RB["kp"], FAST_GRID[0], FAST_GRID[1])
    assert key in fuzzy._TABLE_CACHE
    a = FuzzyGainScheduler()
    b = FuzzyGainScheduler()
    assert a.constants[1] is b.constants[1]  # the Kp table, shared


# ----------------------------------------------------------------- blocks
def test_scheduler_outputs_clipped_inputs():
    s = FuzzyGainScheduler()
    assert s.inputs == ("ref", "ref_dot", "pos", "vel")
    assert s.outputs == ("kp", "kd", "e", "e_dot")
    kp, kd, e, de = s.step(0.0, 3.0, 0.0, 0.5, 20.0)     # e = 2.5, e' = -20
    assert (e, de) == (1.0, -10.0)
    assert kp == pytest.approx(RB["kp"].evaluate(1.0, -10.0), abs=1e-12)
    kp, kd, e, de = s.step(0.0, 0.2, 1.0, 0.1, 0.5)
    assert (e, de) == pytest.approx((0.1, 0.5))
    assert kd == pytest.approx(RB["kd"].evaluate(0.1, 0.5), abs=5e-4 * 0.5)
    for v in s.step(0.0, 0.2, 1.0, 0.1, 0.5):
        assert type(v) is float


def test_fixed_gains():
    g = FixedGains(0.1, 0.15)
    assert g.step(0.0, 3.0, 1.0, 0.5, 20.0) == (0.1, 0.15, 2.5, -19.0)
    assert g.outputs == FuzzyGainScheduler.outputs
    with pytest.raises(ValueError, match="kp"):
        FixedGains(-0.1, 0.15)
    with pytest.raises(ValueError, match="kd.*nan"):
        FixedGains(0.1, float("nan"))


@pytest.mark.parametrize("port,index", [("ref", 0), ("ref_dot", 1), ("pos", 2), ("vel", 3)])
def test_non_finite_inputs_name_the_port(port, index):
    args = [0.1, 0.2, 0.3, 0.4]
    args[index] = float("nan") if index % 2 else float("inf")
    for block in (FuzzyGainScheduler(), FixedGains(1.0, 1.0)):
        with pytest.raises(ValueError, match=port):
            block.step(0.0, *args)


# ----------------------------------------------------------------- rule bases as data
def test_load_rule_bases_from_dict_and_file(tmp_path):
    rules = [list(r) for r in TABLE_KP]
    rules[2][2] = "S"
    rbs = load_rule_bases({"kp": {"rules": rules}})
    assert rbs["kp"].rules[2][2] == "S" and rbs["kd"] == RB["kd"]
    assert rbs["kp"].evaluate(0, 0) == pytest.approx(0.925, abs=1e-12)  # S centroid
    path = tmp_path / "c.toml"
    path.write_text("""
[fuzzy.kd]
output_range = [0.2, 0.9]
[fuzzy.kd.error_mf]
NB = [-1.0, -1.0, -0.5]
NS = [-1.0, -0.5, 0.0]
Z = [-0.5, 0.0, 0.5]
PS = [0.0, 0.5, 1.0]
PB = [0.5, 1.0, 1.0]
""")
    rbs = load_rule_bases(path)
    assert rbs["kd"].output_range == (0.2, 0.9)
    assert dict(rbs["kd"].output_mfs)["VS"] == pytest.approx((0.2, 0.2, 0.375))
    assert rbs["kp"] == RB["kp"]
    s = FuzzyGainScheduler(path)
    assert s.rule_bases["kd"].output_range == (0.2, 0.9)
    # round trip through to_table
    assert load_rule_bases({k: v.to_table() for k, v in RB.items()}) == RB
    # no [fuzzy] table -> defaults
    empty = tmp_path / "e.toml"
    empty.write_text("[other]\na = 1\n")
    assert load_rule_bases(empty) == RB


@pytest.mark.parametrize("table,needle", [
    ({"kq": {}}, "kq"),
    ({"kp": {"rulez": []}}, "rulez"),
    ({"kp": {"rules": []}}, "rules"),
    ({"kp": {"rules": [["VL"] * 5] * 4}}, "5 x 5"),
    ({"kp": {"rules": [["VL"] * 5] * 4 + [["VL", "VL", "XL", "VL", "VL"]]}}, "XL"),
    ({"kp": {"error_range": [1.0, -1.0]}}, "error_range"),
    ({"kp": {"output_range": [0.8, float("inf")]}}, "output_range"),
    ({"kp": {"error_mf": {}}}, "error_mf"),
    ({"kp": {"error_mf": {"NB": [-1, -1, -0.5], "Z": [0.5, 0.0, 0.5]}}}, "fuzzy.kp.error_mf.Z"),
    ({"kp": {"error_mf": {"NB": [-1, -1], "Z": [-1, 0, 1]}}}, "fuzzy.kp.error_mf.NB"),
    ({"kp": {"error_mf": {"NB": [-1, "a", 0], "Z": [-1, 0, 1]}}}, "'a'"),
    ({"kd": {"output_mf": {"VS": [0.3, 0.5, 0.5], "VL": [0.5, 0.8, 0.8]}}}, "vertical edge"),
    ("not a table", "fuzzy"),
])
def test_bad_rule_bases_name_the_value(table, needle):
    with pytest.raises(ValueError, match=needle):
        load_rule_bases(table)


def test_bad_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[fuzzy\n")
    with pytest.raises(ValueError, match="TOML"):
        load_rule_bases(p)
    with pytest.raises(ValueError, match="cannot read"):
        load_rule_bases(tmp_path / "missing.toml")


def test_scheduler_parameter_errors():
    with pytest.raises(ValueError, match="dt"):
        FuzzyGainScheduler(dt=-1.0)
    with pytest.raises(ValueError, match="n_e"):
        FuzzyGainScheduler(grid=(1, 10))
    other = load_rule_bases({"kd": {"error_range": [-2.0, 2.0]}})
    with pytest.raises(ValueError, match="share input ranges"):
        FuzzyGainScheduler(other)
    with pytest.raises(ValueError, match="finite"):
        RB["kp"].evaluate(float("nan"), 0.0)


def test_gap_in_membership_gives_mid_range():
    rb = load_rule_bases({"kp": {
        "error_mf": {"N": [-1, -1, -0.5], "P": [0.5, 1, 1]},
        "error_rate_mf": {"N": [-10, -10, 0], "P": [0, 10, 10]},
        "rules": [["VS", "VL"], ["VL", "VS"]]}})["kp"]
    assert rb.evaluate(0.0, 3.0) == pytest.approx(1.05)
    assert math.isfinite(rb.evaluate(1.0, 10.0))


def test_documented_example_loads(monkeypatch):
    """The TOML example of docs/controllers.md is a valid [fuzzy] table."""
    import re
    import tomllib
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "controllers.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    rbs = load_rule_bases(tomllib.loads(block)["fuzzy"])
    assert rbs["kd"].output_range == (0.2, 0.9)
    assert dict(rbs["kd"].error_mfs)["NB"] == (-1.0, -1.0, -0.7, -0.4)
    assert rbs["kp"].rules[2][2] == "S"
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})  # warned when built, not when cached
    with pytest.warns(RuntimeWarning, match="finer grid"):     # a coarse table, on purpose
        FuzzyGainScheduler(rbs, grid=(41, 41)).step(0.0, 0.3, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", ["rule_bases", "evaluator", "dt"])
def test_scheduler_parameters_are_read_only(name):
    """step() uses the tables built at construction: reassigning raises."""
    s = FuzzyGainScheduler(dt=0.001)
    with pytest.raises(AttributeError, match=f"FuzzyGainScheduler.{name} is read-only"):
        setattr(s, name, None)
    assert s.dt == 0.001 and set(s.rule_bases) == {"kp", "kd"}


# ------------------------------------------------ the tables kept in a folder
# read back bit for bit, never built again; a damaged or unwritable folder falls back

# the 9 x 9 tables are coarse on purpose (fast): their build warns so
pytestmark_tables = pytest.mark.filterwarnings("ignore:fast fuzzy table")


@pytest.fixture
def table_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    keep_tables_in(tmp_path)
    yield tmp_path
    keep_tables_in(None)


def build_tables():
    rbs = fuzzy.default_rule_bases()
    return FastEvaluator([rbs["kp"], rbs["kd"]], n_e=9, n_de=9)


@pytestmark_tables
def test_a_kept_table_is_read_back_bit_for_bit_without_building(table_folder, monkeypatch):
    first = build_tables()
    assert len(list(table_folder.glob("fuzzy-table-*.npz"))) == 2
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    monkeypatch.setattr(fuzzy, "exact_grid", lambda *a: pytest.fail("built again"))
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
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    again = build_tables()
    assert [t[0].tobytes() for t in again.tables] == [t[0].tobytes() for t in first.tables]


@pytestmark_tables
def test_a_folder_that_cannot_be_made_keeps_the_tables_in_memory(tmp_path, monkeypatch):
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    (tmp_path / "file").write_text("x")
    keep_tables_in(tmp_path / "file" / "sub")
    try:
        t = build_tables()
        assert t(0.0, 0.0) == build_tables()(0.0, 0.0)
        assert not list(tmp_path.glob("file/**/*.npz"))
    finally:
        keep_tables_in(None)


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
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    monkeypatch.setattr(fuzzy, "_TABLE_FOLDER", None)
    seen = []
    real = fuzzy.exact_grid

    def counting(rb, *a, **kw):
        seen.append(rb)
        return real(rb, *a, **kw)

    monkeypatch.setattr(fuzzy, "exact_grid", counting)
    return seen


def one_table(rb):
    return FastEvaluator([rb], 5, 5)


@pytestmark_tables
def test_memory_keeps_the_tables_used_last(builds):
    assert fuzzy.MAX_CACHED_TABLES == 16
    rbs = [rule_base(k) for k in range(20)]
    for rb in rbs[:16]:
        one_table(rb)
    assert len(fuzzy._TABLE_CACHE) == 16 and len(builds) == 2 * 16  # grid and cell centres
    first = one_table(rbs[0])  # used again: from memory, now the most recently used
    assert len(builds) == 32
    for rb in rbs[16:]:
        one_table(rb)
    assert len(fuzzy._TABLE_CACHE) == 16
    kept = [key[0] for key in fuzzy._TABLE_CACHE]
    assert kept == rbs[5:16] + [rbs[0]] + rbs[16:]  # rbs[1..4] evicted; oldest first
    again = one_table(rbs[0])
    assert len(builds) == 2 * 20 and again.tables[0][0] is first.tables[0][0]
    one_table(rbs[1])  # evicted: built again
    assert len(builds) == 2 * 21 and len(fuzzy._TABLE_CACHE) == 16


def stored(folder):
    return sorted(folder.glob("fuzzy-table-*.npz"))


@pytestmark_tables
def test_the_folder_keeps_the_tables_used_last(builds, tmp_path):
    assert fuzzy.MAX_STORED_TABLES == 64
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
        fuzzy._TABLE_CACHE.clear()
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
