"""quadcosim compare on a short configuration (the paper's scenarios and the
`realistic` one beyond them): outputs, summary schema, report, linearisation."""
import json

import pytest

from cosim.commands import cli
from cosim.experiment.report import format_table
from cosim.results import run_description


def compare_short(tmp, scenarios: list[str]):
    """(exit status, output folder) of ``compare`` over 1 s, presets fuzzy, pd
    and fixed_mid, in ``scenarios``."""
    cfg = tmp / "c.toml"
    cfg.write_text("[simulation]\nstop_time = 1.0\n[compare]\nsettle_time = 0.5\n"
                   f"presets = ['fuzzy', 'pd', 'fixed_mid']\nscenarios = {scenarios!r}\n")
    out = tmp / "out"
    status = cli.main(["compare", "--config", str(cfg), "--out", str(out), "--jobs", "2",
                       "--seeds", "4"])
    return status, out


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """One compare for this module: the paper's scenarios and one beyond them."""
    return compare_short(tmp_path_factory.mktemp("cmp"), ["ideal", "disturbed", "realistic"])


def test_compare_exit_status_and_files(compared):
    status, out = compared
    assert status == 0
    names = {p.name for p in out.iterdir()}
    for s in ("ideal", "disturbed"):
        for p in ("fuzzy", "pd", "fixed_mid"):
            assert f"{p}-{s}.parquet" in names
        assert f"trajectory_3d_{s}.png" in names
        for a in "xyz":
            assert f"error_{a}_{s}.png" in names
        assert f"inputs_{s}.png" in names and f"rotors_{s}.png" in names
    assert {"disturbances.png", "fuzzy_gains.png", "summary.json", "report.md",
            "report.html"} <= names
    page = (out / "report.html").read_text(encoding="utf-8")
    assert all(f"{p}" in page for p in ("fuzzy", "pd", "fixed_mid"))


def test_summary_schema(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "complete"
    for scen in ("ideal", "disturbed"):
        for p in ("fuzzy", "pd", "fixed_mid"):
            rm = s["results"][scen][p]["rmse"]
            assert set(rm) == {"x", "y", "z"} and all(v > 0 for v in rm.values())
            assert s["results"][scen][p]["file"] == f"{p}-{scen}.parquet"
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


# ------------------------------------------- a scenario beyond the paper's

def test_every_preset_runs_in_the_new_scenario_with_its_figures(compared):
    status, out = compared
    assert status == 0
    names = {p.name for p in out.iterdir()}
    for p in ("fuzzy", "pd", "fixed_mid"):
        assert f"{p}-realistic.parquet" in names
    for f in ("trajectory_3d_realistic.png", "error_x_realistic.png", "rotors_realistic.png",
              "ablation_error_x_realistic.png", "wind.png"):
        assert f in names, f
    units = run_description(out / "fuzzy-realistic.parquet")["units"]
    for column, unit in (("wind_x", "m/s"), ("Omega1_actual", "rad/s"), ("p", "rad/s"),
                         ("x_meas", "m")):
        assert units[column] == unit, column


def test_summary_and_report_describe_the_new_scenario(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    assert set(s["results"]) == {"ideal", "disturbed", "realistic"}
    # the paper's claim, on its scenarios
    assert set(s["claim"]["scenarios"]) == {"ideal", "disturbed"}
    assert "realistic" in s["improvement_percent"]
    assert s["config"]["scenarios"]["realistic"]["plant"]["tau_motor"] == 0.02
    assert s["figures"]["wind"] == "wind.png"
    report = (out / "report.md").read_text()
    assert "## Beyond the paper's plant" in report
    assert "- `realistic`: rotor lag, Newton-Euler rigid body" in report
    assert "tau_motor = 0.02, newton_euler = 1" in report
    assert "![wind](wind.png)" in report
    link = s["linearization_scenarios"]["realistic"]
    assert link == "linearization_realistic/linearization.md" and (out / link).is_file()
    assert f"[{link}]({link})" in report
    lin = json.loads((out / "linearization_realistic" / "linearization.json").read_text())
    assert lin["scenario"] == "realistic" and len(lin["plant"]["states"]) == 16
    assert "bode_roll.png" in lin["figures"]  # drawn in compare's child, beside the seeds
    for f in lin["figures"]:
        assert (out / "linearization_realistic" / f).stat().st_size > 1000, f
