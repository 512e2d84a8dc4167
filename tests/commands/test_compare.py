"""quadcosim compare on a short configuration: outputs, summary schema, report."""
import json

import pytest

from cosim.commands import cli
from cosim.commands.compare import PAPER, claim, claim_verdict, format_table, improvement


def compare_short(tmp, scenarios: list[str]):
    """(exit status, output folder) of ``compare`` over 1 s, presets fuzzy, pd
    and fixed_mid, in ``scenarios``."""
    cfg = tmp / "c.toml"
    cfg.write_text("[simulation]\nstop_time = 1.0\n[compare]\n"
                   f"presets = ['fuzzy', 'pd', 'fixed_mid']\nscenarios = {scenarios!r}\n")
    out = tmp / "out"
    status = cli.main(["compare", "--config", str(cfg), "--out", str(out), "--jobs", "2",
                       "--seeds", "4"])
    return status, out


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    return compare_short(tmp_path_factory.mktemp("cmp"), ["ideal", "disturbed"])


def test_compare_exit_status_and_files(compared):
    status, out = compared
    assert status == 0
    names = {p.name for p in out.iterdir()}
    for s in ("ideal", "disturbed"):
        for p in ("fuzzy", "pd", "fixed_mid"):
            assert f"{p}-{s}.csv" in names
        assert f"trajectory_3d_{s}.png" in names
        for a in "xyz":
            assert f"error_{a}_{s}.png" in names
        assert f"inputs_{s}.png" in names and f"rotors_{s}.png" in names
    assert {"disturbances.png", "fuzzy_gains.png", "summary.json", "report.md"} <= names


def test_summary_schema(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "complete"
    for scen in ("ideal", "disturbed"):
        for p in ("fuzzy", "pd", "fixed_mid"):
            rm = s["results"][scen][p]["rmse"]
            assert set(rm) == {"x", "y", "z"} and all(v > 0 for v in rm.values())
            assert s["results"][scen][p]["csv"] == f"{p}-{scen}.csv"
        assert set(s["improvement_percent"][scen]) == {"x", "y", "z"}
    # the paper's Tables 4 (ideal) and 5 (disturbed), typed in from the paper
    assert s["paper"]["rmse"] == {
        "ideal": {"pd": {"x": 0.7147, "y": 0.6936, "z": 0.0453},
                  "fuzzy": {"x": 0.3527, "y": 0.3724, "z": 0.0410}},
        "disturbed": {"pd": {"x": 0.6722, "y": 0.8239, "z": 0.0460},
                      "fuzzy": {"x": 0.3557, "y": 0.3656, "z": 0.0410}}}
    assert s["paper"]["improvement_percent"]["ideal"]["x"] == pytest.approx(50.65, abs=0.01)
    # ratio_to_paper is ours / the paper's
    r = s["results"]["ideal"]["pd"]["rmse"]["x"]
    assert s["ratio_to_paper"]["ideal"]["pd"]["x"] == pytest.approx(r / 0.7147, rel=1e-12)
    # the improvement is computed from our two runs
    f = s["results"]["disturbed"]["fuzzy"]["rmse"]["y"]
    b = s["results"]["disturbed"]["pd"]["rmse"]["y"]
    assert s["improvement_percent"]["disturbed"]["y"] == pytest.approx(100 * (b - f) / b, rel=1e-12)
    assert s["config"]["compare"]["presets"] == ["fuzzy", "pd", "fixed_mid"]
    assert s["config"]["simulation"]["stop_time"] == 1.0
    assert "holds" in s["claim"]


def test_report_embeds_figures_and_table(compared):
    _, out = compared
    text = (out / "report.md").read_text()
    s = json.loads((out / "summary.json").read_text())
    for scen in ("ideal", "disturbed"):
        for p in ("fuzzy", "pd", "fixed_mid"):
            rm = s["results"][scen][p]["rmse"]
            row = (f"| {scen} | `{p}` | {rm['x']:.4f} | {rm['y']:.4f} | {rm['z']:.4f} |")
            assert row in text, row
    assert (f"| ideal | `fuzzy` | {s['results']['ideal']['fuzzy']['rmse']['x']:.4f} | "
            in text) and "| 0.3527 | 0.3724 | 0.0410 |" in text
    for name in ("trajectory_3d_ideal.png", "disturbances.png", "error_x_disturbed.png"):
        assert f"]({name})" in text
    assert "How close to the paper" in text
    assert "](linearization/linearization.md)" in text


def test_compare_writes_and_links_the_linearization_report(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    assert s["linearization"] == "linearization/linearization.md"
    lin = json.loads((out / "linearization" / "linearization.json").read_text())
    assert set(lin["inner_loops"]) >= {"roll", "pitch", "yaw", "altitude"}


def test_improvement_and_claim_logic():
    assert improvement(1.0, 0.4) == pytest.approx(60.0)
    ok = {"pd": {"x": 1.0, "y": 1.0, "z": 0.1}, "fuzzy": {"x": 0.5, "y": 0.6, "z": 0.109}}
    assert claim({"ideal": ok})["holds"]
    worse_z = {"pd": ok["pd"], "fuzzy": {"x": 0.5, "y": 0.5, "z": 0.111}}
    assert not claim({"ideal": ok, "disturbed": worse_z})["holds"]
    weak_y = {"pd": ok["pd"], "fuzzy": {"x": 0.5, "y": 0.61, "z": 0.1}}
    assert not claim({"ideal": weak_y})["holds"]
    assert not claim({})["holds"]


def test_claim_is_undetermined_when_a_run_did_not_complete():
    """A partial (shorter window) or diverged run's RMSE must not decide the claim."""
    ok = {"pd": {"x": 1.0, "y": 1.0, "z": 0.1}, "fuzzy": {"x": 0.5, "y": 0.5, "z": 0.1}}
    rm = {"ideal": ok, "disturbed": ok}
    done = {"ideal": {"fuzzy": "complete", "pd": "complete"},
            "disturbed": {"fuzzy": "complete", "pd": "complete"}}
    assert claim(rm, done)["holds"] is True
    for bad in ("partial", "diverged"):
        st = {**done, "disturbed": {"fuzzy": "complete", "pd": bad}}
        c = claim(rm, st)
        assert c["holds"] is None
        assert c["scenarios"]["ideal"]["holds"] is True
        assert c["scenarios"]["disturbed"]["holds"] is None
        assert "pd/disturbed" in c["scenarios"]["disturbed"]["reason"]
        assert claim_verdict(c) == "UNDETERMINED (run pd/disturbed did not complete)"
    # a scenario that was decided and fails makes the claim fail, whatever the others
    worse = {"pd": ok["pd"], "fuzzy": {"x": 0.9, "y": 0.5, "z": 0.1}}
    st = {**done, "disturbed": {"fuzzy": "partial", "pd": "complete"}}
    c = claim({"ideal": worse, "disturbed": ok}, st)
    assert c["holds"] is False and claim_verdict(c) == "DOES NOT HOLD"


def _fake_result(err, status="complete", rows=11):
    """A SimulationResult whose tracking error is ``err`` on every axis and row."""
    import numpy as np
    from cosim.recorder import SimulationResult
    names = ["time", "x", "y", "z", "x_ref", "y_ref", "z_ref"]
    data = np.zeros((rows, len(names)))
    data[:, 0] = np.linspace(0.0, 1.0, rows)
    data[:, 4:] = err
    return SimulationResult(names=names, data=data, status=status,
                            error=None if status == "complete" else {"time": 0.5, "message": "x"})


def test_summary_and_table_of_a_partial_run_say_undetermined(tmp_path):
    from cosim import default_config
    from cosim.commands.compare import comparison_summary, write_report
    cfg = default_config().replace(compare__presets=["fuzzy", "pd"])
    results = {"ideal": {"fuzzy": _fake_result(0.1), "pd": _fake_result(1.0)},
               "disturbed": {"fuzzy": _fake_result(0.1), "pd": _fake_result(1.0, "partial", 3)}}
    s = comparison_summary(cfg, results, "Quadcopter.fmu")
    assert s["claim"]["holds"] is None
    assert s["claim"]["scenarios"]["ideal"]["holds"] is True
    assert s["claim"]["reason"] == "run pd/disturbed did not complete"
    assert format_table(s).splitlines()[-1].endswith(
        ": UNDETERMINED (run pd/disturbed did not complete)")
    write_report(tmp_path / "report.md", s)
    assert "**undetermined (run pd/disturbed did not complete)**" in (tmp_path / "report.md").read_text()
    results["disturbed"]["pd"] = _fake_result(1.0)
    assert comparison_summary(cfg, results, "Quadcopter.fmu")["claim"]["holds"] is True


def test_summary_and_report_show_a_diverged_run(tmp_path):
    from cosim import default_config
    from cosim.commands.compare import comparison_summary, write_report
    cfg = default_config().replace(compare__presets=["fuzzy", "pd"], compare__scenarios=["disturbed"])
    pd_run = _fake_result(1.0, "diverged")
    pd_run.error = {"time": 3.8, "message": "diverged at t = 3.8 s: |phi| = 1.6 rad >= pi/2"}
    s = comparison_summary(cfg, {"disturbed": {"fuzzy": _fake_result(0.1), "pd": pd_run}}, "Q.fmu")
    assert s["status"] == "diverged"
    assert s["results"]["disturbed"]["pd"]["status"] == "diverged"
    assert s["results"]["disturbed"]["pd"]["error"]["time"] == 3.8
    assert s["claim"]["holds"] is None
    assert "disturbed  pd" in format_table(s) and "(diverged)" in format_table(s)
    write_report(tmp_path / "report.md", s)
    text = (tmp_path / "report.md").read_text()
    assert "| disturbed | `pd` (diverged) |" in text
    assert "`pd/disturbed` diverged (diverged at t = 3.8 s: |phi| = 1.6 rad >= pi/2)" in text


def test_paper_improvements_match_its_text():
    # "50.66 % ... 46.3 % ... 9.49 %" (Section 4.1)
    p = PAPER["ideal"]
    assert improvement(p["pd"]["x"], p["fuzzy"]["x"]) == pytest.approx(50.66, abs=0.01)
    assert improvement(p["pd"]["y"], p["fuzzy"]["y"]) == pytest.approx(46.3, abs=0.05)
    assert improvement(p["pd"]["z"], p["fuzzy"]["z"]) == pytest.approx(9.49, abs=0.01)


def test_format_table_prints_paper_side_by_side(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    text = format_table(s)
    lines = text.splitlines()
    assert lines[0].split() == ["scenario", "preset", "x", "(m)", "y", "(m)", "z", "(m)",
                                "paper", "x", "paper", "y", "paper", "z"]
    rm = s["results"]["ideal"]["pd"]["rmse"]
    # our computed values next to Table 4's
    assert (f"ideal      pd              {rm['x']:8.4f} {rm['y']:8.4f} {rm['z']:8.4f}  "
            "   0.7147   0.6936   0.0453") in lines
    imp = s["improvement_percent"]["disturbed"]
    assert (f"disturbed  improvement     {imp['x']:7.1f}% {imp['y']:7.1f}% {imp['z']:7.1f}%  "
            "    47.1%    55.6%    10.9%") in lines
    fm = s["results"]["ideal"]["fixed_mid"]["rmse"]
    assert f"ideal      fixed_mid       {fm['x']:8.4f} {fm['y']:8.4f} {fm['z']:8.4f}  " in lines
    assert lines[-1] == ("claim (x and y RMSE lowered by >= 40 % vs pd; z RMSE not worse by "
                         f"more than 10 %): {'HOLDS' if s['claim']['holds'] else 'DOES NOT HOLD'}")


def test_the_seeds_section_pairs_each_seed_and_its_seed_0_is_the_main_run(compared, capsys):
    import numpy as np
    import pyarrow.parquet as pq
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    seeds = s["seeds"]
    assert seeds["seeds"] == 4 and seeds["scenario"] == "disturbed" and seeds["folder"] == "seeds"
    t = pq.read_table(out / "seeds" / "runs.parquet").to_pydict()
    rows = {(p, k): i for i, (p, k) in enumerate(zip(t["preset"], t["sample"]))}
    assert len(rows) == 12 and set(t["status"]) == {"complete"}
    for p in ("fuzzy", "pd", "fixed_mid"):  # seed 0 is the main table's disturbed run
        for a in "xyz":
            main = s["results"]["disturbed"][p]["rmse"][a]
            assert t[f"rmse_{a}"][rows[(p, 0)]] == pytest.approx(main, rel=1e-12)
    for p in ("fuzzy", "fixed_mid"):  # the paired improvement and the claim, by hand
        base = np.array([t["rmse_x"][rows[("pd", k)]] for k in range(4)])
        mine = np.array([t["rmse_x"][rows[(p, k)]] for k in range(4)])
        e = seeds["presets"][p]
        assert e["improvement_pct"]["x"]["mean"] == pytest.approx(
            np.mean(100 * (base - mine) / base), rel=1e-12)
        held = 0
        for k in range(4):
            imp = {a: 100 * (t[f"rmse_{a}"][rows[("pd", k)]] - t[f"rmse_{a}"][rows[(p, k)]])
                   / t[f"rmse_{a}"][rows[("pd", k)]] for a in "xyz"}
            held += imp["x"] >= 40 and imp["y"] >= 40 and imp["z"] >= -10
        assert e["claim_held"] == held and e["claim_samples"] == 4
    text = (out / "report.md").read_text()
    assert "## Robustness: 4 disturbance seeds" in text and "(seeds/report.md)" in text
    assert (out / "seeds" / "report.md").is_file() and (out / "seeds" / "summary.json").is_file()
