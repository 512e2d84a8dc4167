"""Data and figures of the fuzzy gain surfaces (the paper's Figs. 4-7).

:func:`write_surfaces` writes into a folder:

* ``membership_kp.png``, ``membership_kd.png``: the membership functions of the
  error, the error rate and the output (the paper's Figs. 4 and 6, which the
  text extraction lost; these are the project's shapes);
* ``surface_kp.png``, ``surface_kd.png``: the control surfaces (Figs. 5, 7);
* ``surfaces.json``: for ``kp`` and ``kd``, the grids ``e`` and ``de`` and
  ``values[i][j]``, the exact evaluator's output at (``e[j]``, ``de[i]``).

Each file is written under a temporary name and renamed, with the ordinary
permissions (the umask applies). The command ``quadcosim fuzzy-surfaces``
(output folder, ``--force``, messages) is :mod:`cosim.commands.fuzzy_surfaces`; this
module does not import ``cosim``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .fuzzy import RuleBase, evaluate_exact, load_rule_bases

GRID = 41


def _atomic_write(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file is created by ``write`` itself (not ``mkstemp``, whose
    files are mode 0600), so the result has the ordinary permissions.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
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

    from .fuzzy.inference import _as_trap, _mf_array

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
