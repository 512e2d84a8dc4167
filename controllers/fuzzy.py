"""Fuzzy gain scheduling of the PD position loop (Tables 1 and 2 of the paper).

Two Mamdani systems, one for Kp and one for Kd, each with the inputs error
e = ref - pos (range [-1, 1]) and error rate e' = ref' - vel (range [-10, 10]).
Inputs outside the ranges are clipped. Min is used for AND and for the
implication, max for the aggregation, and the output is the centroid of the
aggregated set over the output range.

A rule base is data (:class:`RuleBase`): the ranges, piecewise-linear
membership functions given by their corner points, and the rule table of
output labels. **Rule-table orientation**: ``rules[i][j]`` is the output label
for error-rate label ``i`` and error label ``j`` (rows = error rate, columns =
error, the tables' "De/e" header), labels in the order the membership
functions are listed.

Membership functions are triangles ``(a, b, c)`` or trapezoids
``(a, b, c, d)`` (a <= b <= c <= d; a triangle is the trapezoid with b = c).
``a = b`` at the lower range end (or ``c = d`` at the upper end) makes a
shoulder. Output membership functions may not have a vertical edge strictly
inside the output range.

Evaluators
----------
* :meth:`RuleBase.evaluate` / :func:`evaluate_exact`: the exact centroid.
  The aggregated set is piecewise linear, and all its corners are known in
  closed form (membership-function corners, the points where an edge crosses a
  firing level, and the points where two edges cross), so the centroid is
  integrated exactly between them. Tolerance: floating-point rounding only
  (|error| < 1e-12 of the output range).
  If no rule fires (possible only with membership functions that leave a gap),
  the output is the middle of the output range.
* :class:`FastEvaluator`: a table of the exact outputs on a regular grid over
  the input ranges, each cell split into two triangles and interpolated
  linearly on the triangle (not bilinearly: see the class). With the default
  grid it agrees with the exact evaluator to within 1e-3 of the output range everywhere
  (tests/controllers/test_fuzzy.py checks a grid denser than the table, edges
  included). Kp and Kd share one lookup (:func:`locate`, then :func:`interpolate`
  per table), which the scheduler's law and the evaluator both call. Tables are
  cached in memory per rule base (the 16 used last).
* :func:`exact_grid` / :func:`build_table`: the exact outputs on a grid, for
  the tables: the same mathematics as :func:`evaluate_exact` in a kernel
  compiled by numba (:func:`_centroid_grid`: the input grades per row and
  column, the fixed breakpoints sorted once per rule base, only the level
  crossings added per point), 7-10 times faster (``python -m
  benchmarks.fuzzy_costs``); agrees with it to 1e-12 of the output range
  (tests/controllers/fuzzy/test_fuzzy_compiled.py). :class:`FastEvaluator`
  builds every table with it, in every process, so that every engine and
  process runs the same tables bit for bit (a process that runs only the
  Python master then loads numba too: about 100 MB).

Blocks
------
* :class:`FuzzyGainScheduler` (one per horizontal axis) and :class:`FixedGains`
  (the baseline's constant gains), ports ``ref ref_dot pos vel`` ->
  ``kp kd e e_dot``, where ``e`` and ``e_dot`` are the (clipped) fuzzy inputs.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import math
import os
import tomllib
import warnings
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from ._validate import ReadOnly, finite, init_readonly, nonnegative
from .block import LawBlock, NonFiniteInput, compilable

INPUT_LABELS = ("NB", "NS", "Z", "PS", "PB")
OUTPUT_LABELS = ("VS", "S", "M", "L", "VL")

#: Table 1 of the paper, Kp: rows = error-rate label NB..PB, columns = error label NB..PB.
TABLE_KP = (
    ("VL", "VL", "L", "M", "S"),
    ("VL", "L", "M", "S", "M"),
    ("L", "M", "VS", "M", "L"),
    ("M", "S", "M", "L", "VL"),
    ("S", "M", "L", "VL", "VL"),
)
#: Table 2 of the paper, Kd, same orientation.
TABLE_KD = (
    ("VL", "L", "M", "L", "VL"),
    ("L", "M", "S", "M", "L"),
    ("M", "S", "VS", "S", "M"),
    ("L", "M", "S", "M", "L"),
    ("VL", "L", "M", "L", "VL"),
)

ERROR_RANGE = (-1.0, 1.0)
ERROR_RATE_RANGE = (-10.0, 10.0)
KP_RANGE = (0.8, 1.3)
KD_RANGE = (0.3, 0.8)

_isfinite = math.isfinite


def even_triangles(lo: float, hi: float, labels) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """Evenly spaced triangles over [lo, hi], shoulders at the ends.

    For five labels over [-1, 1]: NB (-1, -1, -0.5), NS (-1, -0.5, 0),
    Z (-0.5, 0, 0.5), PS (0, 0.5, 1), PB (0.5, 1, 1).
    """
    n = len(labels)
    if n < 2:
        raise ValueError(f"at least two labels are needed, got {list(labels)!r}")
    pts = [lo + (hi - lo) * k / (n - 1) for k in range(n)]
    pts[-1] = hi  # exact end points (no rounding at the shoulder)
    out = []
    for k, lab in enumerate(labels):
        a = pts[max(k - 1, 0)]
        c = pts[min(k + 1, n - 1)]
        out.append((lab, (a, pts[k], c)))
    return tuple(out)


def _as_trap(shape: tuple[float, ...]) -> tuple[float, float, float, float]:
    if len(shape) == 3:
        return (shape[0], shape[1], shape[1], shape[2])
    return tuple(shape)  # type: ignore[return-value]


def _mf_array(tr, x: np.ndarray) -> np.ndarray:
    a, b, c, d = tr
    x = np.asarray(x, dtype=float)
    rise = (x - a) * (1.0 / (b - a)) if b > a else np.where(x >= a, 1.0, 0.0)
    fall = (d - x) * (1.0 / (d - c)) if d > c else np.where(x <= d, 1.0, 0.0)
    mu = np.minimum(rise, fall)
    np.minimum(mu, 1.0, out=mu)
    return np.maximum(mu, 0.0, out=mu)


def _check_range(where: str, value) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"{where} must be a pair [low, high], got {value!r}")
    lo = finite(f"{where}[0]", value[0])
    hi = finite(f"{where}[1]", value[1])
    if not lo < hi:
        raise ValueError(f"{where} must have low < high, got {value!r}")
    return (lo, hi)


def _check_mfs(where: str, mfs, rng, output: bool):
    if isinstance(mfs, Mapping):
        items = list(mfs.items())
    elif isinstance(mfs, (list, tuple)):
        items = list(mfs)
    else:
        raise ValueError(f"{where} must be a table label -> [a, b, c] or [a, b, c, d], "
                         f"got {mfs!r}")
    if len(items) < 2:
        raise ValueError(f"{where} needs at least two membership functions, got {mfs!r}")
    out = []
    seen = set()
    lo, hi = rng
    for item in items:
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise ValueError(f"{where}: bad entry {item!r}")
        label, shape = item
        if not isinstance(label, str) or not label:
            raise ValueError(f"{where}: label must be a non-empty string, got {label!r}")
        if label in seen:
            raise ValueError(f"{where}: duplicate label {label!r}")
        seen.add(label)
        key = f"{where}.{label}"
        if not isinstance(shape, (list, tuple)) or len(shape) not in (3, 4):
            raise ValueError(f"{key} must be [a, b, c] (triangle) or [a, b, c, d] "
                             f"(trapezoid), got {shape!r}")
        pts = tuple(finite(f"{key}[{k}]", v) for k, v in enumerate(shape))
        if any(pts[k] > pts[k + 1] for k in range(len(pts) - 1)):
            raise ValueError(f"{key} corners must be non-decreasing, got {list(shape)!r}")
        if pts[-1] <= lo or pts[0] >= hi:
            if not (pts[-1] == lo == pts[0] or pts[0] == hi == pts[-1]):
                raise ValueError(f"{key} = {list(shape)!r} lies outside the range {list(rng)!r}")
        tr = _as_trap(pts)
        if output:
            a, b, c, d = tr
            if (a == b and lo < a < hi) or (c == d and lo < d < hi):
                raise ValueError(f"{key} = {list(shape)!r} has a vertical edge inside the "
                                 f"output range {list(rng)!r}; only shoulders at the range "
                                 f"ends are allowed")
        out.append((label, pts))
    return tuple(out)


@dataclass(frozen=True)
class RuleBase:
    """One two-input Mamdani system (min AND/implication, max aggregation, centroid).

    Attributes
    ----------
    name : str
        For messages and plots, e.g. ``"kp"``.
    error_range, error_rate_range, output_range : (float, float)
        Universes of the error, the error rate and the output.
    error_mfs, error_rate_mfs, output_mfs : tuple of (label, corners)
        Membership functions; corners (a, b, c) or (a, b, c, d).
    rules : tuple of tuples of str
        ``rules[i][j]`` = output label for error-rate label i, error label j.
    """

    name: str
    error_range: tuple[float, float]
    error_rate_range: tuple[float, float]
    output_range: tuple[float, float]
    error_mfs: tuple
    error_rate_mfs: tuple
    output_mfs: tuple
    rules: tuple

    def __post_init__(self) -> None:
        n = self.name
        if not isinstance(n, str) or not n:
            raise ValueError(f"name must be a non-empty string, got {n!r}")
        set_ = object.__setattr__
        set_(self, "error_range", _check_range(f"{n}.error_range", self.error_range))
        set_(self, "error_rate_range",
             _check_range(f"{n}.error_rate_range", self.error_rate_range))
        set_(self, "output_range", _check_range(f"{n}.output_range", self.output_range))
        set_(self, "error_mfs", _check_mfs(f"{n}.error_mf", self.error_mfs,
                                           self.error_range, False))
        set_(self, "error_rate_mfs", _check_mfs(f"{n}.error_rate_mf", self.error_rate_mfs,
                                                self.error_rate_range, False))
        set_(self, "output_mfs", _check_mfs(f"{n}.output_mf", self.output_mfs,
                                            self.output_range, True))
        rules = self.rules
        nr, nc = len(self.error_rate_mfs), len(self.error_mfs)
        if (not isinstance(rules, (list, tuple)) or len(rules) != nr
                or any(not isinstance(r, (list, tuple)) or len(r) != nc for r in rules)):
            raise ValueError(f"{n}.rules must be a {nr} x {nc} table of output labels "
                             f"(rows = error-rate labels, columns = error labels), "
                             f"got {rules!r}")
        out_labels = [lab for lab, _ in self.output_mfs]
        for i, row in enumerate(rules):
            for j, lab in enumerate(row):
                if lab not in out_labels:
                    raise ValueError(f"{n}.rules[{i}][{j}] = {lab!r} is not an output label "
                                     f"(one of {out_labels})")
        set_(self, "rules", tuple(tuple(r) for r in rules))
        self._prepare()

    # ------------------------------------------------------------------ internals
    def _prepare(self) -> None:
        set_ = object.__setattr__
        e_tr = tuple(_as_trap(s) for _, s in self.error_mfs)
        d_tr = tuple(_as_trap(s) for _, s in self.error_rate_mfs)
        o_tr = tuple(_as_trap(s) for _, s in self.output_mfs)
        out_labels = [lab for lab, _ in self.output_mfs]
        # rule index: for each output label, the list of (row, col) cells.
        cells = tuple(tuple((i, j) for i, row in enumerate(self.rules)
                            for j, lab in enumerate(row) if lab == L) for L in out_labels)
        lo, hi = self.output_range
        # sloped edges of the output MFs as lines mu = p + q y
        edges = []
        for a, b, c, d in o_tr:
            if b > a:
                edges.append((-a / (b - a), 1.0 / (b - a)))
            if d > c:
                edges.append((d / (d - c), -1.0 / (d - c)))
        fixed = {lo, hi}
        for tr in o_tr:
            fixed.update(v for v in tr if lo <= v <= hi)
        for k1 in range(len(edges)):
            for k2 in range(k1 + 1, len(edges)):
                p1, q1 = edges[k1]
                p2, q2 = edges[k2]
                if q1 != q2:
                    y = (p2 - p1) / (q1 - q2)
                    if lo < y < hi:
                        fixed.add(y)
        # rule masks for the vectorised evaluator
        masks = np.zeros((len(out_labels), len(d_tr), len(e_tr)), dtype=bool)
        for L, cl in enumerate(cells):
            for i, j in cl:
                masks[L, i, j] = True
        set_(self, "_e_tr", e_tr)
        set_(self, "_d_tr", d_tr)
        set_(self, "_o_tr", o_tr)
        set_(self, "_edges", np.array(edges, dtype=float).reshape(-1, 2))
        set_(self, "_fixed", np.array(sorted(fixed)))
        set_(self, "_rule_index", tuple(np.flatnonzero(m.ravel()) for m in masks))

    # ------------------------------------------------------------------ public
    def evaluate(self, e: float, de: float) -> float:
        """Exact Mamdani output at (e, de); inputs are clipped to their ranges."""
        for name, v in (("e", e), ("de", de)):
            if not _isfinite(v):
                raise ValueError(f"{self.name}: input {name} must be finite, got {v!r}")
        return float(evaluate_exact(self, np.array([e], float), np.array([de], float))[0])

    def to_table(self) -> dict:
        """The rule base as a ``[fuzzy.<name>]`` TOML table (a plain dict)."""
        return {
            "error_range": list(self.error_range),
            "error_rate_range": list(self.error_rate_range),
            "output_range": list(self.output_range),
            "error_mf": {lab: list(s) for lab, s in self.error_mfs},
            "error_rate_mf": {lab: list(s) for lab, s in self.error_rate_mfs},
            "output_mf": {lab: list(s) for lab, s in self.output_mfs},
            "rules": [list(r) for r in self.rules],
        }


def evaluate_exact(rb: RuleBase, e, de, chunk: int = 2048) -> np.ndarray:
    """Exact centroid outputs of ``rb`` at arrays of points (e[k], de[k]).

    Inputs are clipped to their ranges. The aggregated set
    mu(y) = max_L min(alpha_L, mf_L(y)) is linear between consecutive points of
    the set {range ends, MF corners, edge-edge crossings, edge/level crossings},
    so trapezoid integration of mu and the exact first moment on each segment
    give the centroid up to rounding.
    """
    e = np.clip(np.asarray(e, dtype=float).ravel(), *rb.error_range)
    de = np.clip(np.asarray(de, dtype=float).ravel(), *rb.error_rate_range)
    if e.shape != de.shape:
        raise ValueError(f"e and de must have the same size, got {e.size} and {de.size}")
    out = np.empty(e.size)
    lo, hi = rb.output_range
    edges = rb._edges
    for s in range(0, e.size, chunk):
        ee = e[s:s + chunk]
        dd = de[s:s + chunk]
        n = ee.size
        me = np.stack([_mf_array(tr, ee) for tr in rb._e_tr], axis=1)     # n x ne
        md = np.stack([_mf_array(tr, dd) for tr in rb._d_tr], axis=1)     # n x nd
        fire = np.minimum(md[:, :, None], me[:, None, :]).reshape(n, -1)   # n x (nd ne)
        alpha = np.stack([fire[:, idx].max(axis=1) if idx.size else np.zeros(n)
                          for idx in rb._rule_index], axis=1)             # n x nout
        # candidate abscissae
        if edges.shape[0]:
            ycross = (alpha[:, None, :] - edges[None, :, 0, None]) / edges[None, :, 1, None]
            ycross = np.clip(ycross.reshape(n, -1), lo, hi)
            ys = np.concatenate([np.broadcast_to(rb._fixed, (n, rb._fixed.size)), ycross],
                                axis=1)
        else:
            ys = np.broadcast_to(rb._fixed, (n, rb._fixed.size)).copy()
        ys = np.sort(ys, axis=1)
        mu = np.zeros_like(ys)
        for L, tr in enumerate(rb._o_tr):
            mu = np.maximum(mu, np.minimum(alpha[:, L, None], _mf_array(tr, ys)))
        y0, y1 = ys[:, :-1], ys[:, 1:]
        m0, m1 = mu[:, :-1], mu[:, 1:]
        h = y1 - y0
        area = np.sum(h * (m0 + m1), axis=1) * 0.5
        moment = np.sum(h * (m0 * (2.0 * y0 + y1) + m1 * (y0 + 2.0 * y1)), axis=1) / 6.0
        with np.errstate(invalid="ignore", divide="ignore"):
            val = np.where(area > 0.0, moment / np.where(area > 0.0, area, 1.0),
                           0.5 * (lo + hi))
        out[s:s + n] = np.clip(val, lo, hi)
    return out


# ---------------------------------------------------------------------- compiled table build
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
    return numba.njit(cache=True, nogil=True)(_centroid_grid)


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

    Per point: the firing strengths alpha_L; then, per segment, the crossings
    of its edges with the firing levels, the only breakpoints of
    mu(y) = max_L min(alpha_L, mf_L(y)) inside it (a few, sorted by
    insertion); mu is linear between breakpoints, so the area and the first
    moment are summed exactly, as :func:`evaluate_exact` does.
    """
    n_e, n_le = me.shape
    n_d, n_ld = md.shape
    n_fix, n_out = fixed_mf.shape
    out = np.empty((n_d, n_e))
    alpha = np.zeros(n_out)
    levels = np.zeros(n_out)
    ys = np.zeros(n_out * n_out)  # a segment's crossings: edges x levels
    for j in range(n_d):
        for i in range(n_e):
            alpha[:] = 0.0
            for r in range(n_ld):
                if md[j, r] > 0.0:
                    for c in range(n_le):
                        w = min(md[j, r], me[i, c])
                        if w > alpha[rules[r, c]]:
                            alpha[rules[r, c]] = w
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
                    n_ys = 0  # the crossings inside (y0, yb), sorted
                    for L in range(n_out):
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
                out[j, i] = min(max(y, lo), hi)
            else:
                out[j, i] = 0.5 * (lo + hi)
    return out


# ---------------------------------------------------------------------- defaults
@functools.cache
def default_rule_base(name: str) -> RuleBase:
    """Table 1 (``"kp"``) or Table 2 (``"kd"``) with evenly spaced triangles
    (built once; a RuleBase is immutable)."""
    if name not in ("kp", "kd"):
        raise ValueError(f"default rule base name must be 'kp' or 'kd', got {name!r}")
    return _from_table(name, {})


def default_rule_bases() -> dict[str, RuleBase]:
    """Both defaults, ``{"kp": ..., "kd": ...}``."""
    return {"kp": default_rule_base("kp"), "kd": default_rule_base("kd")}


_KEYS = ("error_range", "error_rate_range", "output_range", "error_mf", "error_rate_mf",
         "output_mf", "rules")


def _from_table(name: str, table) -> RuleBase:
    if not isinstance(table, Mapping):
        raise ValueError(f"fuzzy.{name} must be a table, got {table!r}")
    unknown = sorted(set(table) - set(_KEYS))
    if unknown:
        raise ValueError(f"fuzzy.{name}: unknown key(s) {unknown}; valid keys: {list(_KEYS)}")
    where = f"fuzzy.{name}"
    er = _check_range(f"{where}.error_range", table.get("error_range", ERROR_RANGE))
    dr = _check_range(f"{where}.error_rate_range", table.get("error_rate_range",
                                                              ERROR_RATE_RANGE))
    orng = _check_range(f"{where}.output_range", table.get(
        "output_range", KP_RANGE if name == "kp" else KD_RANGE))
    e_mf = table.get("error_mf") or even_triangles(*er, INPUT_LABELS)
    d_mf = table.get("error_rate_mf") or even_triangles(*dr, INPUT_LABELS)
    o_mf = table.get("output_mf") or even_triangles(*orng, OUTPUT_LABELS)
    if "error_mf" in table and not table["error_mf"]:
        raise ValueError(f"{where}.error_mf must not be empty")
    if "error_rate_mf" in table and not table["error_rate_mf"]:
        raise ValueError(f"{where}.error_rate_mf must not be empty")
    if "output_mf" in table and not table["output_mf"]:
        raise ValueError(f"{where}.output_mf must not be empty")
    rules = table.get("rules", TABLE_KP if name == "kp" else TABLE_KD)
    if not rules:
        raise ValueError(f"{where}.rules must not be empty, got {rules!r}")
    return RuleBase(name=where, error_range=er, error_rate_range=dr, output_range=orng,
                    error_mfs=e_mf, error_rate_mfs=d_mf, output_mfs=o_mf, rules=rules)


def load_rule_bases(source=None) -> dict[str, RuleBase]:
    """Rule bases from a ``[fuzzy]`` table (dict) or a TOML file with one.

    ``source`` is ``None`` (the defaults), a dict with optional keys ``kp`` and
    ``kd`` (each a table with optional keys ``error_range``,
    ``error_rate_range``, ``output_range``, ``error_mf``, ``error_rate_mf``,
    ``output_mf``, ``rules``; a missing key takes its default, and missing
    membership functions are evenly spaced triangles over the given range), or
    a path (str or Path) to a TOML file whose optional ``[fuzzy]`` table has
    that schema. Everything is validated; errors name the key and the value.
    """
    if source is None:
        return default_rule_bases()
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        except OSError as exc:
            raise ValueError(f"cannot read fuzzy configuration {str(path)!r}: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{str(path)!r} is not valid TOML: {exc}") from None
        table = doc.get("fuzzy", {})
    else:
        table = source
    if not isinstance(table, Mapping):
        raise ValueError(f"fuzzy must be a table with keys 'kp' and 'kd', got {table!r}")
    unknown = sorted(set(table) - {"kp", "kd"})
    if unknown:
        raise ValueError(f"fuzzy: unknown key(s) {unknown}; valid keys: ['kp', 'kd']")
    return {name: _from_table(name, table.get(name, {})) for name in ("kp", "kd")}


# ---------------------------------------------------------------------- fast evaluator
#: The tables built or read in this process, least recently used first (at
#: most :data:`MAX_CACHED_TABLES`).
_TABLE_CACHE: dict = {}
#: Most tables kept in memory (about 1.4 MB each at the default grid): a tuner
#: builds a rule base per trial.
MAX_CACHED_TABLES = 16
#: A folder where the tables are kept between processes (:func:`keep_tables_in`), or None.
_TABLE_FOLDER: Path | None = None
#: Most table files kept in that folder (the least recently used are deleted).
MAX_STORED_TABLES = 64


def keep_tables_in(folder) -> None:
    """Keep every table built from now on in ``folder`` (a file per rule base and
    grid, named by the SHA-256 of both), and read it from there in later
    processes: a process that only runs (an ensemble's worker) then skips the
    build (0.15-0.3 s for Kp and Kd, and numba's start-up). The folder keeps the :data:`MAX_STORED_TABLES` tables used
    last (by modification time, which a read renews). ``None``: memory only
    (the default)."""
    global _TABLE_FOLDER
    _TABLE_FOLDER = None if folder is None else Path(folder)


def _table_file(key):
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:32]
    return _TABLE_FOLDER / f"fuzzy-table-{digest}.npz"


def _stored_table(key):
    """The table of ``key`` from the folder, or None (none kept, or unreadable)."""
    if _TABLE_FOLDER is None:
        return None
    try:
        with np.load(_table_file(key)) as f:
            values, flags, err = f["values"], f["anti"], float(f["centre_error"])
    except (OSError, KeyError, ValueError):
        return None
    if values.shape != (key[1] * key[2],) or flags.shape != values.shape:
        return None
    with contextlib.suppress(OSError):  # used now: the last to be deleted
        os.utime(_table_file(key))
    return array("d", values.tolist()), bytes(flags.tolist()), err


def _store_table(key, tab) -> None:
    if _TABLE_FOLDER is None:
        return
    path = _table_file(key)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            np.savez(fh, values=np.frombuffer(tab[0], dtype=float),
                     anti=np.frombuffer(tab[1], dtype=np.uint8).astype(bool),
                     centre_error=tab[2])
        os.replace(tmp, path)
    except OSError:  # a folder that cannot be made or written: memory only
        with contextlib.suppress(OSError):
            tmp.unlink()
        return
    _prune_tables(path.parent)


def _prune_tables(folder: Path) -> None:
    """Delete the table files of ``folder`` beyond the :data:`MAX_STORED_TABLES`
    modified last (a file another process deletes first is skipped)."""
    files = []
    for f in folder.glob("fuzzy-table-*.npz"):
        with contextlib.suppress(OSError):
            files.append((f.stat().st_mtime_ns, f.name, f))
    for *_, f in sorted(files, reverse=True)[MAX_STORED_TABLES:]:
        with contextlib.suppress(OSError):
            f.unlink()

#: Default table size (points per input) of the fast evaluator. With 4 k + 1
#: points the grid contains the corners of the default (evenly spaced)
#: membership functions.
FAST_GRID = (401, 401)


class FastEvaluator:
    """Piecewise-linear interpolation in a precomputed table of exact outputs.

    The table holds the exact outputs on a regular (n_e x n_de) grid over the
    input ranges. Each grid cell is split into two triangles along the
    diagonal that reproduces the exact output at the cell centre better, and
    the output is interpolated linearly on the triangle that contains the
    point. (The Mamdani surface has creases where two membership grades are
    equal; for evenly spaced membership functions these run along cell
    diagonals, which bilinear interpolation would smear.)

    Evaluates several rule bases sharing the same input ranges with one index
    computation (the scheduler uses it for (Kp, Kd)). Inputs are clipped.

    Parameters
    ----------
    rule_bases : sequence of RuleBase
        Systems to tabulate, all with the same error and error-rate ranges.
    n_e, n_de : int
        Table points along the error and the error rate (>= 2).
    """

    def __init__(self, rule_bases, n_e: int = FAST_GRID[0], n_de: int = FAST_GRID[1]) -> None:
        rbs = tuple(rule_bases)
        if not rbs or not all(isinstance(r, RuleBase) for r in rbs):
            raise ValueError(f"rule_bases must be RuleBase instances, got {rule_bases!r}")
        for r in rbs[1:]:
            if (r.error_range != rbs[0].error_range
                    or r.error_rate_range != rbs[0].error_rate_range):
                raise ValueError(f"rule bases {rbs[0].name} and {r.name} must share input "
                                 f"ranges, got {rbs[0].error_range}/{rbs[0].error_rate_range} "
                                 f"and {r.error_range}/{r.error_rate_range}")
        for nm, v in (("n_e", n_e), ("n_de", n_de)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ValueError(f"{nm} must be an integer >= 2, got {v!r}")
        self.rule_bases = rbs
        self.n_e, self.n_de = n_e, n_de
        self.e_lo, self.e_hi = rbs[0].error_range
        self.d_lo, self.d_hi = rbs[0].error_rate_range
        #: the table's geometry, the first constant of :func:`locate`
        self.grid = (n_e, n_e - 2, n_de - 2, self.e_lo, self.e_hi,
                     (n_e - 1) / (self.e_hi - self.e_lo), self.d_lo, self.d_hi,
                     (n_de - 1) / (self.d_hi - self.d_lo))
        #: per rule base: (values, anti), flat: values[j * n_e + i] (array of
        #: doubles) is the output at (e_i, de_j); anti[j * n_e + i] (bytes) is 1
        #: when cell (i, j) is split along its anti-diagonal.
        built = [self._table(r) for r in rbs]
        self.tables = [t for t, _ in built]
        #: per rule base: the largest |table - exact| at the cell centres, as a
        #: fraction of the output range (a build-time check of the grid; a
        #: RuntimeWarning is issued above 1e-3).
        self.centre_error = tuple(err for _, err in built)

    def _table(self, rb: RuleBase):
        key = (rb, self.n_e, self.n_de)
        tab = _TABLE_CACHE.pop(key, None)  # put back last: the most recently used
        cached = tab is not None
        if tab is None:
            tab = _stored_table(key)
        if tab is None:
            tab = build_table(rb, self.n_e, self.n_de)
            _store_table(key, tab)
        _TABLE_CACHE[key] = tab
        while len(_TABLE_CACHE) > MAX_CACHED_TABLES:
            del _TABLE_CACHE[next(iter(_TABLE_CACHE))]  # the least recently used
        if not cached and tab[2] > 1e-3:
            warnings.warn(f"fast fuzzy table of {rb.name} ({self.n_e} x {self.n_de}) is off "
                          f"by {tab[2]:.2g} of the output range at a cell centre; "
                          f"use a finer grid", RuntimeWarning, stacklevel=3)
        return tab[:2], tab[2]

    def __call__(self, e: float, de: float) -> tuple[float, ...]:
        """Outputs of every rule base at (e, de), in the order given."""
        e, de, k, fx, fy = locate(self.grid, e, de)
        return tuple(interpolate(v, anti, k, self.n_e, fx, fy) for v, anti in self.tables)


#: Centre errors closer than this (a fraction of the output range) are a tie,
#: broken in favour of the main diagonal.
TIE_TOLERANCE = 1e-12


def build_table(rb: RuleBase, n_e: int, n_de: int, compiled: bool = True):
    """The table of :class:`FastEvaluator` for ``rb`` on an (n_e x n_de) grid.

    Returns (values, anti, centre_error): the exact outputs (``array('d')``,
    ``values[j * n_e + i]`` at (e_i, de_j)), the flags of the cells split
    along their anti-diagonal (``bytes``), and the largest |table - exact| at
    the cell centres as a fraction of the output range. ``compiled``: the
    exact outputs from numba (:func:`exact_grid`), else from NumPy.
    """
    eg = np.linspace(*rb.error_range, n_e)
    dg = np.linspace(*rb.error_rate_range, n_de)
    V = exact_grid(rb, eg, dg, compiled)
    C = exact_grid(rb, 0.5 * (eg[:-1] + eg[1:]), 0.5 * (dg[:-1] + dg[1:]), compiled)
    main = 0.5 * (V[:-1, :-1] + V[1:, 1:])
    anti = 0.5 * (V[:-1, 1:] + V[1:, :-1])
    err_main, err_anti = np.abs(main - C), np.abs(anti - C)
    width = rb.output_range[1] - rb.output_range[0]
    # the anti-diagonal only where it is better by more than rounding: on a
    # plane both diagonals are exact, and the choice must not depend on the
    # last bits (NumPy and numba sum in different orders)
    anti_better = err_main - err_anti > TIE_TOLERANCE * width
    flags = np.zeros((n_de, n_e), dtype=bool)
    flags[:-1, :-1] = anti_better
    centre_error = float(np.where(anti_better, err_anti, err_main).max()) / width
    # contiguous storage (array of doubles, bytes of flags): random access is
    # about twice as fast as a list of Python floats (cache misses)
    return array("d", V.ravel().tolist()), bytes(flags.ravel().tolist()), centre_error


@compilable
def locate(grid, e, de):
    """Clip (e, de) to the table's input ranges and find its cell.

    ``grid`` = (n_e, n_e - 2, n_de - 2, e_lo, e_hi, 1 / cell width in e,
    de_lo, de_hi, 1 / cell width in de) (:attr:`FastEvaluator.grid`).
    Returns (e, de) clipped, the cell's flat index k and the position
    (fx, fy) in [0, 1]² inside the cell.
    """
    n, ni2, nj2, e_lo, e_hi, ie, d_lo, d_hi, id_ = grid
    if e < e_lo:
        e = e_lo
    elif e > e_hi:
        e = e_hi
    if de < d_lo:
        de = d_lo
    elif de > d_hi:
        de = d_hi
    fx = (e - e_lo) * ie
    i = int(fx)
    if i > ni2:
        i = ni2
    fx -= i
    fy = (de - d_lo) * id_
    j = int(fy)
    if j > nj2:
        j = nj2
    fy -= j
    return e, de, j * n + i, fx, fy


@compilable
def interpolate(v, anti, k, n, fx, fy):
    """Linear interpolation on the triangle of cell k containing (fx, fy)."""
    v00 = v[k]
    if anti[k]:
        if fx + fy <= 1.0:
            return v00 + fx * (v[k + 1] - v00) + fy * (v[k + n] - v00)
        v11 = v[k + n + 1]
        return v11 + (1.0 - fx) * (v[k + n] - v11) + (1.0 - fy) * (v[k + 1] - v11)
    v11 = v[k + n + 1]
    if fx >= fy:
        v10 = v[k + 1]
        return v00 + fx * (v10 - v00) + fy * (v11 - v10)
    v01 = v[k + n]
    return v00 + fy * (v01 - v00) + fx * (v11 - v01)


def fuzzy_gains(c, s, t, ref, ref_dot, pos, vel):
    """The law of :class:`FuzzyGainScheduler`: (Kp, Kd) from the tables, e, e'."""
    grid, vkp, akp, vkd, akd = c
    e = ref - pos
    de = ref_dot - vel
    if not _isfinite(e + de):
        raise NonFiniteInput("FuzzyGainScheduler", ref, ref_dot, pos, vel)
    e, de, k, fx, fy = locate(grid, e, de)
    n = grid[0]
    return (interpolate(vkp, akp, k, n, fx, fy), interpolate(vkd, akd, k, n, fx, fy), e, de)


def fixed_gains(c, s, t, ref, ref_dot, pos, vel):
    """The law of :class:`FixedGains`."""
    kp, kd = c
    e = ref - pos
    de = ref_dot - vel
    if not _isfinite(e + de):
        raise NonFiniteInput("FixedGains", ref, ref_dot, pos, vel)
    return (kp, kd, e, de)


# ---------------------------------------------------------------------- blocks
def _as_rule_bases(rule_bases) -> dict[str, RuleBase]:
    if rule_bases is None:
        return default_rule_bases()
    if isinstance(rule_bases, Mapping) and set(rule_bases) == {"kp", "kd"} and all(
            isinstance(v, RuleBase) for v in rule_bases.values()):
        return dict(rule_bases)
    return load_rule_bases(rule_bases)


class FuzzyGainScheduler(LawBlock):
    """Fuzzy gains for one horizontal axis (Tables 1 and 2).

    Parameters
    ----------
    rule_bases : dict {"kp": RuleBase, "kd": RuleBase}, a ``[fuzzy]`` table,
        a TOML path, or None (Tables 1 and 2 with the default shapes).
    dt : float or None
        Sample period (s); the block is static, the value is only validated.
    grid : (int, int)
        Fast-table size (points along e, e').

    Ports: ``ref ref_dot pos vel`` -> ``kp kd e e_dot`` with e = ref - pos and
    e_dot = ref_dot - vel clipped to the input ranges (the values the fuzzy
    systems actually saw).
    """

    inputs = ("ref", "ref_dot", "pos", "vel")
    outputs = ("kp", "kd", "e", "e_dot")
    law = staticmethod(fuzzy_gains)

    # Read-only: step() uses the tables built at construction.
    rule_bases = ReadOnly()
    evaluator = ReadOnly()
    dt = ReadOnly()

    def __init__(self, rule_bases=None, dt: float | None = None,
                 grid: tuple[int, int] = FAST_GRID) -> None:
        rbs = _as_rule_bases(rule_bases)
        if dt is not None:
            dt = finite("dt", dt)
            if dt <= 0:
                raise ValueError(f"dt must be > 0, got {dt!r}")
        init_readonly(self, "dt", dt)
        init_readonly(self, "rule_bases", rbs)
        if not isinstance(grid, (tuple, list)) or len(grid) != 2:
            raise ValueError(f"grid must be a pair (n_e, n_de), got {grid!r}")
        ev = init_readonly(self, "evaluator", FastEvaluator((rbs["kp"], rbs["kd"]), *grid))
        (vkp, akp), (vkd, akd) = ev.tables
        self.bind((ev.grid, vkp, akp, vkd, akd))


class FixedGains(LawBlock):
    """Constant PD gains with the scheduler's ports (the PD-SMC-HSMC baseline).

    ``e`` and ``e_dot`` are passed through unclipped (no fuzzy system sees them).
    """

    inputs = ("ref", "ref_dot", "pos", "vel")
    outputs = ("kp", "kd", "e", "e_dot")
    law = staticmethod(fixed_gains)

    # Read-only: they are the law's constants.
    kp = ReadOnly()
    kd = ReadOnly()

    def __init__(self, kp: float, kd: float) -> None:
        init_readonly(self, "kp", nonnegative("kp", kp))
        init_readonly(self, "kd", nonnegative("kd", kd))
        self.bind((self.kp, self.kd))
