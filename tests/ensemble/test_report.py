"""cosim.ensemble.report: the figures are PNG files, one per scenario and
kind, every figure closed; report.md holds the spec and the statistics'
numbers, and is written atomically."""
from __future__ import annotations

import json
import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from cosim.ensemble.report import FIGURE_KINDS, ensemble_figures, render_report, write_report
from cosim.ensemble.statistics import ensemble_statistics
from cosim.results import write_json
from tests.ensemble.test_statistics import _ishigami, _saltelli_table, make_table

PNG = b"\x89PNG\r\n\x1a\n"
VARIED = ["plant.m", "trajectory.kind"]
SPEC = {"runs": 40, "sampling": "random", "seed": 3, "presets": ["pd", "fuzzy", "fixed_mid"],
        "scenarios": ["ideal", "wind gust"],
        "vary": {"plant.m": {"uniform": [1.35, 1.65]},
                 "trajectory.kind": {"choice": ["spiral", "figure_eight"]},
                 "simulation.seed": "per_run"}}


@pytest.fixture(scope="module")
def ensemble():
    """A random ensemble of 40 samples, 3 presets, 2 scenarios (one name with a
    space), a numeric and a string key, diverged and failed runs."""
    n, presets, scenarios = 40, SPEC["presets"], SPEC["scenarios"]
    rng = np.random.default_rng(8)
    m = rng.uniform(1.35, 1.65, n)
    kind = rng.choice(["spiral", "figure_eight"], n)
    reps = len(presets) * len(scenarios)
    t = make_table(range(n), presets, scenarios,
                   extra={"plant.m": np.tile(m, reps),
                          "trajectory.kind": np.tile(kind, reps).astype(object)})
    k = len(t["sample"])
    for name in ("rmse_x", "rmse_y", "rmse_z", "chattering_U1"):
        t[name] = rng.gamma(3.0, 0.05, k) * np.where(t["preset"] == "pd", 2.0, 1.0)
    t["status"][::17] = "diverged"
    t["status"][5] = "failed"
    return t, ensemble_statistics(t, VARIED)


@pytest.fixture(scope="module")
def drawn(ensemble, tmp_path_factory):
    """The ensemble's figures, drawn once: (folder, figures)."""
    table, stats = ensemble
    folder = tmp_path_factory.mktemp("figures")
    plt.close("all")
    return folder, ensemble_figures(table, VARIED, folder, stats)


def _no_tmp(folder):
    return not [p for p in folder.rglob("*") if ".tmp" in p.name]


def test_the_figures_are_pngs_one_per_scenario_and_kind(drawn):
    tmp_path, figures = drawn
    assert figures == {f"{kind}_{sc}": f"{kind}_{sc}.png"
                       for sc in ("ideal", "wind_gust") for kind in ("distributions", "vs_keys")}
    for name in figures.values():
        assert (tmp_path / name).read_bytes()[:8] == PNG
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(figures.values())
    assert plt.get_fignums() == []  # every figure closed
    assert _no_tmp(tmp_path)


def test_the_figures_without_statistics_or_keys(ensemble, tmp_path):
    table, _ = ensemble
    figures = ensemble_figures(table, [], tmp_path)
    assert sorted(figures) == ["distributions_ideal", "distributions_wind_gust"]
    # a preset with no complete run of a scenario gets an empty box
    one = make_table(range(3), ("pd", "fuzzy"), status=["complete"] * 3 + ["diverged"] * 3,
                     extra={"plant.m": [1.4, 1.5, 1.6] * 2})
    (tmp_path / "one").mkdir()
    figures = ensemble_figures(one, ["plant.m"], tmp_path / "one")
    assert (tmp_path / "one" / figures["vs_keys_disturbed"]).read_bytes()[:8] == PNG


def test_a_sobol_study_adds_its_bar_chart(tmp_path):
    varied = ["plant.m", "plant.Ix", "plant.Iz"]
    table = _saltelli_table(16, _ishigami, varied, presets=("pd", "fuzzy"))
    stats = ensemble_statistics(table, varied, sampling="sobol")
    figures = ensemble_figures(table, varied, tmp_path, stats)
    assert set(figures) == {f"{kind}_disturbed" for kind in FIGURE_KINDS}
    assert (tmp_path / figures["sobol_disturbed"]).read_bytes()[:8] == PNG
    text = render_report({"statistics": stats, "figures": figures})
    s1 = stats["sobol"]["disturbed"]["fuzzy"]["rmse_x"]["plant.Ix"]
    assert f"{s1['S1']:.3g} ± {s1['S1_conf']:.2g}, {s1['ST']:.3g} ± {s1['ST_conf']:.2g}" in text
    assert "- rms_U1: n/a, rms_U1 does not vary over the 80 runs" in text
    assert "![sobol_disturbed](sobol_disturbed.png)" in text


def _summary(stats, figures):
    return {"spec": SPEC, "statistics": stats, "figures": figures, "runs_file": "runs.parquet",
            "wall_s": 12.25, "status": "complete"}


def test_the_report_holds_the_spec_and_the_numbers(ensemble, drawn, tmp_path):
    _, stats = ensemble
    figures = dict(drawn[1])
    figures["convergence"] = "convergence.png"  # a figure of the caller's
    write_report(tmp_path / "report.md", _summary(stats, figures))
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert _no_tmp(tmp_path)
    # the spec
    assert "- sampling: random" in text and "- presets: pd, fuzzy, fixed_mid" in text
    assert "| `plant.m` | uniform = [1.35, 1.65] |" in text
    assert "| `simulation.seed` | per_run |" in text
    assert "- the ensemble's wall time: 12.25 s" in text and "[`runs.parquet`](runs.parquet)" in text
    # per scenario: rates, metrics, pairs, claim, figures
    for sc in ("ideal", "wind gust"):
        assert f"## Scenario {sc}" in text
        g = stats["groups"][sc]["fuzzy"]
        f = g["metrics"]["rmse_y"]
        assert (f"{f['mean']:.4g} [{f['ci_low']:.4g}, {f['ci_high']:.4g}], {f['median']:.4g}, "
                f"{f['p5']:.4g}–{f['p95']:.4g} (n = {f['n']})") in text
        assert f"{100 * g['divergence_rate']:.1f} %" in text
        q = stats["paired"][sc]["fixed_mid"]
        r = q["rmse_x"]
        assert (f"{r['improvement_pct']:+.1f} [{r['ci_low']:+.1f}, {r['ci_high']:+.1f}], "
                f"{r['median_pct']:+.1f}, p = {r['wilcoxon_p']:.2g}, {r['pairs']}") in text
        assert (f"| fixed_mid | {q['claim_held']} | {q['claim_samples']} | "
                f"{100 * q['claim_share']:.3g} % | [{100 * q['claim_ci'][0]:.3g} %, "
                f"{100 * q['claim_ci'][1]:.3g} %] |") in text
    assert "![vs_keys_wind_gust](vs_keys_wind_gust.png)" in text
    assert "## Other figures\n\n![convergence](convergence.png)" in text
    assert "Sobol" not in text


def test_the_report_from_summary_json(ensemble, tmp_path):
    # summary.json writes NaN as null: the report reads it back as n/a
    table, _ = ensemble
    few = {k: v[:6] for k, v in table.items()}  # pd of ideal: samples 0-5
    stats = ensemble_statistics(few, VARIED)
    write_json(tmp_path / "summary.json", {"statistics": stats})
    back = json.loads((tmp_path / "summary.json").read_text())
    assert back["statistics"]["groups"]["ideal"]["pd"]["metrics"]["rms_U1"]["ci_low"] == 1.0
    back["statistics"]["groups"]["ideal"]["pd"]["metrics"]["rmse_x"]["ci_low"] = None
    write_report(tmp_path / "report.md", back)
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "[n/a, " in text and "Paired" not in text and "## Spec" not in text
    assert "status" not in text.split("##")[0]


def test_a_report_that_cannot_be_written_leaves_nothing(ensemble, tmp_path):
    _, stats = ensemble
    with pytest.raises(KeyError):
        write_report(tmp_path / "report.md", {"spec": SPEC})  # no statistics
    with pytest.raises(FileNotFoundError):
        write_report(tmp_path / "missing" / "report.md", _summary(stats, {}))
    assert list(tmp_path.iterdir()) == []


def test_a_nan_wall_time_reads_n_a(ensemble):
    _, stats = ensemble
    text = render_report(_summary(stats, {}) | {"wall_s": math.nan})
    assert "- the ensemble's wall time: n/a s" in text
