"""``quadcosim compare`` and ``run`` with the scenarios beyond the paper:
every preset runs in them, their figures (the wind, the actual rotor speeds),
the report's section on them and their plant's linearisation; the paper's
claim stays the paper's (decided on its scenarios only); bad scenario input."""
from __future__ import annotations

import json

import pytest

from cosim.commands import cli
from cosim.experiment.claim import claim
from cosim.results import run_description
from tests.commands.test_compare import compare_short


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    return compare_short(tmp_path_factory.mktemp("cmp"), ["ideal", "realistic"])


def test_every_preset_runs_in_the_new_scenario_with_its_figures(compared):
    status, out = compared
    assert status == 0
    names = {p.name for p in out.iterdir()}
    for p in ("fuzzy", "pd", "fixed_mid"):
        assert f"{p}-realistic.parquet" in names
    for f in ("trajectory_3d_realistic.png", "error_x_realistic.png", "rotors_realistic.png",
              "ablation_error_x_realistic.png", "wind.png"):
        assert f in names, f
    assert "disturbances.png" not in names  # no disturbed scenario here
    units = run_description(out / "fuzzy-realistic.parquet")["units"]
    for column, unit in (("wind_x", "m/s"), ("Omega1_actual", "rad/s"), ("p", "rad/s"),
                         ("x_meas", "m")):
        assert units[column] == unit, column


def test_summary_and_report_describe_the_new_scenario(compared):
    _, out = compared
    s = json.loads((out / "summary.json").read_text())
    assert set(s["results"]) == {"ideal", "realistic"}
    assert set(s["claim"]["scenarios"]) == {"ideal"}  # the paper's claim, on its scenarios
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


def test_the_claim_is_decided_on_the_paper_scenarios_alone():
    """A new scenario where fuzzy does worse than pd leaves the paper's claim
    as the paper's scenarios decide it (the comparison summary passes it only those)."""
    from cosim.experiment.comparison import PAPER
    rm = {"ideal": {"fuzzy": {"x": 0.1, "y": 0.1, "z": 0.1}, "pd": {"x": 1.0, "y": 1.0, "z": 0.1}},
          "realistic": {"fuzzy": {"x": 2.0, "y": 2.0, "z": 0.1},
                        "pd": {"x": 1.0, "y": 1.0, "z": 0.1}}}
    assert claim(rm)["holds"] is False  # claim() itself checks whatever it is given
    assert claim({s: r for s, r in rm.items() if s in PAPER})["holds"] is True


def test_run_a_new_scenario_and_bad_scenarios(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[simulation]\nstop_time = 0.5\n")
    out = tmp_path / "run"
    assert cli.main(["run", "--preset", "pd", "--scenario", "wind", "--config", str(cfg),
                     "--out", str(out)]) == 0
    assert "pd/wind: RMSE" in capsys.readouterr().out
    assert (out / "trajectory_3d_wind.png").is_file()
    assert cli.main(["run", "--preset", "pd", "--scenario", "gusty", "--config", str(cfg),
                     "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("quadcosim run: error: argument '--scenario': unknown scenario "
                   "(known: ideal, disturbed, payload, mismatch, wind, realistic) (got 'gusty')")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenarios.realistic]\nplant = {newton_euler = 2.0}\n")
    assert cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", str(bad),
                     "--out", str(tmp_path / "no")]) == 2
    assert "'scenarios.realistic.plant.newton_euler': must be 0" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
