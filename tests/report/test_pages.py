"""report.html of real output folders (run in both file formats, compare,
ensemble, tune): one plotly.js, nothing loaded from elsewhere, the tables'
numbers those of the summaries, the traces within their budget, their
peaks those of the recorded rows; bad input refused naming the file."""
from __future__ import annotations

import base64
import html
import json
import re
import shutil

import numpy as np
import plotly.offline
import pytest

from cosim.report import KINDS, REPORT, write_report_html
from cosim.experiment.claim import claim_verdict
from cosim.report.recorded import load_run
from cosim.results import read_run

NEW_PLOT = re.compile(r'Plotly\.newPlot\(\s*"(figure-\d+)",\s*')


def figures_of(page: str) -> dict[str, list[dict]]:
    """figure id -> its traces, decoded from the page (typed arrays too)."""
    decoder = json.JSONDecoder()
    out = {}
    for m in NEW_PLOT.finditer(page):
        out[m.group(1)], _ = decoder.raw_decode(page, m.end())
    return out


def values(v) -> np.ndarray:
    """A trace's array: plotly's base64 typed array or a JSON list."""
    if isinstance(v, dict):
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"]))
    return np.asarray(v)


def check_self_contained(page: str) -> None:
    """plotly.js once, and outside it nothing that names another place to load from."""
    js = plotly.offline.get_plotlyjs()
    assert page.count(js) == 1 and page.count("plotly.js v") == 1
    ours = page.replace(js, "")
    assert not re.search(r'(src|href)\s*=\s*["\']?(https?:)?//', ours)
    assert "<link" not in ours and "@import" not in ours and "url(" not in ours


def written(folder, kind, **kwargs) -> str:
    path = write_report_html(folder, kind, **kwargs)
    assert path == folder / REPORT
    assert not list(folder.glob("*.tmp"))
    return path.read_text(encoding="utf-8")


def test_the_run_page_in_both_file_formats(run_folder, run_other_format):
    summary = json.loads((run_folder / "summary.json").read_text())
    entry = summary["results"]["realistic"]["fuzzy"]
    pages = {}
    for folder in (run_folder, run_other_format):
        pages[folder] = page = written(folder, "run")
        check_self_contained(page)
        for a in "xyz":
            assert f"{entry['rmse'][a]:.4f}" in page and f"{entry['max_abs_error'][a]:.4f}" in page
        figs = figures_of(page)
        # the 3D path, the errors, the gains, the inputs, the rotor speeds
        assert len(figs) == 5
        assert sum(t["type"] == "scatter3d" for t in figs["figure-1"]) == 2
        assert {t["name"] for t in figs["figure-5"]} >= {"Omega1 commanded", "Omega1 actual"}
        # the drawn error's peak is the recorded one (float32 for display)
        for k, a in enumerate("xyz"):
            e = values(figs["figure-2"][k]["y"])
            assert e.dtype == np.float32
            assert np.max(np.abs(e)) == pytest.approx(entry["max_abs_error"][a], rel=1e-6)
    a, b = (load_run(f, "fuzzy", "realistic") for f in (run_folder, run_other_format))
    assert {a.file[-4:], b.file[-4:]} == {".csv", "quet"}
    for name, (t, y) in a.series.items():
        assert np.array_equal(t, b.series[name][0])
        assert np.array_equal(y, b.series[name][1], equal_nan=True)  # the last row: no command


def test_a_diverged_run_is_drawn_and_marked(diverged_folder):
    page = written(diverged_folder, "run")
    s = json.loads((diverged_folder / "summary.json").read_text())
    assert s["status"] == "diverged"
    assert "The run stopped early: " + html.escape(s["error"]["message"]) in page
    assert 'href="pd-disturbed.diverged.' in page
    figs = figures_of(page)
    assert len(figs) == 5
    assert {t["name"] for t in figs["figure-2"]} == {"PD-SMC-HSMC [3] (diverged)"}


def test_a_run_file_with_some_signals_gets_the_figures_it_can(run_folder, tmp_path):
    from cosim.recorder import SimulationResult
    from cosim.results import write_parquet
    folder = tmp_path / "run"
    shutil.copytree(run_folder, folder, ignore=shutil.ignore_patterns(REPORT))
    path = next(folder.glob("fuzzy-realistic.*"))
    data = read_run(path)
    path.unlink()
    keep = ["time", "x", "z", "x_ref", "y_ref", "z_ref", "U1_applied", "Omega1"]
    write_parquet(folder / "fuzzy-realistic.parquet",
                  SimulationResult(keep, np.column_stack([data[k] for k in keep])))
    figs = figures_of(written(folder, "run"))
    # the errors in x and z, the inputs (U1 applied alone); no 3D path (no
    # y), no gains, no rotor speeds (one of four)
    assert len(figs) == 2
    assert [t["yaxis"] for t in figs["figure-1"]] == ["y", "y3"]
    assert [t["name"] for t in figs["figure-2"]] == ["Fuzzy-PD-SMC-HSMC applied"]


def test_long_traces_stay_within_their_budget(run_folder, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(run_folder, folder, ignore=shutil.ignore_patterns(REPORT))
    rows = len(next(iter(read_run(next(folder.glob("fuzzy-realistic.*"))).values())))
    assert rows == 2001
    full = written(folder, "run", max_points=3000)
    small = written(folder, "run", max_points=200)
    assert len(small) < len(full)
    lengths = [values(t["x"]).size for traces in figures_of(small).values() for t in traces]
    assert max(lengths) <= 200 and min(lengths) >= 20  # a 3D path: 22 bins of 3 signals
    assert max(values(t["x"]).size for t in figures_of(full)["figure-2"]) == rows  # not reduced


def test_the_compare_page(compare_folder):
    page = written(compare_folder, "compare")
    check_self_contained(page)
    s = json.loads((compare_folder / "summary.json").read_text())
    for scen, runs in s["results"].items():
        for p, e in runs.items():
            assert f"<td class=\"t\">{p}</td>" in page
            for a in "xyz":
                assert f"{e['rmse'][a]:.4f}" in page
        assert f"{s['improvement_percent'][scen]['x']:.1f}" in page
    assert f"{s['status']}, 9 runs in " in page  # 3 presets in ideal, disturbed, payload
    assert "0.3527" in page and "0.8239" in page  # the paper's Tables 4 and 5
    assert s["results"]["disturbed"]["pd"]["status"] == "diverged"
    assert '<td class="t">pd (diverged)</td>' in page
    assert "peak after 1 s (m)" in page and "back within 0.05 m after" in page
    assert html.escape(claim_verdict(s["claim"])) in page
    rob = s["robustness"]["scenarios"]["payload"]
    assert f"{rob['fixed_mid']['altitude']['max_abs_z_after']:.4f}" in page
    seeds = s["seeds"]["presets"]["fuzzy"]
    assert f"{seeds['claim_held']}/{seeds['claim_samples']}" in page
    figs = figures_of(page)
    # robustness 1, the seeds' distributions and metrics against the seed 2,
    # per scenario the 3D path, errors, gains, inputs, rotor speeds
    assert len(figs) == 1 + 2 + 2 * 5
    names = {t.get("name") for traces in figs.values() for t in traces}
    assert "PD-SMC-HSMC [3] applied" in names and "fixed_mid applied" not in names
    assert "fixed_mid" in names  # in the 3D paths and the errors
    assert 'href="fuzzy-ideal.' in page and 'href="seeds/"' in page


def test_the_ensemble_page(ensemble_folder):
    import pyarrow.parquet as pq
    page = written(ensemble_folder, "ensemble")
    check_self_contained(page)
    stats = json.loads((ensemble_folder / "summary.json").read_text())["statistics"]
    g = stats["groups"]["disturbed"]["fuzzy"]["metrics"]["rmse_x"]
    assert f"{g['mean']:.4g} [{g['ci_low']:.4g}, {g['ci_high']:.4g}]" in page
    s1 = stats["sobol"]["disturbed"]["pd"]["rmse_z"]["plant.m"]["S1"]
    assert f"{s1:.2g} / " in page
    figs = figures_of(page)
    assert len(figs) == 3  # distributions, against the keys, Sobol indices
    # the boxes: quartiles of the complete runs in the table
    t = pq.read_table(ensemble_folder / "runs.parquet").to_pydict()
    x = [v for v, p, st in zip(t["rmse_x"], t["preset"], t["status"])
         if p == "pd" and st == "complete"]
    box = next(b for b in figs["figure-1"] if b["name"] == "pd" and b["xaxis"] == "x")
    assert values(box["median"])[0] == pytest.approx(np.median(x), rel=1e-12)
    bars = [b for b in figs["figure-3"] if b["type"] == "bar" and b["name"] == "ST"]
    assert len(bars) == 2 * 4  # presets x main metrics


def test_the_tune_page(tune_folder):
    page = written(tune_folder, "tune")
    check_self_contained(page)
    s = json.loads((tune_folder / "summary.json").read_text())
    for r in s["table"]:
        assert f"{r['objective']:.4g}" in page
    assert f"{s['structures']['pd']['best']['params']['kp']:.4g}" in page
    figs = figures_of(page)
    assert len(figs) == 1 + 4 * 2  # the history; each ensemble's distributions and keys
    best = next(t for t in figs["figure-1"] if t["name"] == "pd best")
    h = np.array(s["structures"]["pd"]["history"])[:, 1]
    assert np.array_equal(values(best["y"]), np.minimum.accumulate(h))
    for name in ("train-tuned", "test-published"):
        assert f"Ensemble {name}" in page


def test_bad_input_is_refused_naming_it(run_folder, tmp_path):
    with pytest.raises(ValueError, match="kind 'bench' is not one of run, compare"):
        write_report_html(run_folder, "bench")
    assert KINDS == ("run", "compare", "ensemble", "tune")
    with pytest.raises(ValueError, match=f"{tmp_path}/summary.json: not found"):
        write_report_html(tmp_path, "run")
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match="summary.json: not a JSON summary"):
        write_report_html(tmp_path, "run")
    folder = tmp_path / "run"
    shutil.copytree(run_folder, folder, ignore=shutil.ignore_patterns(REPORT))
    for f in folder.glob("fuzzy-realistic.*"):
        f.unlink()
    with pytest.raises(ValueError, match=r"no run file fuzzy-realistic\.\{parquet,csv\}"):
        write_report_html(folder, "run")
    assert not (folder / REPORT).exists()


@pytest.mark.parametrize("kind", ["compare", "ensemble"])
def test_the_page_in_a_real_browser(kind, compare_folder, ensemble_folder, tmp_path):
    """Headless Chromium: every figure drawn (3D ones on a canvas), no error
    logged, nothing fetched, and a screenshot that is not blank."""
    import matplotlib.image as mpimg

    from .browser import open_page
    folder = {"compare": compare_folder, "ensemble": ensemble_folder}[kind]
    page = write_report_html(folder, kind)
    ids = re.findall(r'<div id="(figure-\d+)" class="plotly-graph-div"', page.read_text())
    opened = open_page(page, tmp_path)
    assert opened.errors == [], opened.errors  # [] : the hook ran and saw no error
    assert "Uncaught" not in opened.log
    assert "WebGL is not supported" not in opened.text  # plotly's notice instead of a 3D figure
    assert "RMSE" in opened.text or "Distributions" in opened.text
    assert sorted(opened.figures) == sorted(ids) and len(ids) == len(figures_of(page.read_text()))
    for fid, drawn in opened.figures.items():
        assert drawn["svg"] >= 1 and (drawn["traces"] >= 1 or drawn["canvas"] >= 1), (fid, drawn)
    gl = [f for f, traces in figures_of(page.read_text()).items()
          if any(t["type"] in ("scatter3d", "scattergl") for t in traces)]
    assert gl and all(opened.figures[f]["canvas"] >= 1 for f in gl)
    image = mpimg.imread(opened.screenshot)
    assert image.shape[:2] == (3000, 1200)
    pixels = (image[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    colours = np.unique(pixels, axis=0)
    assert len(colours) > 500, len(colours)  # text, tables and traces, not a blank page
    assert np.mean(np.all(pixels > 250, axis=1)) < 0.97


def test_the_browser_check_sees_errors_and_undrawn_figures(tmp_path):
    """The check above can fail: a script error, a console.error, a load from
    elsewhere and a figure div that nothing drew are all seen."""
    from .browser import open_page
    page = tmp_path / "bad.html"
    page.write_text('<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>'
                    '<div id="figure-1" class="plotly-graph-div"></div>'
                    '<img src="http://example.invalid/x.png">'
                    '<script>console.error("drawn wrong"); undefinedFunction();</script>'
                    "</body></html>")
    opened = open_page(page, tmp_path, size=(400, 300))
    assert opened.figures == {"figure-1": {"svg": 0, "traces": 0, "canvas": 0}}
    text = " ".join(opened.errors)
    assert "console.error: drawn wrong" in text and "undefinedFunction" in text
    assert "error: http://example.invalid/x.png" in text
    assert not (tmp_path / "opened-bad.html").exists()
    assert "drawn wrong" not in opened.text  # a script's text is not shown text


def test_without_chromium_the_browser_tests_skip_except_in_ci(monkeypatch):
    from . import browser
    monkeypatch.setattr(browser.shutil, "which", lambda name: None)
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="chromium is missing: apt-get update"):
        browser.chromium()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="chromium is missing in CI"):
        browser.chromium()
