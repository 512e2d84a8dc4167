"""The exact outputs of a rule base on a grid, for the tables: the mathematics
of :func:`~controllers.fuzzy.inference.evaluate_exact` in a kernel that numba
compiles.

:func:`exact_grid` runs :func:`_centroid_grid` (the input grades per row and
column, the fixed breakpoints sorted once per rule base, only the level
crossings added per point) compiled by numba, 7-10 times faster than NumPy
(``python -m benchmarks.fuzzy_costs``); it agrees with ``evaluate_exact`` to
1e-12 of the output range (tests/controllers/fuzzy/test_kernel.py). The
kernel is plain Python (CPython runs it in the tests); numba is imported on
the first compiled build only, not with this module.
"""
from __future__ import annotations

import functools
import types

import numpy as np

from .inference import RuleBase, _mf_array, evaluate_exact


def _segment_forms(rb: RuleBase):
    """Each output MF inside each segment between two consecutive fixed points
    of ``rb`` (the corners are fixed points, so one piece per segment), as
    arrays (segments x MFs): ``top`` (1 where it is 1, else 0), and
    ``x0, k``: mf(y) = top + (y - x0) k (k = 0 off the edges; the rounding of
    :func:`_mf_array`), ``p, q``: the edge as mu = p + q y (those of
    ``rb._edges``, for the crossings with the firing levels)."""
    fixed = rb._fixed
    mid = 0.5 * (fixed[:-1] + fixed[1:])
    top, x0, k, p, q = (np.zeros((mid.size, len(rb._o_tr))) for _ in range(5))
    for L, (a, b, c, d) in enumerate(rb._o_tr):
        top[(mid >= b) & (mid <= c), L] = 1.0
        rise = (mid > a) & (mid < b)  # (never with a = b, nor the fall with c = d)
        fall = (mid > c) & (mid < d)
        for on, x, w in ((rise, a, b - a), (fall, d, c - d)):
            if on.any():
                x0[on, L], k[on, L] = x, 1.0 / w
                p[on, L], q[on, L] = -x / w, 1.0 / w
    return top, x0, k, p, q


def exact_grid(rb: RuleBase, e, de, compiled: bool = True) -> np.ndarray:
    """Exact outputs of ``rb`` on the grid ``e x de``: ``out[j, i]`` at (e[i], de[j]).

    ``compiled=True``: :func:`_centroid_grid` compiled by numba (the same
    mathematics as :func:`evaluate_exact`; without numba, ``evaluate_exact``);
    ``compiled=False``: :func:`evaluate_exact` on every grid point.
    """
    e = np.asarray(e, dtype=float).ravel()
    de = np.asarray(de, dtype=float).ravel()
    kernel = _compiled_centroid_grid() if compiled else None
    if kernel is None:
        E, D = np.meshgrid(e, de)  # rows: de, columns: e
        return evaluate_exact(rb, E.ravel(), D.ravel()).reshape(de.size, e.size)
    return kernel(*_kernel_arguments(rb, e, de))


def _kernel_arguments(rb: RuleBase, e: np.ndarray, de: np.ndarray) -> tuple:
    """The arguments of :func:`_centroid_grid` for ``rb`` on the grid ``e x de``."""
    e = np.clip(e, *rb.error_range)
    de = np.clip(de, *rb.error_rate_range)
    me = np.stack([_mf_array(tr, e) for tr in rb._e_tr], axis=1)
    md = np.stack([_mf_array(tr, de) for tr in rb._d_tr], axis=1)
    labels = {lab: L for L, (lab, _) in enumerate(rb.output_mfs)}
    rules = np.array([[labels[lab] for lab in row] for row in rb.rules], dtype=np.int64)
    fixed_mf = np.stack([_mf_array(tr, rb._fixed) for tr in rb._o_tr], axis=1)
    lo, hi = rb.output_range
    return (me, md, rules, rb._fixed, fixed_mf) + _segment_forms(rb) + (lo, hi)


@functools.cache
def _compiled_centroid_grid():
    """:func:`_centroid_grid` compiled by numba (kept in numba's cache beside
    this module, so that a later process loads it), or None without numba or
    with its JIT disabled (``NUMBA_DISABLE_JIT=1``: CPython would run the
    kernel point by point)."""
    try:
        import numba
    except ImportError:
        return None
    if numba.config.DISABLE_JIT:
        return None
    return _jit(_centroid_grid, numba.njit(cache=True, nogil=True))


def _jit(fn: types.FunctionType, njit):
    """``fn`` compiled by the decorator ``njit``, with the kernel's functions
    that it calls (:data:`_PARTS`) compiled too and bound in its globals."""
    bound = dict(fn.__globals__)
    for part in _PARTS:
        if part.__name__ in fn.__code__.co_names:
            bound[part.__name__] = _jit(part, njit)
    f = types.FunctionType(fn.__code__, bound, fn.__name__, fn.__defaults__)
    f.__qualname__ = fn.__qualname__
    return njit(f)


def _centroid_grid(me, md, rules, fixed, fixed_mf, top, x0, k, p, q, lo, hi):
    """Exact centroids on a grid, for numba (a plain function: CPython runs it too).

    ``me[i, c]``, ``md[j, r]``: grades of the (clipped) error e_i in its MF c
    and of the error rate de_j in its MF r; ``rules[r, c]``: the output MF of
    the rule (r, c); ``fixed``: the sorted fixed breakpoints of the aggregated
    set (range ends, MF corners, edge-edge crossings), ``fixed_mf[s, L]`` the
    output MF L at ``fixed[s]``; inside the segment (fixed[s], fixed[s + 1])
    the MF L is ``top[s, L] + (y - x0[s, L]) k[s, L]``, and where it is an
    edge (k != 0) the line ``p[s, L] + q[s, L] y``.
    Returns ``out[j, i]``, the output at (e_i, de_j).

    Per point: the firing strengths alpha_L (:func:`_firing_strengths`), then
    their centroid (:func:`_centroid`).
    """
    n_e = me.shape[0]
    n_d = md.shape[0]
    n_out = fixed_mf.shape[1]
    out = np.empty((n_d, n_e))
    alpha = np.zeros(n_out)
    levels = np.zeros(n_out)
    ys = np.zeros(n_out * n_out)  # a segment's crossings: edges x levels
    for j in range(n_d):
        for i in range(n_e):
            _firing_strengths(me, md, rules, i, j, alpha)
            out[j, i] = _centroid(alpha, levels, ys, fixed, fixed_mf, top, x0, k, p, q, lo, hi)
    return out


def _firing_strengths(me, md, rules, i, j, alpha):
    """``alpha[L]``: the largest min(md[j, r], me[i, c]) over the rules (r, c)
    of the output MF L (0 where none fires), in place."""
    alpha[:] = 0.0
    for r in range(md.shape[1]):
        if md[j, r] > 0.0:
            for c in range(me.shape[1]):
                w = min(md[j, r], me[i, c])
                if w > alpha[rules[r, c]]:
                    alpha[rules[r, c]] = w


def _centroid(alpha, levels, ys, fixed, fixed_mf, top, x0, k, p, q, lo, hi):
    """The centroid of mu(y) = max_L min(alpha_L, mf_L(y)) over [lo, hi], the
    middle of the range if no rule fires (``levels`` and ``ys``: scratch).

    Per segment between fixed points, the crossings of its edges with the
    firing levels (:func:`_crossings`) are the only breakpoints of mu inside
    it; mu is linear between breakpoints, so the area and the first moment are
    summed exactly, as :func:`evaluate_exact` does.
    """
    n_fix, n_out = fixed_mf.shape
    n_lv = 0
    for L in range(n_out):
        if alpha[L] > 0.0:
            levels[n_lv] = alpha[L]
            n_lv += 1
    area = 0.0
    moment = 0.0
    if n_lv:
        m1 = 0.0
        for L in range(n_out):
            m1 = max(m1, min(alpha[L], fixed_mf[0, L]))
        for s in range(n_fix - 1):
            y0, yb = fixed[s], fixed[s + 1]
            m0 = m1
            n_ys = _crossings(s, y0, yb, levels, n_lv, k, p, q, ys)
            for n in range(n_ys + 1):
                if n < n_ys:
                    y1 = ys[n]
                    m1 = 0.0
                    for L in range(n_out):
                        mf = top[s, L] + (y1 - x0[s, L]) * k[s, L]
                        m1 = max(m1, min(alpha[L], mf))
                else:
                    y1 = yb
                    m1 = 0.0
                    for L in range(n_out):
                        m1 = max(m1, min(alpha[L], fixed_mf[s + 1, L]))
                h = y1 - y0
                area += h * (m0 + m1)
                moment += h * (m0 * (2.0 * y0 + y1) + m1 * (y0 + 2.0 * y1))
                y0, m0 = y1, m1
    if area > 0.0:
        y = (moment / 6.0) / (area * 0.5)
        return min(max(y, lo), hi)
    return 0.5 * (lo + hi)


def _crossings(s, y0, yb, levels, n_lv, k, p, q, ys):
    """The crossings of the edges of segment ``s`` (y0, yb) with the first
    ``n_lv`` firing levels, inside it, sorted by insertion into ``ys``; returns
    their number."""
    n_ys = 0
    for L in range(k.shape[1]):
        if k[s, L] != 0.0:
            for lv in range(n_lv):
                y = (levels[lv] - p[s, L]) / q[s, L]
                if y0 < y < yb:
                    at = n_ys
                    while at > 0 and ys[at - 1] > y:
                        ys[at] = ys[at - 1]
                        at -= 1
                    ys[at] = y
                    n_ys += 1
    return n_ys


#: the functions of the kernel that :func:`_centroid_grid` calls, compiled with it
_PARTS = (_firing_strengths, _centroid, _crossings)
