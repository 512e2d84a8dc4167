"""The check of an ensemble's sample points: each key's own rule is the
configuration's, and a sample refused late in a large design is named with
the message the configuration gives that sample."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from cosim.checks import ConfigError
from cosim.config import config_from_dict
from cosim.ensemble.samplecheck import CONTROLLER_READ, OWN_RULES
from cosim.ensemble.spec import spec_from_dict
from cosim.schema import PLANT_MAXIMA

BASE = {"simulation": {"stop_time": 1.0}}


@pytest.fixture(scope="module")
def base():
    return config_from_dict(BASE)


def refused_alone(base, key, value) -> bool:
    try:
        base.with_values({key: value})
    except ConfigError:
        return True
    return False


def probes(key: str) -> list:
    if key.endswith(".seed"):
        return [-2, -1, 0, 7, 2**63 - 1]
    upper = PLANT_MAXIMA.get(key.removeprefix("plant."), math.inf) if key.startswith("plant.") \
        else math.inf
    # a huge value the controller blocks read overflows there: their rule, at the corners
    huge = 1e3 if key in CONTROLLER_READ else 1e300
    edge = [upper, math.nextafter(upper, math.inf)] if math.isfinite(upper) else [huge]
    return [-1.0, -0.0, 0.0, 0.5, *edge, math.inf, -math.inf, math.nan]


@pytest.mark.parametrize("key", sorted(OWN_RULES))
def test_each_own_rule_refuses_what_the_configuration_refuses(base, key):
    values = probes(key)
    mine = OWN_RULES[key](np.asarray(values)).tolist()
    assert mine == [refused_alone(base, key, v) for v in values]


def expected(base, index: int, sample: dict) -> str:
    """The message of the sample-by-sample check: the sample's own configuration error."""
    with pytest.raises(ConfigError) as info:
        base.with_values(sample)
    return str(ConfigError(f"ensemble sample {index}", sample, f"is refused: {info.value}"))


def test_a_bad_draw_late_in_a_large_design_is_named_as_the_sample_by_sample_check_names_it(base):
    runs, seed, mean, std = 20_000, 1, 1.5, 0.36
    kinds = ["spiral", "hover"]
    vary = {"plant.m": {"normal": [mean, std]}, "simulation.seed": "per_run",
            "trajectory.kind": {"choice": kinds}}
    u = np.random.default_rng(seed).random((runs, 2))  # the random design: numpy's draws
    m = stats.norm.ppf(u[:, 0], mean, std)
    k = int(np.flatnonzero(m <= 0)[0])
    assert k > 5000  # late in the design: every sample before it is kept
    sample = {"plant.m": float(m[k]), "simulation.seed": k,
              "trajectory.kind": kinds[min(int(u[k, 1] * 2), 1)]}
    with pytest.raises(ConfigError) as info:
        spec_from_dict({"ensemble": {"runs": runs, "seed": seed, "vary": vary}, **BASE})
    assert str(info.value) == expected(base, k, sample)
    assert "plant.m': must be > 0" in str(info.value)


def test_a_combination_of_values_refused_together_late_in_a_grid_is_named(base):
    # each value alone is kept; stop_time 1.03 with step 0.05 is 20.6 steps
    vary = {"simulation.stop_time": {"choice": [1.0, 1.03]},
            "simulation.step": {"choice": [0.01, 0.05]},
            "plant.m": {"uniform": [1.4, 1.6], "levels": 1000}}
    with pytest.raises(ConfigError) as info:
        spec_from_dict({"ensemble": {"sampling": "grid", "vary": vary}, **BASE})
    sample = {"simulation.stop_time": 1.03, "simulation.step": 0.05, "plant.m": 1.4}
    assert str(info.value) == expected(base, 3000, sample)
    assert "whole number of steps" in str(info.value)


def test_values_the_controllers_refuse_together_are_found_at_the_corners(base):
    # each value alone is kept; a mass over a mass ratio past the float range is not
    runs, seed, lo, hi, ratios = 40, 10, 1.0, 1e160, [1.0, 1e-160]
    vary = {"controller.model.m": {"uniform": [lo, hi]},
            "mismatch.mass_ratio": {"choice": ratios}}
    u = np.random.default_rng(seed).random((runs, 2))
    samples = [{"controller.model.m": float(m), "mismatch.mass_ratio": ratios[int(c * 2)]}
               for m, c in zip(lo + u[:, 0] * (hi - lo), u[:, 1])]
    k = next(i for i, p in enumerate(samples) if refused_together(base, p))  # sample by sample
    assert k > 0
    with pytest.raises(ConfigError) as info:
        spec_from_dict({"ensemble": {"runs": runs, "seed": seed, "vary": vary}, **BASE})
    assert str(info.value) == expected(base, k, samples[k])
    assert "gives no physical model copy" in str(info.value)


def refused_together(base, sample) -> bool:
    try:
        base.with_values(sample)
    except ConfigError:
        return True
    return False


def test_a_continuous_draw_of_a_coupled_key_is_checked_sample_by_sample(base):
    # plant.h_internal is read with simulation.step (the RK4 substeps): every
    # sample is its own combination, each built as before
    runs, seed, mean, std = 40, 2, 1e-3, 1e-3
    u = np.random.default_rng(seed).random((runs, 1))
    h = stats.norm.ppf(u[:, 0], mean, std)
    k = int(np.flatnonzero(h <= 0)[0])
    with pytest.raises(ConfigError) as info:
        spec_from_dict({"ensemble": {"runs": runs, "seed": seed,
                                     "vary": {"plant.h_internal": {"normal": [mean, std]}}},
                        **BASE})
    assert str(info.value) == expected(base, k, {"plant.h_internal": float(h[k])})


def test_a_design_every_check_keeps_is_accepted_with_its_samples_in_order():
    vary = {"simulation.seed": "per_run", "plant.m": {"uniform": [1.4, 1.6], "levels": 3},
            "trajectory.hover.position": {"choice": [[0.0, 0.0, 1.0], [1.0, 1.0, 2.0]]}}
    s = spec_from_dict({"ensemble": {"sampling": "grid", "vary": vary}, **BASE})
    assert [p["simulation.seed"] for p in s.samples] == list(range(6))
    assert [p["plant.m"] for p in s.samples] == [1.4, 1.4, 1.5, 1.5, 1.6, 1.6]
    assert s.samples[1]["trajectory.hover.position"] == [1.0, 1.0, 2.0]
    assert list(s.samples[0]) == list(vary)


def test_a_drawn_choice_of_lists_gives_each_sample_its_own_copy():
    points = [[0.0, 0.0, 1.0], [1.0, 1.0, 2.0]]
    s = spec_from_dict({"ensemble": {"runs": 20, "vary": {
        "trajectory.hover.position": {"choice": points}}}, **BASE})
    values = [p["trajectory.hover.position"] for p in s.samples]
    assert {tuple(v) for v in values} == {tuple(p) for p in points}
    values[0].append(9.0)  # a sample's value is its own, not the spec's or another's
    assert all(len(v) == 3 for v in values[1:]) and s.vary["trajectory.hover.position"].params[0] \
        == points[0] == [0.0, 0.0, 1.0]
