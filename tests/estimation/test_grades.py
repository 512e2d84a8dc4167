"""The sensor grades: a grade sets the position fix's and the yaw sensor's
keys for the sensors and the EKF alike; the grade sweep of
configs/ensemble_sensors.toml runs (a small version: 2 seeds, 0.5 s) and its
statistics per grade are those of each grade's rows."""
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.checks import ConfigError
from cosim.config import config_from_dict
from cosim.estimation.grades import GRADE_KEYS, GRADES, grade_statistics, sensor_table
from cosim.scenario import estimator_block, sensor_blocks
from tests.fmu_helpers import fmu_path

SPEC = Path(__file__).resolve().parents[2] / "configs" / "ensemble_sensors.toml"


def test_a_grade_sets_its_keys_for_the_sensors_and_the_filter():
    cfg = default_config()
    assert sensor_table(cfg["sensors"]) == cfg["sensors"]  # "": the keys as given
    assert {k: cfg["sensors"][k] for k in GRADE_KEYS} == GRADES["rtk_gps"]  # the defaults
    mocap = cfg.replace(sensors__grade="motion_capture", sensors__position_std=0.3)
    pos = sensor_blocks(mocap)["position"]
    assert pos.latency == 0.005 and pos.delay_steps == 5
    assert pos.constants[1] == 1 / 100.0  # the fix's period
    ekf = estimator_block(mocap, "estimated")
    assert ekf.delay_steps == 5 and ekf.r == (0.001 ** 2, 0.1 ** 2, 0.005 ** 2)


def test_an_unknown_grade_is_refused_naming_it():
    with pytest.raises(ConfigError, match=r"sensors\.grade.*known: rtk_gps.*got 'gps'"):
        config_from_dict({"sensors": {"grade": "gps"}})


@pytest.fixture(scope="module")
def sweep():
    """The example's grid at 2 seeds and 0.5 s: (its table, its varied keys)."""
    from cosim.ensemble.runner import run_ensemble
    from cosim.ensemble.spec import spec_from_dict
    data = tomllib.loads(SPEC.read_text())
    data["ensemble"].update(runs=6)
    data["ensemble"]["vary"]["simulation.seed"] = {"integers": [0, 1]}
    data["simulation"] = {"stop_time": 0.5}
    result = run_ensemble(spec_from_dict(data, SPEC), workers=1, fmu_path=fmu_path(),
                          threads=True)
    table = {k: np.asarray(v) for k, v in result.table.to_pydict().items()}
    return table, list(data["ensemble"]["vary"])


def test_each_run_of_the_sweep_is_its_grade_and_seed(sweep):
    table, _ = sweep
    grade, seed = np.asarray(table["sensors.grade"]), np.asarray(table["simulation.seed"])
    assert sorted(zip(grade.tolist(), seed.tolist())) == sorted(
        [(g, s) for g in GRADES for s in (0, 1)] * 2)
    row = np.flatnonzero((grade == "degraded_gps") & (seed == 1)
                         & (np.asarray(table["preset"]) == "fuzzy"))[0]
    cfg = default_config().replace(simulation__stop_time=0.5, simulation__seed=1,
                                   sensors__grade="degraded_gps")
    rmse = simulate(cfg, "fuzzy", "estimated", fmu_path=fmu_path(), record="summary").rmse()
    assert table["rmse_x"][row] == pytest.approx(rmse["x"], rel=1e-12)


def test_the_statistics_per_grade_are_those_of_its_rows(sweep):
    table, varied = sweep
    stats = grade_statistics(table, varied, n_resamples=100)
    assert set(stats) == set(GRADES)
    grade, preset = np.asarray(table["sensors.grade"]), np.asarray(table["preset"])
    for g, s in stats.items():
        mine = np.asarray(table["rmse_x"])[(grade == g) & (preset == "fuzzy")]
        assert s["groups"]["estimated"]["fuzzy"]["metrics"]["rmse_x"]["mean"] == pytest.approx(
            mine.mean(), rel=1e-12)
        assert s["paired"]["estimated"]["fuzzy"]["claim_samples"] == 2
    with pytest.raises(ValueError, match="no column 'sensors.grade'"):
        grade_statistics({k: v for k, v in table.items() if k != "sensors.grade"}, varied)
