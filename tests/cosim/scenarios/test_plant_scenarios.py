"""The scenarios beyond the paper's plant (``wind``, ``realistic``) end to
end: the defaults still give the paper's runs bit for bit (against the FMU
before the payload and the plant options), each scenario's diagram and plant
(all six), a scenario given another part, the wind and the drag acting as
physics says, the rotor lag of the configuration reaching the FMU (the
recorded speeds follow the lag's exact exponential), the recorded body
rates, the TOML tables, many runs, and bad scenario values."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.config import config_from_dict
from cosim.scenario import plant_parameters, scenario_sources
from cosim.schema import SCENARIOS
from cosim.checks import ConfigError
from cosim.diagram import paper_diagram
from cosim.simulation import simulate_many
from cosim.sources.wind import Wind
from tests.baseline_fmu import baseline_fmu
from tests.fmu_helpers import fmu_path


@pytest.mark.parametrize("preset, scenario", [("fuzzy", "disturbed"), ("pd", "ideal")])
def test_the_paper_runs_are_those_of_the_fmu_before_the_options_bit_for_bit(preset, scenario):
    cfg = default_config()
    before = simulate(cfg, preset, scenario, fmu_path=baseline_fmu(), engine="python")
    now = simulate(cfg, preset, scenario, fmu_path=fmu_path(), engine="python")
    assert now.names == before.names and len(now.time) == 30001
    assert np.array_equal(now.data, before.data, equal_nan=True)


def test_each_scenario_has_its_sources_and_its_plant():
    cfg = default_config()
    expected = {"ideal": (False, False, False, False), "disturbed": (False, True, False, False),
                "payload": (False, False, False, True), "mismatch": (False, False, False, False),
                "wind": (True, False, False, False), "realistic": (True, False, True, False),
                "estimated": (False, True, False, False)}
    assert tuple(expected) == SCENARIOS
    for scenario, (wind, disturbance, noise, payload) in expected.items():
        assert scenario_sources(cfg, scenario) == {"wind": wind, "disturbance": disturbance,
                                                    "noise": noise, "payload": payload}
        d = paper_diagram(cfg, "fuzzy", scenario, fmu_path=fmu_path())
        assert ("wind" in d.blocks) == wind and ("noise" in d.blocks) == noise
        assert ("payload" in d.blocks) == payload == ("m_payload" in d.blocks["plant"].inputs)
        assert type(d.blocks["disturbance"]).__name__ == ("Disturbance" if disturbance
                                                          else "NoDisturbance")
        plant = d.blocks["plant"]
        assert ("wind_x" in plant.inputs) == wind
        assert ("Omega1_actual" in plant.outputs) == (scenario == "realistic")
        assert plant.parameters == plant_parameters(cfg, scenario)
        plant.close()
    assert plant_parameters(cfg, "realistic") == {"tau_motor": 0.02, "newton_euler": 1.0,
                                                  "drag_x": 0.16, "drag_y": 0.16,
                                                  "drag_z": 6.354e-4}
    # the realistic scenario's noise is on although [noise] enabled is false
    r = simulate(cfg.replace(simulation__stop_time=1.0, noise__std_position=0.01), "fuzzy",
                 "realistic", fmu_path=fmu_path())
    assert (r["x_meas"] - r["x"]).std() == pytest.approx(0.01, rel=0.3)
    # [noise] enabled turns the noise on everywhere; [plant] is under every scenario's own
    noisy = default_config().replace(noise__enabled=True, plant__m=1.6)
    assert all(scenario_sources(noisy, s)["noise"] for s in expected if s != "estimated")
    assert not scenario_sources(noisy, "estimated")["noise"]  # its sensors instead
    assert plant_parameters(noisy, "wind") == {"m": 1.6, "drag_x": 0.16, "drag_y": 0.16,
                                               "drag_z": 6.354e-4}


def test_a_steady_wind_tilts_the_hovering_vehicle_against_the_drag():
    """Hover in a steady 5 m/s wind along x with drag 0.16 N s/m: at rest the
    thrust's horizontal part carries the drag, tan(theta) = -drag w / (m g)."""
    cfg = default_config().replace(
        simulation__stop_time=20.0, trajectory__kind="hover", wind__turbulence="none",
        wind__mean=[5.0, 0.0, 0.0])
    r = simulate(cfg, "fuzzy", "wind", fmu_path=fmu_path())
    assert r.complete and set(r["wind_x"]) == {5.0} and set(r["wind_y"]) == {0.0}
    late = r.time > 15.0
    assert np.ptp(r["vx"][late]) < 1e-3  # at rest
    expected = -math.atan(0.16 * 5.0 / (1.5 * 9.81))
    assert r["theta"][late].mean() == pytest.approx(expected, rel=2e-3)
    calm = simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path())
    assert abs(calm["theta"][calm.time > 15.0].mean()) < 1e-4


def test_the_recorded_wind_is_the_wind_block_and_the_rotors_follow_the_configured_lag(tmp_path):
    """A configuration file changes the realistic plant's lag: the recorded
    actual speeds follow w[k+1] = c + (w[k] - c) exp(-h / tau) for the held,
    limited command c (the FMU's RK4 against the exact exponential)."""
    path = tmp_path / "slow_motors.toml"
    path.write_text("[simulation]\nstop_time = 3.0\n[scenarios.realistic]\n"
                    "plant = {tau_motor = 0.05}\nnoise = false\n[wind]\nturbulence = \"severe\"\n")
    from cosim import load_config
    cfg = load_config(path)
    # the Python master: a 3 s run of its own diagram, cheaper than compiling its loop
    r = simulate(cfg, "pd", "realistic", fmu_path=fmu_path(), engine="python")
    assert r.complete
    wind = Wind(mean=[5.0, 0.0, 0.0], turbulence="severe", seed=cfg.seed + 2000003,
                duration=4.0)
    np.testing.assert_array_equal(np.column_stack([r["wind_x"], r["wind_y"], r["wind_z"]]),
                                  wind.series(r.time))
    h, tau = cfg.step, 0.05
    for i in range(1, 5):
        c = np.clip(r[f"Omega{i}"][:-1], 0.0, 912.8709291752768)
        w = r[f"Omega{i}_actual"]
        np.testing.assert_allclose(w[1:], c + (w[:-1] - c) * math.exp(-h / tau), rtol=1e-10)
    assert np.abs(r["Omega1_actual"] - r["Omega1"]).max() > 1.0  # a lag that shows
    # body rates: p = phi' - sin(theta) psi', q = cos(phi) theta' + sin(phi) cos(theta) psi'
    phi, theta = r["phi"], r["theta"]
    np.testing.assert_allclose(r["p"], r["phi_dot"] - np.sin(theta) * r["psi_dot"], atol=1e-12)
    np.testing.assert_allclose(r["q"], np.cos(phi) * r["theta_dot"]
                               + np.sin(phi) * np.cos(theta) * r["psi_dot"], atol=1e-12)


def test_many_runs_of_a_scenario_equal_single_runs():
    base = default_config().replace(simulation__stop_time=2.0)
    changes = [{"scenarios.realistic.plant.tau_motor": tau, "simulation.seed": 3}
               for tau in (0.01, 0.04)]
    rows = simulate_many(base=base, preset="fuzzy", scenario="realistic", changes=changes,
                         fmu_path=fmu_path(), engine="python")
    for row, change in zip(rows, changes):
        one = simulate(base.replace(scenarios__realistic__plant={"tau_motor": change[
            "scenarios.realistic.plant.tau_motor"]}, simulation__seed=3), "fuzzy", "realistic",
            fmu_path=fmu_path(), engine="python").rmse()
        assert (row["rmse_x"], row["rmse_y"], row["rmse_z"]) == (one["x"], one["y"], one["z"])
    assert rows[0]["rmse_x"] != rows[1]["rmse_x"]
    # and a paper scenario after it, in the same call: the plant's ports change back
    rows = simulate_many(base=base, preset="fuzzy", scenario="ideal", changes=[{}],
                         fmu_path=fmu_path())
    assert rows[0]["status"] == "complete"


@pytest.mark.parametrize("table, key, message", [
    ({"scenarios": {"realistic": {"plant": {"newton_euler": 2.0}}}},
     "scenarios.realistic.plant.newton_euler", "must be 0 (the paper's eq. 4) or 1"),
    ({"scenarios": {"wind": {"plant": {"tau_motor": -0.01}}}},
     "scenarios.wind.plant.tau_motor", "must be >= 0"),
    ({"scenarios": {"wind": {"plant": {"rotor_drag": 0.1}}}},
     "scenarios.wind.plant.rotor_drag", "unknown key"),
    ({"scenarios": {"gusty": {}}}, "scenarios.gusty",
     "unknown key (allowed here: disturbed, estimated, ideal, mismatch, payload, realistic, "
     "wind)"),
    ({"scenarios": {"payload": {"plant": {"payload_Iz": -1.0}}}},
     "scenarios.payload.plant.payload_Iz", "must be >= 0 (m², inertia per kg of payload)"),
    ({"scenarios": {"ideal": {"mismatch": "yes"}}}, "scenarios.ideal.mismatch",
     "must be true or false"),
    ({"scenarios": {"wind": {"wind": 1}}}, "scenarios.wind.wind", "must be true or false"),
    ({"wind": {"turbulence": "gale"}}, "wind.turbulence", "unknown intensity (known: none, light"),
    ({"wind": {"altitude": 500.0}}, "wind.altitude", "must be within 3.048 .. 304.8 m"),
    ({"wind": {"mean": [0.0, 0.0, 0.0]}}, "wind.airspeed", "turbulence needs an airspeed"),
    ({"wind": {"mean": [1.0, 2.0]}}, "wind.mean", "must have 3 numbers"),
    ({"wind": {"sample_time": 1e-9}}, "wind.sample_time", "held samples"),
    ({"plant": {"tau_motor": 1e-10}}, "plant.tau_motor", "RK4 substeps"),
])
def test_bad_scenario_values_name_their_key(table, key, message):
    with pytest.raises(ConfigError) as info:
        config_from_dict(table)
    assert info.value.key == key and message in str(info.value), str(info.value)


def test_a_scenario_takes_the_parts_of_another():
    """[scenarios.realistic] payload = true: the realistic plant picks up the
    [payload] schedule's load (its mass shows in the thrust it needs). The
    Python master: two 3 s runs of diagrams of their own (compiling their loops
    took ten times longer; the engines' equality is tests/compiled's)."""
    base = default_config().replace(simulation__stop_time=3.0, payload__times=[1.0],
                                    payload__masses=[0.3])
    loaded = simulate(base.replace(scenarios__realistic__payload=True), "fuzzy_adaptive",
                      "realistic", fmu_path=fmu_path(), engine="python")
    plain = simulate(base, "fuzzy_adaptive", "realistic", fmu_path=fmu_path(), engine="python")
    assert "m_payload" not in plain and list(np.unique(loaded["m_payload"])) == [0.0, 0.3]
    assert np.array_equal(loaded["x"][:1000], plain["x"][:1000])  # the same run until 1 s
    # hover thrust: (m + m_payload) g, found by the adaptive law at the end
    assert loaded["U1_applied"][-501:-1].mean() == pytest.approx(1.8 * 9.81, rel=0.02)
    assert plain["U1_applied"][-501:-1].mean() == pytest.approx(1.5 * 9.81, rel=0.02)


def test_user_keys_add_to_the_scenario_plant_instead_of_replacing_it():
    cfg = config_from_dict({"scenarios": {"realistic": {"plant": {"Jr": 3e-5}}}})
    assert plant_parameters(cfg, "realistic") == {"tau_motor": 0.02, "newton_euler": 1.0,
                                                  "drag_x": 0.16, "drag_y": 0.16,
                                                  "drag_z": 6.354e-4, "Jr": 3e-5}


def test_the_limits_script_loses_the_vehicle_where_the_linear_loop_turns_unstable():
    """scripts/limits.py (the limits of docs/results.md): at a 0.2 s motor lag the
    realistic run of fuzzy is lost and its linearised position loop has a
    pole in the right half plane; at 20 ms neither."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[3] / "scripts" / "limits.py"
    spec = importlib.util.spec_from_file_location("limits", path)
    limits = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(limits)
    base = default_config().replace(simulation__stop_time=8.0)
    rows = limits.sweep(base, "scenarios.realistic.plant.tau_motor", [0.02, 0.2],
                        presets=("fuzzy",))["fuzzy"]
    assert rows[0]["status"] == "complete"
    assert rows[1]["status"] in ("diverged", "partial")  # tilted past 90 degrees, or the FMU
    # stopped at the Euler angles' singularity
    poles = limits.position_poles(base, [0.02, 0.2])
    assert poles[0] < -1.0 and poles[1] > 0.1
