"""Uncertain and varying load (issue 13): the payload source block, the
scenarios ``payload`` and ``mismatch`` against independent set-ups, their
configuration, and the acceptance criteria of the adaptive thrust law (not
from the paper) on recorded 30 s runs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.config import config_from_dict
from cosim.scenario import controller_parameters
from cosim.checks import ConfigError
from cosim.metrics import altitude_figures
from cosim.simulation import build_diagram
from cosim.sources.payload import PayloadSchedule
from tests.fmu_helpers import fmu_path

TOLERANCE = 0.05  # m, the altitude band


# ---------------------------------------------------------------- the source block

def test_the_schedule_holds_each_mass_from_its_time_on():
    block = PayloadSchedule(times=(1.0, 2.5, 4.0), masses=(0.2, 0.5, 0.0))
    t = np.array([0.0, 0.999, 1.0, 2.0, 2.5 - 1e-12, 2.6, 3.999, 4.0, 9.0])
    assert block.profile(t) == [0.0, 0.0, 0.2, 0.2, 0.5, 0.5, 0.5, 0.0, 0.0]
    # the communication point t0 + k h of 10 s carries rounding: it counts as 10 s
    default = PayloadSchedule()
    assert (default.times, default.masses) == ((10.0, 20.0), (0.3, 0.0))
    k = np.arange(30001)
    points = 0.0 + k * 1e-3
    m = np.array(default.profile(points))
    assert m[10000] == 0.3 and m[9999] == 0.0 and m[20000] == 0.0 and m[19999] == 0.3
    assert PayloadSchedule((), ()).step(1.0) == (0.0,)


@pytest.mark.parametrize("times,masses,match", [
    ((1.0, 2.0), (0.3,), r"same length, got 2 times"),
    ((2.0, 1.0), (0.3, 0.1), r"strictly increasing"),
    ((1.0, math.inf), (0.3, 0.1), r"strictly increasing"),
    ((1.0,), (-0.1,), r"masses must be finite and >= 0 \(kg\), got \(-0.1,\)"),
])
def test_bad_schedules_are_refused(times, masses, match):
    with pytest.raises(ValueError, match=match):
        PayloadSchedule(times, masses)


# ---------------------------------------------------------------- the scenarios

def test_a_payload_from_the_start_is_a_heavier_plant_the_controllers_do_not_know():
    """The FMU's payload input against its mass parameter: 0.3 kg carried from
    t = 0 flies as a 1.8 kg plant with the controllers' copy at 1.5 kg."""
    base = default_config().replace(simulation__stop_time=4.0)
    carried = simulate(base.replace(payload__times=[0.0], payload__masses=[0.3]),
                       "fuzzy_adaptive", "payload", fmu_path=fmu_path())
    heavier = simulate(base.replace(plant__m=1.8, controller__model__m=1.5), "fuzzy_adaptive",
                       "ideal", fmu_path=fmu_path())
    assert np.all(carried["m_payload"] == 0.3) and "m_payload" not in heavier
    for name in ("x", "y", "z", "phi", "theta", "psi", "vz", "U1_cmd", "m_hat"):
        np.testing.assert_allclose(carried[name], heavier[name], rtol=0, atol=1e-9, err_msg=name)
    assert heavier["m_hat"][-1] > 1.7  # the estimate found the 0.3 kg


@pytest.mark.parametrize("mass_ratio,inertia_ratio", [(1.2, 1.0), (0.9, 1.6)])
def test_mismatch_is_the_ideal_run_with_the_model_copy_divided_by_the_ratios(mass_ratio,
                                                                              inertia_ratio):
    base = default_config().replace(simulation__stop_time=3.0, plant__Iz=0.006)
    mismatch = simulate(base.replace(mismatch__mass_ratio=mass_ratio,
                                     mismatch__inertia_ratio=inertia_ratio),
                        "fuzzy", "mismatch", fmu_path=fmu_path())
    copy = {"m": 1.5 / mass_ratio, "Ix": 0.0015 / inertia_ratio, "Iy": 0.0015 / inertia_ratio,
            "Iz": 0.006 / inertia_ratio}
    ideal = simulate(base.replace(controller__model=copy), "fuzzy", "ideal", fmu_path=fmu_path())
    assert mismatch.names == ideal.names
    assert np.array_equal(mismatch.data, ideal.data, equal_nan=True)
    p = controller_parameters(base, "mismatch")
    assert (p.m, p.Ix) == (1.5 / 1.2, 0.0015)


def test_the_scenarios_wire_only_their_own_sources():
    cfg = default_config()
    for scenario, payload, disturbance in (("ideal", False, "NoDisturbance"),
                                           ("disturbed", False, "Disturbance"),
                                           ("payload", True, "NoDisturbance"),
                                           ("mismatch", False, "NoDisturbance")):
        d = build_diagram(cfg, "fuzzy", scenario, fmu_path=fmu_path())
        try:
            assert type(d.blocks["disturbance"]).__name__ == disturbance
            assert ("m_payload" in d.blocks["plant"].inputs) == payload
            if payload:
                assert type(d.blocks["payload"]).__name__ == "PayloadSchedule"
                assert ("payload.m_payload", "plant.m_payload") in d.connections
                # the payload block is declared last: every other column keeps its place
                assert list(d.blocks)[-2:] == ["plant", "payload"]
            else:  # the paper's plant alone: an FMU without m_payload runs these
                assert "payload" not in d.blocks
        finally:
            d.blocks["plant"].close()


@pytest.mark.parametrize("data,key", [
    ({"payload": {"masses": [0.3, -0.1]}}, "payload.masses"),
    ({"payload": {"times": [20.0, 10.0]}}, "payload.times"),
    ({"payload": {"times": [10.0]}}, "payload.times"),
    ({"mismatch": {"mass_ratio": 0.0}}, "mismatch.mass_ratio"),
    ({"mismatch": {"inertia_ratio": -2.0}}, "mismatch.inertia_ratio"),
    ({"compare": {"robustness": ["payload", "windy"]}}, "compare.robustness[1]"),
    ({"compare": {"robustness": ["payload", "payload"]}}, "compare.robustness[1]"),
    ({"compare": {"altitude_tolerance": 0.0}}, "compare.altitude_tolerance"),
    ({"controller": {"adaptive": {"omega_a": -1.0}}}, "controller.adaptive.omega_a"),
    ({"controller": {"adaptive": {"mass_min_ratio": 1.5}}}, "controller.adaptive.mass_min_ratio"),
    ({"controller": {"adaptive": {"gamma": 1.0}}}, "controller.adaptive.gamma"),
    ({"plant": {"payload_Iy": -0.01}}, "plant.payload_Iy"),
])
def test_bad_load_configuration_names_its_key(data, key):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert info.value.key == key, str(info.value)


def test_a_scenario_s_mismatch_is_its_own_model_copy_alone():
    from cosim.scenario import controller_blocks
    cfg = config_from_dict({"scenarios": {"ideal": {"mismatch": True}}})
    ideal, disturbed = controller_parameters(cfg, "ideal"), controller_parameters(cfg, "disturbed")
    assert ideal.m == disturbed.m / cfg["mismatch"]["mass_ratio"]
    for scenario, params in (("ideal", ideal), ("disturbed", disturbed)):
        assert controller_blocks(cfg, "pd", scenario)["thrust_hsmc"].params == params


def test_the_adaptive_law_reads_its_configuration():
    cfg = default_config().replace(controller__adaptive={"omega_a": 2.0, "zeta_a": 1.0},
                                   controller__thrust={"K": 0.5})
    d = build_diagram(cfg, "pd_adaptive", "ideal", fmu_path=fmu_path())
    law = d.blocks["thrust_hsmc"]
    d.blocks["plant"].close()
    assert type(law).__name__ == "AdaptiveThrustHSMC"
    assert (law.omega_a, law.zeta_a, law.K, law.k_sigma) == (2.0, 1.0, 0.5, 4.0)
    assert law.dt == cfg.step


# ---------------------------------------------------------------- acceptance (issue 13)

@pytest.fixture(scope="module")
def runs():
    """The 30 s spiral of every scenario for fuzzy and fuzzy_adaptive, and the
    load scenarios for pd and pd_adaptive (the recorded runs of the criteria)."""
    cfg = default_config()
    out = {}
    for preset in ("fuzzy", "fuzzy_adaptive"):
        for scenario in ("ideal", "disturbed", "payload", "mismatch"):
            out[preset, scenario] = simulate(cfg, preset, scenario, fmu_path=fmu_path())
    for preset in ("pd", "pd_adaptive"):
        for scenario in ("payload", "mismatch"):
            out[preset, scenario] = simulate(cfg, preset, scenario, fmu_path=fmu_path())
    assert all(r.complete and len(r.time) == 30001 for r in out.values())
    return out


def z_error(r, t0: float, t1: float = math.inf) -> float:
    """Largest |z_ref - z| over t0 <= t < t1 (the end included with inf)."""
    w = (r.time >= t0 - 1e-9) & ((r.time < t1 - 1e-9) if math.isfinite(t1) else True)
    return float(np.abs(r["z_ref"] - r["z"])[w].max())


@pytest.mark.parametrize("preset", ["fuzzy_adaptive", "pd_adaptive"])
def test_a_20_percent_unmodelled_mass_keeps_the_altitude_within_5_cm_from_10_s(runs, preset):
    paper = "fuzzy" if preset == "fuzzy_adaptive" else "pd"
    assert z_error(runs[paper, "mismatch"], 10.0) > 4.5  # the paper's law: 5 m below
    assert z_error(runs[preset, "mismatch"], 10.0) <= TOLERANCE
    m_hat = runs[preset, "mismatch"]["m_hat"]
    assert m_hat[-1] == pytest.approx(1.2 * m_hat[0], rel=1e-3)  # it found the 20 %


@pytest.mark.parametrize("preset", ["fuzzy_adaptive", "pd_adaptive"])
def test_back_within_5_cm_3_s_after_the_pick_up_and_after_the_release(runs, preset):
    r = runs[preset, "payload"]
    assert z_error(r, 10.0, 13.0) > TOLERANCE  # the step is felt
    assert z_error(r, 13.0, 20.0) <= TOLERANCE
    assert z_error(r, 23.0) <= TOLERANCE
    figures = altitude_figures(r, 10.0, TOLERANCE, (10.0, 20.0))
    assert [c["time"] for c in figures["changes"]] == [10.0, 20.0]
    assert all(0.0 < c["recovery_s"] <= 3.0 for c in figures["changes"])
    paper = "fuzzy" if preset == "fuzzy_adaptive" else "pd"
    assert all(c["recovery_s"] == math.inf
               for c in altitude_figures(runs[paper, "payload"], 10.0, TOLERANCE,
                                         (10.0, 20.0))["changes"])


def test_the_nominal_performance_of_fuzzy_is_kept(runs):
    """ideal: every axis' RMSE within 5 % of fuzzy's, and the commanded U1's
    total variation per second within 10 %. disturbed: no axis worse by more
    than 5 % (z is much better: the law compensates the low-frequency part of
    dU1 as it would a load; that costs thrust activity, docs/controllers.md)."""
    f, a = runs["fuzzy", "ideal"], runs["fuzzy_adaptive", "ideal"]
    for axis in "xyz":
        assert a.rmse()[axis] == pytest.approx(f.rmse()[axis], rel=0.05), axis
    assert a.metrics()["chattering"]["U1"] == pytest.approx(f.metrics()["chattering"]["U1"],
                                                             rel=0.10)
    f, a = runs["fuzzy", "disturbed"], runs["fuzzy_adaptive", "disturbed"]
    for axis in "xyz":
        assert a.rmse()[axis] <= 1.05 * f.rmse()[axis], axis
    assert a.rmse()["z"] < 0.7 * f.rmse()["z"]


def test_the_results_page_shows_these_runs_in_its_robustness_table(runs):
    """The robustness rows of docs/results.md of fuzzy, pd and their adaptive presets,
    as ``quadcosim compare`` prints them, from the runs above."""
    from pathlib import Path

    from cosim.experiment.comparison import robustness_summary
    from cosim.experiment.report import _robustness_rows
    readme = (Path(__file__).resolve().parents[3] / "docs" / "results.md").read_text()
    cfg = default_config()
    by = {s: {p: runs[p, s] for p in ("fuzzy", "pd", "fuzzy_adaptive", "pd_adaptive")}
          for s in ("payload", "mismatch")}
    for head, rows in _robustness_rows(robustness_summary(cfg, by)):
        for cells in rows:
            assert any(line.split() == " ".join(cells).split() for line in readme.splitlines()), cells


def test_altitude_figures_of_a_known_error_profile():
    """e_z = z_ref - z built by hand: after the change at 1 s it leaves the
    5 cm band and is back at 1.5 s; after 2 s it never leaves it; after 2.5 s
    it leaves and stays out to the end."""
    from cosim.experiment.report import _robustness_rows
    from cosim.recorder import SimulationResult
    t = np.round(np.arange(0.0, 3.0 + 1e-9, 0.01), 10)
    e = np.full(t.size, 0.01)
    e[(t >= 1.0 - 1e-9) & (t < 1.5 - 1e-9)] = 0.2
    e[t >= 2.5 - 1e-9] = 0.1
    r = SimulationResult(names=["time", "z", "z_ref"],
                         data=np.column_stack([t, 1.0 - e, np.ones(t.size)]))
    a = altitude_figures(r, 0.5, 0.05, (1.0, 2.0, 2.5, 7.0))  # 7 s: after the run, left out
    assert a["rmse_z"] == pytest.approx(math.sqrt((50 * 0.2**2 + 51 * 0.1**2 + 200 * 0.01**2) / 301))
    assert a["max_abs_z_after"] == pytest.approx(0.2)
    assert [(c["time"], c["peak"], c["recovery_s"]) for c in a["changes"]] == [
        (1.0, pytest.approx(0.2), pytest.approx(0.5)), (2.0, pytest.approx(0.01), 0.0),
        (2.5, pytest.approx(0.1), math.inf)]
    rob = {"settle_time": 0.5, "altitude_tolerance": 0.05,
           "scenarios": {"payload": {"fuzzy": {"status": "diverged", "altitude": a}}}}
    [(head, [cells])] = list(_robustness_rows(rob))
    assert head[4:6] == ["peak after 1 s (m)", "back within 0.05 m after"]
    assert cells[:2] == ["payload", "fuzzy (diverged)"]
    assert cells[5::2] == ["0.50 s", "0.00 s", "never"]
