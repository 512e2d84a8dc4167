"""The rule bases and the exact evaluator (controllers/fuzzy/inference.py):
against scikit-fuzzy, the tables' symmetries, the paper's tables, rule bases as data."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from controllers.fuzzy import tables
from controllers.fuzzy import (TABLE_KD, TABLE_KP, FuzzyGainScheduler, RuleBase,
                               default_rule_bases, evaluate_exact, load_rule_bases)
from tests.fixtures import unmeasured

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
    with unmeasured():  # scikit-fuzzy is pure Python: the tracer doubles its time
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
    with unmeasured():  # scikit-fuzzy is pure Python: the tracer doubles its time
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


def test_a_rule_base_file_is_a_regular_file_of_bounded_size(tmp_path):
    """A FIFO nobody writes or a device would be read forever; a huge file is no rule base."""
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="'.*fifo.toml' is not a regular file"):
        load_rule_bases(fifo)
    with pytest.raises(ValueError, match="'/dev/zero' is not a regular file"):
        load_rule_bases("/dev/zero")
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(16 * 2**20 + 1)  # sparse
    with pytest.raises(ValueError, match=r"big.toml' is larger than 16 MiB \(16777217 bytes\)"):
        load_rule_bases(big)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"# r\xe9glage\n")
    with pytest.raises(ValueError, match="latin.toml' is not valid TOML"):
        load_rule_bases(latin)
    latin.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")  # deeper than the parser goes
    with pytest.raises(ValueError, match="latin.toml' is not valid TOML"):
        load_rule_bases(latin)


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

    text = (Path(__file__).resolve().parents[3] / "docs" / "controllers.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    rbs = load_rule_bases(tomllib.loads(block)["fuzzy"])
    assert rbs["kd"].output_range == (0.2, 0.9)
    assert dict(rbs["kd"].error_mfs)["NB"] == (-1.0, -1.0, -0.7, -0.4)
    assert rbs["kp"].rules[2][2] == "S"
    monkeypatch.setattr(tables, "_TABLE_CACHE", {})  # warned when built, not when cached
    with pytest.warns(RuntimeWarning, match="finer grid"):     # a coarse table, on purpose
        FuzzyGainScheduler(rbs, grid=(41, 41)).step(0.0, 0.3, 0.0, 0.0, 0.0)
