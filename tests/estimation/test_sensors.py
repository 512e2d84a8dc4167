"""The sensor blocks: the IMU's white noise against its configured density
(the Allan deviation of white noise, N / sqrt(tau)), its bias random walk
against the bias instability, its scale factors and sample hold; the
position fix's rate, latency and dropouts; the barometer and yaw sensor;
every refused parameter and configuration value names itself."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import default_config
from cosim.checks import ConfigError
from cosim.config import config_from_dict
from cosim.estimation.sensors import Barometer, Imu, PositionSensor, YawSensor
from cosim.scenario import sensor_blocks


def allan_deviation(y: np.ndarray, m: int) -> float:
    """The overlapping Allan deviation of the samples ``y`` at m samples."""
    c = np.concatenate([[0.0], np.cumsum(y)])
    avg = (c[m:] - c[:-m]) / m
    return float(np.sqrt(0.5 * np.mean((avg[m:] - avg[:-m]) ** 2)))


def samples(block, n, rate, *truth):
    """n samples of ``block`` at its rate on a constant truth."""
    return np.array([block.step(k / rate, *truth) for k in range(n)])


def test_imu_white_noise_has_the_configured_density():
    rate, n = 200.0, 40000
    imu = Imu(rate=rate, gyro_noise_density=1e-3, accel_noise_density=4e-3,
              gyro_bias_instability=0.0, accel_bias_instability=0.0, gyro_bias_initial=0.0,
              accel_bias_initial=0.0, seed=3, duration=n / rate)
    out = samples(imu, n, rate, 0.0, 0.0, 0.0, 0.0, 0.0, 9.81)
    assert out[:, 6].all()  # a new sample at each of its instants
    for axis, density in ((0, 1e-3), (4, 4e-3)):
        for m in (1, 10, 100):
            tau = m / rate
            assert allan_deviation(out[:, axis], m) == pytest.approx(density / math.sqrt(tau),
                                                                     rel=0.08), (axis, m)


def test_imu_bias_wanders_by_its_instability_in_the_bias_time():
    rate, n, bias_time = 100.0, 200000, 20.0
    imu = Imu(rate=rate, gyro_noise_density=0.0, accel_noise_density=0.0,
              gyro_bias_instability=2e-4, accel_bias_instability=3e-3, gyro_bias_initial=0.0,
              accel_bias_initial=0.0, bias_time=bias_time, seed=5, duration=n / rate)
    out = samples(imu, n, rate, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(out[:, :6], imu.bias[:n])
    lag = int(bias_time * rate)
    for axis, instability in ((0, 2e-4), (1, 2e-4), (3, 3e-3), (5, 3e-3)):
        drift = out[lag::lag, axis] - out[:-lag:lag, axis]
        assert drift.std() == pytest.approx(instability, rel=0.15), axis


def test_imu_scale_factors_initial_bias_and_hold():
    imu = Imu(rate=100.0, gyro_noise_density=0.0, accel_noise_density=0.0,
              gyro_bias_instability=0.0, accel_bias_instability=0.0, gyro_bias_initial=0.01,
              accel_bias_initial=0.1, gyro_scale_factor=0.02, accel_scale_factor=0.03, seed=1)
    truth = (0.5, -0.3, 0.2, 1.0, -2.0, 9.0)
    first = imu.step(0.0, *truth)
    held = imu.step(0.004, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0)  # between two samples: held
    assert held[:6] == first[:6] and (first[6], held[6]) == (1.0, 0.0)
    expected = np.array(imu.scale_factors) * truth + imu.bias[0]
    np.testing.assert_allclose(first[:6], expected, rtol=0, atol=1e-15)
    assert 0 < np.abs(np.array(imu.scale_factors) - 1).max() < 0.15
    imu.reset()
    assert imu.step(0.0, *truth) == first


def test_position_fix_rate_latency_and_dropouts():
    dt, rate, latency = 1e-3, 20.0, 0.05
    pos = PositionSensor(dt, rate=rate, std=0.0, latency=latency, dropout=0.2, seed=2,
                         duration=60.0)
    rows = [pos.step(k * dt, k * dt, -2 * k * dt, 3.0) for k in range(40000)]
    t = np.arange(40000) * dt
    new = np.array([r[3] for r in rows]) == 1.0
    assert not new[: round(latency / dt)].any()  # nothing before the first fix's latency
    fixes = t[new]
    taken = np.array([r[0] for r in rows])[new]  # x = the time it was taken
    np.testing.assert_allclose(fixes - taken, latency, atol=1e-12)
    np.testing.assert_allclose(np.array([r[1] for r in rows])[new], -2 * taken, atol=1e-12)
    sample_times = np.round((taken) * rate)
    assert np.allclose(sample_times / rate, taken, atol=1e-9)  # taken at the rate's instants
    lost = 1 - new.sum() / (len(np.arange(0.0, 40.0 - latency, 1 / rate)))
    assert lost == pytest.approx(0.2, abs=0.04)


def test_position_noise_barometer_and_yaw():
    pos = PositionSensor(1e-3, rate=50.0, std=0.02, latency=0.0, dropout=0.0, seed=4)
    x = np.array([pos.step(k / 50.0, 1.0, 2.0, 3.0)[:3] for k in range(3000)])
    np.testing.assert_allclose(x.std(axis=0), 0.02, rtol=0.08)
    np.testing.assert_allclose(x.mean(axis=0), [1.0, 2.0, 3.0], atol=0.002)
    for block, std in ((Barometer(rate=50.0, std=0.1, seed=1), 0.1),
                       (YawSensor(rate=50.0, std=0.02, seed=1), 0.02)):
        v = np.array([block.step(k / 50.0, 0.7) for k in range(3000)])
        assert v[:, 1].all() and v[:, 0].std() == pytest.approx(std, rel=0.08)
        assert block.step(3000 / 50.0 - 0.001, 0.0) == (v[-1, 0], 0.0)  # held


@pytest.mark.parametrize("make, message", [
    (lambda: Imu(rate=0.0), "rate must be > 0"),
    (lambda: Imu(gyro_noise_density=-1.0), "gyro_noise_density must be >= 0"),
    (lambda: Imu(accel_scale_factor=math.nan), "accel_scale_factor must be >= 0"),
    (lambda: Imu(seed=-1), "seed must be a non-negative integer"),
    (lambda: Imu(duration=0.0), "duration must be > 0"),
    (lambda: PositionSensor(1e-3, latency=0.0015), "latency must be a multiple of the step"),
    (lambda: PositionSensor(1e-3, dropout=1.0), "dropout must be < 1"),
    (lambda: Barometer(std=-0.1), "std must be >= 0"),
])
def test_bad_parameters_are_refused_naming_them(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize("table, key", [
    ({"sensors": {"imu_rate": 0.0}}, "sensors.imu_rate"),
    ({"sensors": {"yaw_std": 0.0}}, "sensors.yaw_std"),
    ({"sensors": {"gyro_noise_density": -1e-3}}, "sensors.gyro_noise_density"),
    ({"sensors": {"position_dropout": 1.0}}, "sensors.position_dropout"),
    ({"sensors": {"seed": -2}}, "sensors.seed"),
    ({"estimator": {"std_angle_0": -0.1}}, "estimator.std_angle_0"),
    ({"estimator": {"std_yaw_0": 0.1}}, "estimator.std_yaw_0"),
    ({"scenarios": {"estimated": {"noise": True}}}, "scenarios.estimated.noise"),
])
def test_bad_configuration_values_name_their_key(table, key):
    with pytest.raises(ConfigError) as info:
        config_from_dict(table)
    assert info.value.key == key, str(info.value)


def test_the_sensors_tables_are_bounded_when_built():
    cfg = default_config().replace(simulation__stop_time=1000.0, sensors__imu_rate=1e5)
    with pytest.raises(ConfigError) as info:
        sensor_blocks(cfg)
    assert info.value.key == "sensors.imu_rate" and "samples" in str(info.value)
    cfg = default_config().replace(sensors__position_latency=0.0005)  # loads: built only
    with pytest.raises(ConfigError) as info:
        sensor_blocks(cfg)
    assert info.value.key == "sensors.position_latency" and "0.001 s" in str(info.value)
    sensor_blocks(default_config().replace(sensors__position_latency=0.35))  # 7 periods: 8 clones
    cfg = default_config().replace(sensors__position_latency=0.351)
    with pytest.raises(ConfigError) as info:
        sensor_blocks(cfg)
    assert info.value.key == "sensors.position_latency" and "9 clones" in str(info.value)
    seeds = {b.constants[-1][0] for b in sensor_blocks(default_config()).values()}
    assert len(seeds) == 4  # four independent draws
