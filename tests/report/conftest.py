"""Real output folders, made by the project's commands on short configurations
(as tests/commands and tests/ensemble make theirs), shared by the report's
tests; and the same run in the other file format."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cosim.commands import cli
from cosim.recorder import SimulationResult
from cosim.results import read_run, write_csv, write_parquet

ENSEMBLE = """[ensemble]
runs = 8
sampling = "sobol"
seed = 3
presets = ["fuzzy", "pd"]
scenarios = ["disturbed"]
[ensemble.vary]
"plant.m" = {uniform = [1.35, 1.8]}
"trajectory.spiral.radius" = {uniform = [0.5, 2.0]}
[simulation]
stop_time = 1.0
"""
TUNE = """[simulation]
stop_time = 1.0
[tune]
structures = ["pd", "fuzzy"]
budget = 2
[tune.train]
runs = 2
[tune.train.vary]
"simulation.seed" = {integers = [0, 9]}
[tune.test]
runs = 2
[tune.test.vary]
"simulation.seed" = {integers = [10, 19]}
"""


#: pd diverges in the disturbed scenario at about 3.5 s (tests/commands/test_cli.py)
STRONG = "[disturbance]\namplitude = [1.5, 0.02, 0.02, 0.0005]\n"


def _made(tmp: Path, argv: list[str], config: str, status: int = 0) -> Path:
    cfg = tmp / "config.toml"
    cfg.write_text(config)
    out = tmp / "out"
    assert cli.main([*argv, "--config", str(cfg), "--out", str(out), "--no-plots"]) == status
    return out


@pytest.fixture(scope="session")
def run_folder(tmp_path_factory) -> Path:
    """``quadcosim run`` of fuzzy in realistic (a rotor lag: the plant's own
    rotor speeds recorded) over 2 s."""
    return _made(tmp_path_factory.mktemp("run"), ["run", "--preset", "fuzzy", "--scenario",
                                                  "realistic"], "[simulation]\nstop_time = 2\n")


@pytest.fixture(scope="session")
def diverged_folder(tmp_path_factory) -> Path:
    """``quadcosim run`` of pd under a strong disturbance: it diverges (exit 1)."""
    return _made(tmp_path_factory.mktemp("diverged"), ["run", "--preset", "pd", "--scenario",
                                                       "disturbed"],
                 "[simulation]\nstop_time = 5\n" + STRONG, status=1)


@pytest.fixture(scope="session")
def run_other_format(run_folder, tmp_path_factory) -> Path:
    """The run folder with its run file in the other format (Parquet for CSV,
    CSV for Parquet), read back bit for bit."""
    out = tmp_path_factory.mktemp("other") / "out"
    shutil.copytree(run_folder, out)
    for path in [*out.glob("*.csv"), *out.glob("*.parquet")]:
        data = read_run(path)
        result = SimulationResult(list(data), np.column_stack(list(data.values())))
        if path.suffix == ".csv":
            write_parquet(path.with_suffix(".parquet"), result)
        else:
            write_csv(path.with_suffix(".csv"), result)
        path.unlink()
    return out


@pytest.fixture(scope="session")
def compare_folder(tmp_path_factory) -> Path:
    """``quadcosim compare`` over 5 s: three presets in ideal and disturbed
    (a strong disturbance: pd diverges there), the payload robustness
    scenario (picked up at 1 s, dropped at 3 s), four disturbance seeds."""
    config = ("[simulation]\nstop_time = 5.0\n[compare]\npresets = ['fuzzy', 'pd', 'fixed_mid']\n"
              "scenarios = ['ideal', 'disturbed']\nrobustness = ['payload']\nsettle_time = 0.5\n"
              "[payload]\ntimes = [1.0, 3.0]\nmasses = [0.3, 0.0]\n" + STRONG)
    return _made(tmp_path_factory.mktemp("compare"), ["compare", "--jobs", "2", "--seeds", "4",
                                                      "--no-linearize"], config, status=1)


@pytest.fixture(scope="session")
def ensemble_folder(tmp_path_factory) -> Path:
    """``quadcosim ensemble``: Sobol sampling of two keys, fuzzy and pd."""
    return _made(tmp_path_factory.mktemp("ensemble"), ["ensemble", "--workers", "1"], ENSEMBLE)


@pytest.fixture(scope="session")
def tune_folder(tmp_path_factory) -> Path:
    """``quadcosim tune``: pd and fuzzy, two trials each on two runs."""
    return _made(tmp_path_factory.mktemp("tune"), ["tune", "--workers", "1"], TUNE)
