"""MLPPolicy: its law against NumPy's evaluation of the same weights, the
compiled law against CPython's bit for bit, the weights' checks, the file."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.block import NonFiniteInput
from controllers.policy import LOOKAHEAD, MLPPolicy, PolicyObservation, load_policy


def weights(n1=5, n2=4, seed=0):
    rng = np.random.default_rng(seed)
    return {"W0": rng.normal(0, 0.5, (n1, 21)), "b0": rng.normal(0, 0.1, n1),
            "W1": rng.normal(0, 0.5, (n2, n1)), "b1": rng.normal(0, 0.1, n2),
            "W2": rng.normal(0, 0.5, (3, n2)), "b2": rng.normal(0, 0.1, 3),
            "low": np.array([-0.5, -0.5, 0.0]), "high": np.array([0.5, 0.5, 50.0])}


def numpy_mlp(w, x):
    h1 = np.tanh(w["W0"] @ x + w["b0"])
    h2 = np.tanh(w["W1"] @ h1 + w["b1"])
    mid, half = (w["high"] + w["low"]) / 2, (w["high"] - w["low"]) / 2
    return mid + half * np.tanh(w["W2"] @ h2 + w["b2"])


@pytest.fixture(scope="module")
def observations():
    return np.random.default_rng(1).normal(0, 1, (50, 21))


def test_the_law_equals_numpys_evaluation_of_the_weights(tmp_path, observations):
    w = weights()
    np.savez(tmp_path / "p.npz", **w)
    block = load_policy(tmp_path / "p.npz")
    assert block.n_hidden == (5, 4) and len(block.state) == 21 + 5 + 4 + 3
    for x in observations:
        np.testing.assert_allclose(block.act(x), numpy_mlp(w, x), rtol=1e-13, atol=1e-13)
    a = block.act(observations[0] * 100)  # saturated: still inside the box
    assert np.all(a >= w["low"]) and np.all(a <= w["high"])


def test_the_compiled_law_gives_cpythons_numbers(observations):
    from cosim.compiled.laws import jit_law, numba_constants, numba_state
    block = MLPPolicy(weights(3, 2, seed=4))
    law = jit_law(type(block).law)
    c, s = numba_constants(block), numba_state(block)
    for x in observations[:10]:
        got = law(c, s, 0.0, *x)
        assert np.array(got).view(np.uint64).tolist() == \
            np.array(block.step(0.0, *x)).view(np.uint64).tolist()
    np.testing.assert_array_equal(s, block.state)


def test_a_non_finite_input_names_its_port():
    block = MLPPolicy(weights())
    x = [0.0] * 21
    x[13] = math.inf
    with pytest.raises(NonFiniteInput, match="MLPPolicy: input e_y1 must be finite, got inf"):
        block.step(0.0, *x)


def test_the_observation_extrapolates_the_reference_and_refuses_a_non_finite_input():
    """The errors to the reference now and to p + tau v + tau^2 a / 2 ahead
    (on a parabola exact: the reference itself at t + tau)."""
    block = PolicyObservation()
    p, v, a = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.2, -0.1]), np.array([2.0, 0.0, -4.0])
    pos = np.array([0.9, -2.1, 0.4])
    out = np.array(block.step(0.0, *p, *v, *a, *pos))
    for j, tau in enumerate((0.0, *LOOKAHEAD)):
        np.testing.assert_allclose(out[3 * j:3 * j + 3], p + v * tau + a * tau ** 2 / 2 - pos,
                                   rtol=0, atol=1e-15)
    with pytest.raises(NonFiniteInput, match="PolicyObservation: input vy_ref must be finite"):
        block.step(0.0, *p, 0.3, math.nan, -0.1, *a, *pos)


@pytest.mark.parametrize("change, message", [
    ({"W1": np.zeros((4, 6))}, r"W1 has shape \(4, 6\), expected \(4, 5\)"),
    ({"W0": np.zeros((5, 20))}, r"W0 has shape \(5, 20\), expected \(5, 21\)"),
    ({"b2": [0.0, math.nan, 0.0]}, "b2 is not finite"),
    ({"low": [0.0, 0.0, 60.0]}, r"low \[0.0, 0.0, 60.0\] must be below high"),
])
def test_bad_weights_are_refused_by_name(change, message):
    with pytest.raises(ValueError, match=message):
        MLPPolicy({**weights(), **change})


def test_a_bad_policy_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="policy file .*nothing.npz: not found"):
        load_policy(tmp_path / "nothing.npz")
    w = weights()
    del w["b1"]
    np.savez(tmp_path / "short.npz", **w)
    with pytest.raises(ValueError, match="short.npz: policy weights: missing b1"):
        load_policy(tmp_path / "short.npz")
