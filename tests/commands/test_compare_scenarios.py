"""``quadcosim compare`` and ``run`` with the scenarios beyond the paper: the
paper's claim stays the paper's (decided on its scenarios only); bad scenario
input. (compare's runs, figures, report and linearisation of a new scenario
are checked on tests/commands/test_compare.py's one compare, which has one.)"""
from __future__ import annotations

from cosim.commands import cli
from cosim.experiment.claim import claim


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
                   "(known: ideal, disturbed, payload, mismatch, wind, realistic, estimated) "
                   "(got 'gusty')")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenarios.realistic]\nplant = {newton_euler = 2.0}\n")
    assert cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", str(bad),
                     "--out", str(tmp_path / "no")]) == 2
    assert "'scenarios.realistic.plant.newton_euler': must be 0" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
