"""``quadcosim fuzzy-surfaces``: plot and tabulate the fuzzy gain surfaces.

Writes into ``--out`` (default ``results/fuzzy-surfaces``):

* ``membership_kp.png``, ``membership_kd.png``: the membership functions of the
  error, the error rate and the output (the paper's Figs. 4 and 6, which the
  text extraction lost; these are the project's shapes);
* ``surface_kp.png``, ``surface_kd.png``: the control surfaces (Figs. 5, 7);
* ``surfaces.json``: for ``kp`` and ``kd``, the grids ``e`` and ``de`` and
  ``values[i][j]``, the exact evaluator's output at (``e[j]``, ``de[i]``).

``--config FILE`` is a TOML file whose optional ``[fuzzy]`` table replaces
the default rule bases (schema in docs/controllers.md). Every file is written
under a temporary name and renamed, so a reader never sees half a file.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .fuzzy import RuleBase, evaluate_exact, load_rule_bases

DEFAULT_OUT = Path("results") / "fuzzy-surfaces"
GRID = 41


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML file with an optional [fuzzy] table")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--grid", type=int, default=GRID,
                        help=f"points per input of surfaces.json (>= 41, default {GRID})")


def _atomic_write(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def surface_table(rb: RuleBase, n: int = GRID) -> dict:
    """``{"e": [...], "de": [...], "values": [[...]]}``, values[i][j] at (e[j], de[i])."""
    e = np.linspace(*rb.error_range, n)
    de = np.linspace(*rb.error_rate_range, n)
    E, D = np.meshgrid(e, de)
    values = evaluate_exact(rb, E.ravel(), D.ravel()).reshape(n, n)
    return {"e": e.tolist(), "de": de.tolist(), "values": values.tolist(),
            "output_range": list(rb.output_range)}


def _plot_membership(rb: RuleBase, title: str, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .fuzzy import _as_trap, _mf_array

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for ax, (label, rng, mfs) in zip(axes, (
            ("error e", rb.error_range, rb.error_mfs),
            ("error rate e'", rb.error_rate_range, rb.error_rate_mfs),
            (title, rb.output_range, rb.output_mfs))):
        x = np.linspace(*rng, 1001)
        for name, shape in mfs:
            ax.plot(x, _mf_array(_as_trap(shape), x), label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("membership")
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlim(*rng)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=5, loc="lower center", bbox_to_anchor=(0.5, 1.0),
                  frameon=False)
    fig.suptitle(f"{title}: membership functions")
    fig.tight_layout()
    _atomic_write(path, lambda p: fig.savefig(p, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)


def _plot_surface(rb: RuleBase, table: dict, title: str, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    E, D = np.meshgrid(table["e"], table["de"])
    V = np.array(table["values"])
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(E, D, V, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("error e")
    ax.set_ylabel("error rate e'")
    ax.set_zlabel(title)
    ax.set_zlim(*rb.output_range)
    ax.set_title(f"{title}: control surface (exact centroid)")
    _atomic_write(path, lambda p: fig.savefig(p, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)


def write_surfaces(out: Path, rule_bases: dict[str, RuleBase] | None = None,
                   grid: int = GRID, plots: bool = True) -> dict[str, Path]:
    """Write the plots and ``surfaces.json`` into ``out``; returns name -> path."""
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 41:
        raise ValueError(f"grid must be an integer >= 41, got {grid!r}")
    rbs = rule_bases if rule_bases is not None else load_rule_bases(None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"description": "exact Mamdani outputs; values[i][j] is the output at "
                          "(e[j], de[i])"}
    written = {}
    for name, title in (("kp", "Kp"), ("kd", "Kd")):
        table = surface_table(rbs[name], grid)
        doc[name] = table
        if plots:
            for kind, fn in (("membership", _plot_membership), ("surface", None)):
                path = out / f"{kind}_{name}.png"
                if fn is None:
                    _plot_surface(rbs[name], table, title, path)
                else:
                    fn(rbs[name], title, path)
                written[path.stem] = path
    path = out / "surfaces.json"
    _atomic_write(path, lambda p: p.write_text(json.dumps(doc, indent=1) + "\n"))
    written["surfaces"] = path
    return written


def main(args: argparse.Namespace) -> int:
    try:
        rbs = load_rule_bases(args.config) if args.config is not None else None
        grid = getattr(args, "grid", GRID)
        if isinstance(grid, bool) or not isinstance(grid, int) or grid < 41:
            raise ValueError(f"--grid must be an integer >= 41, got {grid!r}")
    except ValueError as exc:
        print(f"quadcosim fuzzy-surfaces: {exc}", file=sys.stderr)
        return 2
    written = write_surfaces(args.out, rbs, grid)
    for path in written.values():
        print(path)
    return 0
