"""The structures' parameters: bounds, order, and the published values reproduce the paper's."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from controllers.attitude_smc import AttitudeSMC
from controllers.fuzzy import (TABLE_KD, TABLE_KP, default_rule_bases, evaluate_exact,
                               load_rule_bases)
from cosim.checks import ConfigError
from cosim.tuning.structures import (CENTRE_BOUNDS, GAIN_BOUNDS, STRUCTURES, ordered_centres,
                                     structure, triangles)

fraction = st.floats(*CENTRE_BOUNDS)


@given(fraction, fraction, fraction, st.floats(-5, 5), st.floats(0.1, 10))
def test_ordered_centres_are_strictly_increasing_within_the_range(m, a, b, lo, width):
    c = ordered_centres(lo, lo + width, m, a, b)
    assert c[0] == lo and c[-1] == lo + width
    assert all(x < y for x, y in zip(c, c[1:]))


def test_even_fractions_give_the_papers_evenly_spaced_centres():
    assert ordered_centres(-1.0, 1.0, 0.5, 0.5, 0.5) == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert triangles([0.0, 1.0, 2.0], "ABC") == {"A": [0.0, 0.0, 1.0], "B": [0.0, 1.0, 2.0],
                                                 "C": [1.0, 2.0, 2.0]}


def _rule_bases(s, values):
    return load_rule_bases(s.tables(values)["presets"][s.preset]["fuzzy"])


def test_the_published_fuzzy_values_are_tables_1_and_2():
    """Trial 0 of a fuzzy study is the paper's system: the same outputs as the
    built-in rule bases, over a grid of inputs (the exact evaluator)."""
    s = structure("fuzzy", rules=True)
    tuned, paper = _rule_bases(s, s.start()), default_rule_bases()
    e, de = np.meshgrid(np.linspace(-1.2, 1.2, 41), np.linspace(-12, 12, 41))
    for k in ("kp", "kd"):
        assert tuned[k].rules == paper[k].rules
        np.testing.assert_allclose(evaluate_exact(tuned[k], e.ravel(), de.ravel()),
                                   evaluate_exact(paper[k], e.ravel(), de.ravel()), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_every_fuzzy_point_in_the_bounds_is_a_valid_rule_base(data):
    s = structure("fuzzy")
    values = {p.name: data.draw(st.floats(p.low, p.high)) for p in s.parameters}
    rbs = _rule_bases(s, values)
    for k in ("kp", "kd"):
        lo, hi = rbs[k].output_range
        assert GAIN_BOUNDS[0] <= lo < hi <= GAIN_BOUNDS[1]
        centres = [mf[1][1] for mf in rbs[k].output_mfs]
        assert all(x < y for x, y in zip(centres, centres[1:]))
        out = evaluate_exact(rbs[k], np.array([0.3, -2.0]), np.array([1.0, 20.0]))
        assert np.all((lo <= out) & (out <= hi))
    assert rbs["kp"].error_mfs == rbs["kd"].error_mfs  # the inputs are shared


def test_fixed_structures_tune_kp_kd_of_their_preset_from_the_published_gains():
    pd, fixed = structure("pd"), structure("fixed")
    assert (pd.preset, fixed.preset) == ("pd", "fixed_mid")
    assert pd.start() == {"kp": 0.1, "kd": 0.15}
    assert fixed.start() == {"kp": 1.05, "kd": 0.55}
    assert all((p.low, p.high, p.log) == (*GAIN_BOUNDS, True) for p in pd.parameters)
    assert pd.continuous and not structure("fuzzy", rules=True).continuous
    assert pd.tables({"kp": 2, "kd": 3}) == {"presets": {"pd": {"kp": 2.0, "kd": 3.0}}}
    assert not structure("pd", rules=True).rules  # no rule base to tune


def test_include_inner_adds_the_smc_and_hsmc_gains_around_table_3():
    s = structure("fixed", include_inner=True)
    start = s.start()
    assert start["attitude.c_phi"] == AttitudeSMC().c_phi
    for p in s.parameters[2:]:
        assert p.log and p.low == pytest.approx(p.start / 5) and p.high == pytest.approx(p.start * 5)
    own = s.tables(start)["presets"]["fixed_mid"]
    assert set(own) == {"kp", "kd", "attitude", "thrust"}
    assert own["thrust"]["K"] == start["thrust.K"]


def test_rules_are_categorical_and_start_at_the_papers_tables():
    s = structure("fuzzy_adaptive", rules=True)
    fz = s.tables(s.start())["presets"]["fuzzy_adaptive"]["fuzzy"]
    assert fz["kp"]["rules"] == [list(r) for r in TABLE_KP]
    assert fz["kd"]["rules"] == [list(r) for r in TABLE_KD]


def test_an_unknown_structure_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match="'--structure'.*known: " + ", ".join(STRUCTURES)):
        structure("fuzzzy")
