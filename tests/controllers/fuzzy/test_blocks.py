"""The gain blocks (controllers/fuzzy/blocks.py): FuzzyGainScheduler's ports and
clipped inputs, FixedGains, non-finite inputs, parameter checks, read-only parameters."""
from __future__ import annotations

import pytest

from controllers.fuzzy import FixedGains, FuzzyGainScheduler, default_rule_bases, load_rule_bases

RB = default_rule_bases()


# ----------------------------------------------------------------- blocks
def test_scheduler_outputs_clipped_inputs():
    s = FuzzyGainScheduler()
    assert s.inputs == ("ref", "ref_dot", "pos", "vel")
    assert s.outputs == ("kp", "kd", "e", "e_dot")
    kp, kd, e, de = s.step(0.0, 3.0, 0.0, 0.5, 20.0)     # e = 2.5, e' = -20
    assert (e, de) == (1.0, -10.0)
    assert kp == pytest.approx(RB["kp"].evaluate(1.0, -10.0), abs=1e-12)
    kp, kd, e, de = s.step(0.0, 0.2, 1.0, 0.1, 0.5)
    assert (e, de) == pytest.approx((0.1, 0.5))
    assert kd == pytest.approx(RB["kd"].evaluate(0.1, 0.5), abs=5e-4 * 0.5)
    for v in s.step(0.0, 0.2, 1.0, 0.1, 0.5):
        assert type(v) is float


def test_fixed_gains():
    g = FixedGains(0.1, 0.15)
    assert g.step(0.0, 3.0, 1.0, 0.5, 20.0) == (0.1, 0.15, 2.5, -19.0)
    assert g.outputs == FuzzyGainScheduler.outputs
    with pytest.raises(ValueError, match="kp"):
        FixedGains(-0.1, 0.15)
    with pytest.raises(ValueError, match="kd.*nan"):
        FixedGains(0.1, float("nan"))


@pytest.mark.parametrize("port,index", [("ref", 0), ("ref_dot", 1), ("pos", 2), ("vel", 3)])
def test_non_finite_inputs_name_the_port(port, index):
    args = [0.1, 0.2, 0.3, 0.4]
    args[index] = float("nan") if index % 2 else float("inf")
    for block in (FuzzyGainScheduler(), FixedGains(1.0, 1.0)):
        with pytest.raises(ValueError, match=port):
            block.step(0.0, *args)


def test_scheduler_parameter_errors():
    with pytest.raises(ValueError, match="dt"):
        FuzzyGainScheduler(dt=-1.0)
    with pytest.raises(ValueError, match="n_e"):
        FuzzyGainScheduler(grid=(1, 10))
    other = load_rule_bases({"kd": {"error_range": [-2.0, 2.0]}})
    with pytest.raises(ValueError, match="share input ranges"):
        FuzzyGainScheduler(other)
    with pytest.raises(ValueError, match="finite"):
        RB["kp"].evaluate(float("nan"), 0.0)


@pytest.mark.parametrize("name", ["rule_bases", "evaluator", "dt"])
def test_scheduler_parameters_are_read_only(name):
    """step() uses the tables built at construction: reassigning raises."""
    s = FuzzyGainScheduler(dt=0.001)
    with pytest.raises(AttributeError, match=f"FuzzyGainScheduler.{name} is read-only"):
        setattr(s, name, None)
    assert s.dt == 0.001 and set(s.rule_bases) == {"kp", "kd"}
