"""The paper's claim (cosim.experiment.claim): per scenario of a comparison,
per sample of an ensemble, one rule."""
import math

import pytest

from cosim.experiment.claim import claim, claim_holds, claim_verdict, improvement, meets_claim
from cosim.experiment.comparison import PAPER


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


def test_paper_improvements_match_its_text():
    # "50.66 % ... 46.3 % ... 9.49 %" (Section 4.1)
    p = PAPER["ideal"]
    assert improvement(p["pd"]["x"], p["fuzzy"]["x"]) == pytest.approx(50.66, abs=0.01)
    assert improvement(p["pd"]["y"], p["fuzzy"]["y"]) == pytest.approx(46.3, abs=0.05)
    assert improvement(p["pd"]["z"], p["fuzzy"]["z"]) == pytest.approx(9.49, abs=0.01)


@pytest.mark.parametrize("x, y, z, held", [
    (40.0, 40.0, -10.0, True), (40.0 - 1e-10, 40.0, -10.0 - 1e-10, True),  # to within 1e-9
    (39.99, 50.0, 0.0, False), (50.0, 39.99, 0.0, False), (50.0, 50.0, -10.01, False),
    (math.nan, 50.0, 0.0, False), (50.0, 50.0, math.nan, False),
])
def test_a_comparison_and_an_ensemble_decide_the_claim_alike(x, y, z, held):
    """compare's claim of one scenario and an ensemble's of one sample of
    complete runs are the same rule: 0.6 of pd's RMSE is 40 % better in both."""
    assert meets_claim(x, y, z) is held
    assert claim_holds(True, True, {"rmse_x": x, "rmse_y": y, "rmse_z": z}) is held
    pd = {"x": 1.0, "y": 1.0, "z": 1.0}
    fuzzy = {"x": 1.0 - x / 100, "y": 1.0 - y / 100, "z": 1.0 - z / 100}
    c = claim({"ideal": {"fuzzy": fuzzy, "pd": pd}})
    assert c["holds"] is c["scenarios"]["ideal"]["holds"] is held
    assert claim_verdict(c) == ("HOLDS" if c["holds"] else "DOES NOT HOLD")


def test_sixty_percent_of_pds_rmse_is_forty_percent_better():
    for base in (0.7147, 0.6936, 1.3, 2.9):  # where 100 (b - 0.6 b) / b rounds below 40
        assert claim({"s": {"pd": {"x": base, "y": base, "z": 1.0},
                            "fuzzy": {"x": 0.6 * base, "y": 0.6 * base, "z": 1.1}}})["holds"]


def test_the_package_names_its_entry_points():
    import cosim.experiment as experiment
    from cosim.experiment.runner import run_experiment
    assert experiment.run_experiment is run_experiment and experiment.PAPER is PAPER
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        experiment.nothing  # noqa: B018
