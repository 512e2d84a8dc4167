"""Source blocks of the co-simulation: measurement noise, disturbances, progress."""
import io

import numpy as np
import pytest

from cosim.sources.disturbances import Disturbance, NoDisturbance
from cosim.master import tty_progress
from cosim.sources.noise import MeasurementNoise
from cosim.signals import MEASURED, STATES

S = tuple(float(i) / 7 for i in range(12))


def test_noise_disabled_is_a_bitwise_passthrough():
    n = MeasurementNoise(enabled=False)
    assert n.step(0.3, *S) == S
    z = MeasurementNoise(enabled=True, std_position=0, std_angle=0, std_velocity=0, std_rate=0)
    assert z.step(0.3, *S) == S
    assert n.inputs == STATES and n.outputs == MEASURED


def test_noise_groups_hold_and_seed():
    n = MeasurementNoise(enabled=True, std_position=0.1, std_angle=0.0, std_velocity=0.0,
                         std_rate=0.0, hold_time=0.01, seed=5, duration=10.0)
    t = np.arange(0, 10, 1e-3)
    d = np.array([n.step(ti, *S) for ti in t]) - np.array(S)
    assert np.std(d[:, 0]) == pytest.approx(0.1, rel=0.1)
    assert np.all(d[:, 3:] == 0.0)
    assert np.all(d[1:10, 0] == d[0, 0]) and d[10, 0] != d[0, 0]
    m = MeasurementNoise(enabled=True, std_position=0.1, seed=5, duration=10.0)
    assert m.step(1.234, *S)[:3] == n.step(1.234, *S)[:3]
    with pytest.raises(ValueError, match="std_position"):
        MeasurementNoise(std_position=-1.0)


def test_disturbance_starts_late_and_no_disturbance_is_zero():
    d = Disturbance(start_time=2.0, seed=1, duration=5.0)
    assert d.step(1.999) == (0.0, 0.0, 0.0, 0.0)
    assert d.step(2.5) != (0.0, 0.0, 0.0, 0.0)
    assert NoDisturbance().step(3.0) == (0.0,) * 4
    with pytest.raises(ValueError, match="frequencies"):
        Disturbance(frequencies=())
    with pytest.raises(ValueError, match="seed"):
        Disturbance(seed=-1)


def test_progress_only_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert tty_progress("x", stream=io.StringIO()) is None
    s = Tty()
    show = tty_progress("fuzzy/ideal", stream=s)
    show(500, 1000)
    show(1000, 1000)
    out = s.getvalue()
    assert "\r" in out and "50.0%" in out and out.endswith("\n")


def test_thrust_guard_is_recorded_as_column_guarded():
    """ThrustHSMC's output ``guarded`` becomes the recorded column ``guarded``
    (port name, unique in the diagram): 0 in the paper's runs, 1.0 in exactly
    the steps where |denominator| < denominator_min."""
    from cosim import default_config, simulate
    from cosim.signals import unit_of
    from tests.fmu_helpers import fmu_path

    cfg = default_config().replace(simulation__stop_time=0.5)
    r = simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path())
    assert r.complete and "guarded" in r.names and unit_of("guarded") == "1"
    assert np.all(r["guarded"] == 0.0)
    # a threshold just below the hover value 1/m (the denominator is 0.989/m to
    # 0.9994/m in the first 0.5 s): the guard acts in some steps, not in others
    dmin = 0.9905 / 1.5
    g = simulate(cfg.replace(controller__thrust__denominator_min=dmin), "fuzzy", "ideal",
                 fmu_path=fmu_path())
    assert g.complete, g.error
    l1 = l2 = 0.05
    phi, theta, psi = g["phi"], g["theta"], g["psi"]
    bx = (np.cos(phi) * np.sin(theta) * np.cos(psi) + np.sin(phi) * np.sin(psi)) / 1.5
    by = (np.cos(phi) * np.sin(theta) * np.sin(psi) - np.sin(phi) * np.cos(psi)) / 1.5
    den = l1 * l2 * bx + l2 * by + np.cos(phi) * np.cos(theta) / 1.5
    expected = (np.abs(den) < dmin).astype(float)
    assert 0 < expected.sum() < len(expected)
    np.testing.assert_array_equal(g["guarded"], expected)
