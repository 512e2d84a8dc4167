"""examples/train_policy.py for a few hundred steps (only with the ``rl``
extra installed: CI does not install it, so there the test skips, saying
why), and the TanhAction map it trains through."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from controllers.policy import MLPPolicy
from cosim.gym import TrackEnv
from cosim.gym.wrappers import TanhAction

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "train_policy.py"


def test_the_example_trains_exports_and_compares(tmp_path):
    pytest.importorskip("stable_baselines3",
                        reason="stable-baselines3 is not installed (the optional extra rl)")
    spec = importlib.util.spec_from_file_location("train_policy", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = example.main(["--steps", "512", "--n-steps", "64", "--envs", "2", "--stop-time", "0.5",
                        "--demonstrations", "2", "--clone-iterations", "200",
                        "--out", str(tmp_path / "p.npz")])
    assert (tmp_path / "p.npz").is_file() and (tmp_path / "p.clone.npz").is_file()
    assert all(math.isfinite(v) for v in out["learned"] + out["fuzzy"])
    assert max(out["learned"]) < 1.0  # the clone of fuzzy flies (fuzzy: a few cm)


def test_tanh_action_is_the_policy_blocks_output_map(short_cfg, fmu_path):
    env = TanhAction(TrackEnv(short_cfg, preset="pd", fmu_path=fmu_path))
    box = env.unwrapped.action_space
    assert env.action_space.low.tolist() == [-10.0] * 3
    rng = np.random.default_rng(0)
    zeros = {"W0": np.zeros((1, 21)), "b0": [0.0], "W1": np.zeros((1, 1)), "b1": [0.0],
             "W2": np.zeros((3, 1)), "low": box.low, "high": box.high}
    for u in [*rng.normal(0, 2, (20, 3)), np.full(3, 10.0), np.full(3, -10.0)]:
        block = MLPPolicy({**zeros, "b2": u})  # the output layer's pre-activation is u
        a = env.action(u)
        assert box.contains(a)
        np.testing.assert_allclose(a, block.act(np.zeros(21)), rtol=1e-15, atol=1e-15)
    env.reset(seed=0)
    assert env.step(np.zeros(3))[0].shape == (21,)
    env.close()
    with pytest.raises(ValueError, match="bound must be finite and > 0, got 0"):
        TanhAction(env.unwrapped, bound=0)
