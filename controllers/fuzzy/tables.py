"""The tables of the fuzzy gain scheduler: built once per rule base and grid,
kept in bounded caches (memory, and a folder shared between processes), and
read by the scheduler's law.

:class:`FastEvaluator`: a table of the exact outputs on a regular grid over
the input ranges, each cell split into two triangles and interpolated
linearly on the triangle (not bilinearly: see the class). With the default
grid it agrees with the exact evaluator to within 1e-3 of the output range
everywhere (tests/controllers/fuzzy/test_tables.py checks a grid denser than
the table, edges included). Kp and Kd share one lookup (:func:`locate`, then
:func:`interpolate` per table), which the scheduler's law and the evaluator
both call. Tables are cached in memory per rule base (the 16 used last), and
in a folder (:func:`keep_tables_in`; by default :func:`default_folder`, the
compiled loops' cache, so that only the first process builds a table).

:func:`build_table` takes the exact outputs from
:func:`~controllers.fuzzy.kernel.exact_grid` (the kernel compiled by numba),
so that every engine and process runs the same tables bit for bit. A file
in the folder is named by a digest of everything the table depends on
(:func:`table_digest`: the rule base, the grid, the code of the kernel and
of this package, the numba and llvmlite releases, NumPy's version): a
process that reads its tables does not import numba (about 100 MB).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import warnings
from array import array
from pathlib import Path

import numpy as np

from ..block import compilable
from .inference import RuleBase, default_rule_bases
from .kernel import exact_grid

# ---------------------------------------------------------------------- the caches
#: The tables built or read in this process, least recently used first (at
#: most :data:`MAX_CACHED_TABLES`).
_TABLE_CACHE: dict = {}
#: Most tables kept in memory (about 1.4 MB each at the default grid): a tuner
#: builds a rule base per trial.
MAX_CACHED_TABLES = 16
#: Most table files kept in that folder (the least recently used are deleted,
#: the default rule bases' last).
MAX_STORED_TABLES = 64


def default_folder() -> Path:
    """The folder the tables are kept in unless :func:`keep_tables_in` says
    otherwise: ``fuzzy`` in the compiled loops' cache folder
    (``cosim.compiled.codegen.cache_dir``): ``$QUADCOSIM_CACHE_DIR/fuzzy``,
    else ``build/compiled/fuzzy`` of the source checkout, else
    ``~/.cache/quadcosim/compiled/fuzzy``."""
    env = os.environ.get("QUADCOSIM_CACHE_DIR")
    if env:
        return Path(env).expanduser() / "fuzzy"
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and os.access(root, os.W_OK):
        return root / "build" / "compiled" / "fuzzy"
    return Path.home() / ".cache" / "quadcosim" / "compiled" / "fuzzy"


#: The folder where the tables are kept between processes (:func:`keep_tables_in`),
#: or None (memory only).
_TABLE_FOLDER: Path | None = default_folder()


def keep_tables_in(folder) -> None:
    """Keep every table built from now on in ``folder`` (a file per rule base and
    grid, named by :func:`table_digest`), and read it from there: a process
    whose tables are there skips the build (0.15-0.3 s for Kp and Kd, and
    numba's import). The folder keeps the :data:`MAX_STORED_TABLES` tables
    used last (by modification time, which a read renews; the default rule
    bases' tables at the default grid are deleted last). ``None``: memory
    only. Until called: :func:`default_folder`, read when this module is
    imported."""
    global _TABLE_FOLDER
    _TABLE_FOLDER = None if folder is None else Path(folder)


def _release(package: str) -> bytes:
    """The installed release of ``package`` as its ``_version.py`` (numba and
    llvmlite write their version there), read without importing it; empty
    if it is not installed."""
    spec = importlib.util.find_spec(package)
    origin = None if spec is None or spec.origin is None else Path(spec.origin)
    version = None if origin is None else origin.with_name("_version.py")
    return version.read_bytes() if version is not None and version.is_file() else b""


@functools.cache
def _builder_digest() -> str:
    """SHA-256 of what builds a table besides its rule base and grid: the code
    of this package's modules (the kernel, the evaluator, this one), the numba
    and llvmlite releases, whether numba's JIT is disabled (the NumPy
    evaluator then builds), and NumPy's version."""
    h = hashlib.sha256()
    for module in ("inference.py", "kernel.py", "tables.py"):
        h.update(module.encode() + b"\0" + Path(__file__).with_name(module).read_bytes())
    for package in ("numba", "llvmlite"):
        h.update(_release(package))
    h.update(f"{os.environ.get('NUMBA_DISABLE_JIT', '')}\0{np.__version__}".encode())
    return h.hexdigest()


def table_digest(rb: RuleBase, n_e: int, n_de: int) -> str:
    """The name of the table of ``rb`` on an (n_e x n_de) grid in the folder:
    SHA-256 of the rule base, the grid and :func:`_builder_digest` (the first
    32 hexadecimal digits)."""
    key = repr((rb, n_e, n_de)) + _builder_digest()
    return hashlib.sha256(key.encode()).hexdigest()[:32]


def _table_file(key):
    return _TABLE_FOLDER / f"fuzzy-table-{table_digest(*key)}.npz"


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
    return _as_table(values, flags.astype(np.uint8), err)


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
    modified last, the default rule bases' tables at the default grid last (a
    tuner's trials do not push them out; a file another process deletes first
    is skipped)."""
    rbs = default_rule_bases()
    defaults = {f"fuzzy-table-{table_digest(rbs[name], *FAST_GRID)}.npz" for name in rbs}
    files = []
    for f in folder.glob("fuzzy-table-*.npz"):
        with contextlib.suppress(OSError):
            files.append((f.name in defaults, f.stat().st_mtime_ns, f.name, f))
    for *_, f in sorted(files, reverse=True)[MAX_STORED_TABLES:]:
        with contextlib.suppress(OSError):
            f.unlink()


# ---------------------------------------------------------------------- the tables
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
    return _as_table(V.ravel(), flags.ravel().astype(np.uint8), centre_error)


def _as_table(values: np.ndarray, flags: np.ndarray, centre_error: float):
    """(values, anti, centre_error) as the scheduler's law takes them: contiguous
    storage (an array of doubles, bytes of flags), where random access is about
    twice as fast as in a list of Python floats (cache misses)."""
    table = array("d")
    table.frombytes(np.ascontiguousarray(values, dtype=float).view(np.uint8))
    return table, np.ascontiguousarray(flags, dtype=np.uint8).tobytes(), centre_error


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
