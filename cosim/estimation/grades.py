"""Sensor grades: named sets of the position fix's and the yaw sensor's
``[sensors]`` keys (``sensors.grade``), and an ensemble's statistics per grade.

A grade sets every key of :data:`GRADE_KEYS` (the IMU and the barometer stay
as ``[sensors]`` gives them: a consumer MEMS IMU in every grade);
``grade = ""`` takes those keys as given. docs/estimation.md gives each
grade's sources.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["GRADES", "GRADE_KEYS", "sensor_table", "grade_statistics"]

#: the keys a grade sets
GRADE_KEYS = ("position_rate", "position_std", "position_latency", "position_dropout",
              "yaw_rate", "yaw_std")
#: grade -> its values of :data:`GRADE_KEYS` (Hz, m, s, probability, Hz, rad)
GRADES: dict[str, dict[str, float]] = {
    # the defaults: an RTK GNSS fix (u-blox ZED-F9P class) and a magnetometer heading
    "rtk_gps": {"position_rate": 20.0, "position_std": 0.01, "position_latency": 0.05,
                "position_dropout": 0.02, "yaw_rate": 50.0, "yaw_std": 0.02},
    # an optical motion-capture system: position and heading of the rigid body
    "motion_capture": {"position_rate": 100.0, "position_std": 0.001,
                       "position_latency": 0.005, "position_dropout": 0.0, "yaw_rate": 100.0,
                       "yaw_std": 0.005},
    # a degraded GNSS fix (no RTK, a partial sky view) and a magnetometer heading
    "degraded_gps": {"position_rate": 5.0, "position_std": 0.5, "position_latency": 0.2,
                     "position_dropout": 0.1, "yaw_rate": 50.0, "yaw_std": 0.02},
}


def sensor_table(sensors: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[sensors]`` table the sensors and the EKF are built from: with
    a ``grade``, its values of :data:`GRADE_KEYS` in place of the given ones
    (the grade's name is checked on load, ``cosim.estimation.spec``)."""
    return {**sensors, **GRADES.get(sensors["grade"], {})}


def grade_statistics(table: Mapping[str, Any], varied: list[str],
                     **options: Any) -> dict[str, dict[str, Any]]:
    """The statistics of each grade's runs of an ensemble that varies
    ``sensors.grade`` (:func:`cosim.ensemble.statistics.ensemble_statistics`
    on the rows of one grade at a time; ``varied`` the ensemble's varied keys,
    ``options`` its keyword arguments), in the order the grades first appear."""
    from ..ensemble.statistics import ensemble_statistics
    if "sensors.grade" not in table:
        raise ValueError("the ensemble table has no column 'sensors.grade' (the ensemble "
                         "does not vary the grade)")
    grades = np.asarray(table["sensors.grade"]).astype(str)
    others = [k for k in varied if k != "sensors.grade"]
    order = list(dict.fromkeys(grades.tolist()))
    return {g: ensemble_statistics({k: np.asarray(v)[grades == g] for k, v in table.items()},
                                   others, **options) for g in order}
