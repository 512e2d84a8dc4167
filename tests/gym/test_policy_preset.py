"""A learned policy as a preset (``[presets.<name>] policy = "file.npz"``):
its run equals the environment stepped with the same policy (an independent
path: the environment's own observation), both engines bit for bit, its file
checked on load, and compare and ensemble take it, labelled as not from the
paper."""
from __future__ import annotations

import re

import numpy as np
import pytest

from controllers.policy import MLPPolicy, PolicyObservation, load_policy
from cosim import simulate
from cosim.checks import ConfigError
from cosim.config import config_from_dict
from cosim.diagram import Diagram, _policy_diagram
from cosim.ensemble.spec import spec_from_dict
from cosim.experiment.comparison import comparison_summary, run_comparison
from cosim.gym import TrackEnv

SHORT = {"simulation": {"stop_time": 0.3, "seed": 4}}


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def weights(n1: int = 6, n2: int = 5, seed: int = 0) -> dict:
    """A small policy near hover (U1 about 15 N), tilting a little with the errors."""
    rng = np.random.default_rng(seed)
    return {"W0": rng.normal(0, 0.3, (n1, 21)), "b0": rng.normal(0, 0.1, n1),
            "W1": rng.normal(0, 0.3, (n2, n1)), "b1": rng.normal(0, 0.1, n2),
            "W2": rng.normal(0, 0.2, (3, n2)), "b2": [0.0, 0.0, -0.5],
            "low": [-0.4, -0.4, 0.0], "high": [0.4, 0.4, 50.0]}


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("policy") / "p.npz"
    np.savez(path, **weights())
    return path


def policy_cfg(path, **tables):
    return config_from_dict({**SHORT, "presets": {"learned": {"policy": str(path)}}, **tables})


def test_the_runs_equal_the_environment_with_the_policy_in_both_engines(policy_file, fmu_path):
    cfg = policy_cfg(policy_file)
    runs = {e: simulate(cfg, "learned", "realistic", fmu_path=fmu_path, engine=e)
            for e in ("python", "compiled")}
    for c in runs["python"].names:
        np.testing.assert_array_equal(bits(runs["compiled"][c]), bits(runs["python"][c]),
                                      err_msg=c)
    env = TrackEnv(cfg, scenario="realistic", fmu_path=fmu_path, record=True)
    policy = load_policy(policy_file)
    observations = [env.reset(seed=4)[0]]
    truncated = False
    while not truncated:
        obs, _, terminated, truncated, _ = env.step(policy.act(observations[-1]))
        observations.append(obs)
        assert not terminated
    rows = env.rows
    env.close()
    run = runs["python"]
    assert len(rows) == len(run.time) - 1 == 300
    common = [c for c in rows[0] if c in run]
    assert {"x", "phi", "Omega1", "U1_cmd", "phi_ref", "x_meas"} <= set(common)
    for c in common:  # every row but the last, which the environment never records
        np.testing.assert_array_equal(bits([r[c] for r in rows]), bits(run[c][:-1]), err_msg=c)
    observed = np.array(observations[:-1])  # the policy block's inputs, row by row
    for j, c in enumerate(MLPPolicy.inputs):  # the measured states where the scenario has noise
        c = f"{c}_meas" if f"{c}_meas" in run else c
        np.testing.assert_array_equal(bits(observed[:, j]), bits(run[c][:-1]), err_msg=c)
    assert np.ptp(run["phi_ref"]) > 0.01 and np.ptp(run["U1_cmd"]) > 0.1  # the policy acts


@pytest.mark.parametrize("change, message", [
    (lambda p: p.unlink(), "not found"),
    (lambda p: np.savez(p, **{**weights(), "W1": np.zeros((5, 4))}), "W1 has shape (5, 4)"),
    (lambda p: np.savez(p, **{**weights(), "b0": np.full(6, np.nan)}), "b0 is not finite"),
])
def test_a_bad_policy_file_is_refused_naming_the_key_and_the_file(tmp_path, change, message):
    path = tmp_path / "bad.npz"
    np.savez(path, **weights())
    change(path)
    with pytest.raises(ConfigError, match=f"presets.learned.policy.*{path}.*{re.escape(message)}"):
        policy_cfg(path)


@pytest.mark.parametrize("table, message", [
    ({"policy": "p.npz", "kp": 1.0}, "presets.learned.kp.*unknown key.*policy only"),
    ({"policy": 3}, "presets.learned.policy.*must be the path of a policy file"),
    ({"kp": 1.0}, "presets.learned.*unknown preset.*policy = \"file.npz\""),
])
def test_a_policy_table_has_its_file_alone(table, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"presets": {"learned": table}})


def test_its_file_is_relative_to_the_configuration_and_compare_names_it(policy_file, tmp_path):
    toml = tmp_path / "c.toml"
    (tmp_path / "w.npz").write_bytes(policy_file.read_bytes())
    toml.write_text('[presets.learned]\npolicy = "w.npz"\n[compare]\npresets = ["learned"]\n')
    from cosim import load_config
    cfg = load_config(toml)
    assert cfg["compare"]["presets"] == ["learned"]
    assert cfg["presets"]["learned"]["policy"] == str((tmp_path / "w.npz").absolute())
    # rebuilt from its tables elsewhere (an ensemble's worker), it finds the file
    assert config_from_dict(cfg.to_dict())["presets"] == cfg["presets"]
    with pytest.raises(ConfigError, match=r"compare.presets\[0\].*known: fuzzy.*, learned"):
        config_from_dict({"presets": {"learned": {"policy": str(policy_file)}},
                          "compare": {"presets": ["other"]}})


def test_compare_and_ensemble_take_it_labelled_as_not_from_the_paper(policy_file, fmu_path):
    cfg = policy_cfg(policy_file, compare={"presets": ["learned"], "scenarios": ["ideal"]})
    results = run_comparison(cfg, fmu_path, jobs=1, engine="python")
    summary = comparison_summary(cfg, results, fmu_path)
    assert summary["presets"]["learned"].startswith("NOT FROM THE PAPER: a learned policy "
                                                    "(p.npz, an MLP)")
    assert results["ideal"]["learned"].status == "complete"
    spec = spec_from_dict({**SHORT, "presets": {"learned": {"policy": str(policy_file)}},
                           "ensemble": {"presets": ["fuzzy", "learned"], "runs": 2,
                                        "vary": {"plant.m": {"uniform": [1.4, 1.6]}}}})
    assert spec.presets == ["fuzzy", "learned"]
    with pytest.raises(ConfigError, match=r"ensemble.presets\[1\].*unknown preset"):
        spec_from_dict({**SHORT, "ensemble": {"presets": ["fuzzy", "learned"], "runs": 2}})


def test_a_controller_side_fmu_leaves_no_outer_loop_to_replace(policy_file):
    cfg = policy_cfg(policy_file)
    inner = Diagram().add("controller", PolicyObservation())
    with pytest.raises(ConfigError, match=r"presets.learned.*\[blocks.controller\] stands for"):
        _policy_diagram(cfg, "learned", None, inner)
    assert isinstance(load_policy(policy_file), MLPPolicy)


def test_the_command_line_exits_2_naming_the_key_and_the_file(tmp_path, capsys):
    from cosim.commands import cli
    toml = tmp_path / "c.toml"
    toml.write_text('[presets.ppo]\npolicy = "missing.npz"\n')
    assert cli.main(["run", "--preset", "ppo", "--scenario", "ideal", "--config", str(toml),
                     "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "presets.ppo.policy" in err and str(tmp_path / "missing.npz") in err
    assert not (tmp_path / "out").exists()


def test_a_policy_file_is_read_once_while_it_stays_the_same(tmp_path, monkeypatch):
    """A configuration is made per run of an ensemble: the file is read again
    only when its modification time or size changes; each block its own copy."""
    import os

    import controllers.policy
    from cosim.diagram import loaded_policy
    path = tmp_path / "p.npz"
    np.savez(path, **weights(seed=1))
    reads = []
    monkeypatch.setattr(controllers.policy, "load_policy",
                        lambda p: reads.append(p) or load_policy(p))
    a, b = loaded_policy(str(path)), loaded_policy(str(path))
    assert len(reads) == 1 and a is not b and a.state is not b.state
    assert a.constants == b.constants == load_policy(path).constants
    a.state[0] = 1.0
    assert b.state[0] == 0.0 and a.step.args[1] is a.state
    np.savez(path, **weights(seed=2))  # the same size: a new modification time
    os.utime(path, ns=(1, 1))
    c = loaded_policy(str(path))
    assert len(reads) == 2 and c.constants == load_policy(path).constants != a.constants
    with pytest.raises(ValueError, match="not found"):
        loaded_policy(str(tmp_path / "gone.npz"))
