"""The compiled table build (numba, :func:`controllers.fuzzy.kernel.exact_grid`)
against the NumPy exact evaluator (:func:`controllers.fuzzy.evaluate_exact`, itself
checked against scikit-fuzzy in test_inference.py): the default Tables 1 and 2 and
hypothesis-drawn rule bases (trapezoids, triangles, shoulders, gaps where no
rule fires, overlapping output MFs, random rule tables, asymmetric ranges),
each tabulated both ways. The plain-Python kernel (what numba compiles) is run
by CPython too, so that coverage sees it."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from controllers.fuzzy import kernel
from controllers.fuzzy import (FAST_GRID, RuleBase, build_table, default_rule_bases,
                               evaluate_exact, exact_grid, load_rule_bases)

#: agreement with the NumPy evaluator, a fraction of the output range
TOLERANCE = 1e-12

# coarse tables on purpose (fast): their build warns so
pytestmark = pytest.mark.filterwarnings("ignore:fast fuzzy table")


def python_kernel(rb, e, de):
    """The kernel run by CPython (not compiled)."""
    return kernel._centroid_grid(*kernel._kernel_arguments(rb, np.asarray(e, float),
                                                          np.asarray(de, float)))


def numpy_grid(rb, e, de):
    E, D = np.meshgrid(e, de)
    return evaluate_exact(rb, E.ravel(), D.ravel()).reshape(len(de), len(e))


def width(rb):
    return rb.output_range[1] - rb.output_range[0]


def assert_tables_agree(rb, n_e, n_de):
    """The table built with numba equals the NumPy-built one: values to
    TOLERANCE of the output range, the same diagonals, the same centre error."""
    ref, fast = build_table(rb, n_e, n_de, compiled=False), build_table(rb, n_e, n_de)
    diff = np.abs(np.frombuffer(ref[0]) - np.frombuffer(fast[0])).max()
    assert diff <= TOLERANCE * width(rb), diff
    assert fast[1] == ref[1]
    assert fast[2] == pytest.approx(ref[2], abs=TOLERANCE)


@pytest.mark.parametrize("name", ["kp", "kd"])
def test_default_tables_agree_with_numpy(name):
    assert_tables_agree(default_rule_bases()[name], *FAST_GRID)


@pytest.mark.parametrize("name", ["kp", "kd"])
def test_python_kernel_equals_numpy_and_numba_on_the_default_tables(name):
    rb = default_rule_bases()[name]
    e = np.linspace(-1.2, 1.2, 13)       # beyond the range: clipped
    de = np.linspace(-10.5, 9.0, 11)
    ref = numpy_grid(rb, e, de)
    assert np.abs(python_kernel(rb, e, de) - ref).max() <= TOLERANCE * width(rb)
    assert np.abs(exact_grid(rb, e, de) - ref).max() <= TOLERANCE * width(rb)
    assert np.array_equal(exact_grid(rb, e, de, compiled=False), ref)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_anti_diagonal_only_where_it_is_better_by_more_than_rounding(compiled):
    """Cells on a plane (both diagonals exact at the centre) take the main
    diagonal, whatever the last bits say; the others the better one."""
    rb = default_rule_bases()["kp"]
    n = 41
    e, de = np.linspace(*rb.error_range, n), np.linspace(*rb.error_rate_range, n)
    V = numpy_grid(rb, e, de)
    C = numpy_grid(rb, 0.5 * (e[:-1] + e[1:]), 0.5 * (de[:-1] + de[1:]))
    main = np.abs(0.5 * (V[:-1, :-1] + V[1:, 1:]) - C)
    anti = np.abs(0.5 * (V[:-1, 1:] + V[1:, :-1]) - C)
    flags = np.frombuffer(build_table(rb, n, n, compiled)[1], dtype=np.uint8).reshape(n, n)
    planar = (main < 1e-14) & (anti < 1e-14)
    clear = np.abs(main - anti) > 1e-9
    assert planar.sum() >= 40 and clear.sum() > 1000
    assert not flags[:-1, :-1][planar].any()
    assert np.array_equal(flags[:-1, :-1][clear], anti[clear] < main[clear])
    assert not flags[-1].any() and not flags[:, -1].any()


def test_no_rule_firing_gives_mid_range_both_ways():
    rb = load_rule_bases({"kp": {
        "error_mf": {"N": [-1, -1, -0.5], "P": [0.5, 1, 1]},
        "error_rate_mf": {"N": [-10, -10, 0], "P": [0, 10, 10]},
        "rules": [["VS", "VL"], ["VL", "VS"]]}})["kp"]
    e, de = np.array([-0.75, 0.0, 0.2, 0.75]), np.array([-5.0, 3.0])
    out = python_kernel(rb, e, de)
    assert out[:, 1:3].tolist() == [[1.05, 1.05], [1.05, 1.05]]  # the gap: the middle
    assert np.abs(out - numpy_grid(rb, e, de)).max() <= TOLERANCE * width(rb)
    assert np.abs(exact_grid(rb, e, de) - out).max() <= TOLERANCE * width(rb)


# ------------------------------------------------------------------ drawn rule bases
def corners(draw, lo, hi, n):
    """n sorted corners over a little more than [lo, hi]: on a lattice of
    eighths (coinciding corners, corners on the grid) or anywhere."""
    w = hi - lo
    lattice = st.integers(-2, 10).map(lambda k: lo + w * k / 8)
    # anywhere, to 1e-12 of the range (no MF narrower than that: 1 / width overflows)
    anywhere = st.floats(-0.25, 1.25).map(lambda u: lo + w * round(u, 12))
    return sorted(draw(st.lists(st.one_of(lattice, anywhere), min_size=n, max_size=n)))


def mf_shapes(draw, lo, hi, count, output):
    """``count`` triangles/trapezoids over (lo, hi), some with shoulders."""
    shapes = {}
    for k in range(count):
        pts = corners(draw, lo, hi, draw(st.sampled_from([3, 4])))
        pts[0] = min(pts[0], hi - 0.01 * (hi - lo))   # not beyond the range
        pts[-1] = max(pts[-1], lo + 0.01 * (hi - lo))
        pts = sorted(pts)
        shoulder = draw(st.sampled_from(["none", "none", "low", "high"]))
        if shoulder == "low":
            pts[0] = pts[1] = lo
        elif shoulder == "high":
            pts[-1] = pts[-2] = hi
        pts = sorted(pts)
        if output:  # no vertical edge strictly inside the output range
            if pts[0] == pts[1] and lo < pts[0] < hi:
                pts[0] = draw(st.sampled_from([lo - 0.1 * (hi - lo), lo]))
            if pts[-1] == pts[-2] and lo < pts[-1] < hi:
                pts[-1] = draw(st.sampled_from([hi + 0.1 * (hi - lo), hi]))
            pts = sorted(pts)
        shapes[f"M{k}"] = pts
    return shapes


def a_range(draw):
    lo = draw(st.floats(-5, 5, allow_nan=False))
    return [lo, lo + draw(st.floats(0.1, 20, allow_nan=False))]


@st.composite
def rule_bases(draw) -> RuleBase:
    er, dr, orng = a_range(draw), a_range(draw), a_range(draw)
    e_mf = mf_shapes(draw, *er, draw(st.integers(2, 5)), False)
    d_mf = mf_shapes(draw, *dr, draw(st.integers(2, 5)), False)
    o_mf = mf_shapes(draw, *orng, draw(st.integers(2, 5)), True)
    labels = sorted(o_mf)
    rules = [[draw(st.sampled_from(labels)) for _ in e_mf] for _ in d_mf]
    try:
        return load_rule_bases({"kp": {"error_range": er, "error_rate_range": dr,
                                       "output_range": orng, "error_mf": e_mf,
                                       "error_rate_mf": d_mf, "output_mf": o_mf,
                                       "rules": rules}})["kp"]
    except ValueError:  # e.g. an MF squeezed to a point inside the range
        assume(False)


def grid_points(rb_range, mfs, n):
    """n points over a little more than the range, plus every in-range corner."""
    lo, hi = rb_range
    pts = {v for _, s in mfs for v in s if lo <= v <= hi}
    return np.concatenate([np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), n),
                           sorted(pts)])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rule_bases())
def test_drawn_rule_bases_agree_with_numpy(rb):
    e = grid_points(rb.error_range, rb.error_mfs, 23)
    de = grid_points(rb.error_rate_range, rb.error_rate_mfs, 19)
    ref = numpy_grid(rb, e, de)
    assert np.abs(exact_grid(rb, e, de) - ref).max() <= TOLERANCE * width(rb)
    few_e, few_de = e[::4], de[::4]
    assert (np.abs(python_kernel(rb, few_e, few_de) - numpy_grid(rb, few_e, few_de)).max()
            <= TOLERANCE * width(rb))
    assert_tables_agree(rb, 17, 13)


def test_point_output_mfs_at_the_range_ends_agree_with_numpy():
    """An output MF squeezed to a range end ((lo, lo, lo)) is allowed; both
    evaluators integrate it the same way."""
    rb = load_rule_bases({"kp": {"output_range": [0.0, 1.0], "output_mf": {
        "P": [0.0, 0.0, 0.0], "A": [0.0, 0.3, 0.6], "B": [0.4, 1.0, 1.0], "Q": [1.0, 1.0, 1.0]},
        "rules": [["P", "A", "B", "Q", "P"]] * 5}})["kp"]
    e, de = np.linspace(-1, 1, 17), np.linspace(-10, 10, 9)
    ref = numpy_grid(rb, e, de)
    assert np.abs(exact_grid(rb, e, de) - ref).max() <= TOLERANCE
    assert np.abs(python_kernel(rb, e, de) - ref).max() <= TOLERANCE


# ------------------------------------------------------------------ numba: missing, cache
def test_without_numba_the_tables_come_from_numpy(monkeypatch):
    import numba

    monkeypatch.setattr(numba.config, "DISABLE_JIT", True)
    assert kernel._compiled_centroid_grid.__wrapped__() is None
    monkeypatch.setattr(numba.config, "DISABLE_JIT", False)
    assert kernel._compiled_centroid_grid.__wrapped__() is not None
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba fails
    assert kernel._compiled_centroid_grid.__wrapped__() is None
    monkeypatch.setattr(kernel, "_compiled_centroid_grid", lambda: None)
    rb = default_rule_bases()["kd"]
    e, de = np.linspace(-1, 1, 9), np.linspace(-10, 10, 7)
    assert np.array_equal(exact_grid(rb, e, de), numpy_grid(rb, e, de))


def test_a_fresh_process_loads_the_compiled_kernel_from_the_cache():
    exact_grid(default_rule_bases()["kp"], [0.0], [0.0])  # compiled (or loaded) and cached
    code = textwrap.dedent("""
        from controllers.fuzzy import default_rule_bases, kernel
        kernel.exact_grid(default_rule_bases()["kp"], [0.1], [0.2])
        stats = kernel._compiled_centroid_grid().stats
        print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["1", "0"], out
