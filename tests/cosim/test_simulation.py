"""End-to-end co-simulation with the real FMU and the real controller blocks."""
import math

import numpy as np
import pytest

from cosim import default_config, simulate
from cosim.diagram import paper_diagram
from cosim.sources.disturbances import Disturbance
from cosim.master import execution_order
from cosim.fmi.instance import FMUError
from cosim.plant import PLANT_INPUTS, FMUPlant

PRESETS = ("fuzzy", "pd", "pd_error_rate", "fixed_mid", "fuzzy_velocity")
STATES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot")


@pytest.fixture(scope="module")
def short():
    return default_config().replace(simulation__stop_time=2.0)


@pytest.mark.parametrize("scenario", ["ideal", "disturbed"])
@pytest.mark.parametrize("preset", PRESETS)
def test_short_run_of_each_preset_and_scenario(fmu_path, short, preset, scenario):
    r = simulate(short, preset, scenario, fmu_path=fmu_path)
    assert r.complete, r.error
    assert len(r.time) == 2001 and r.time[-1] == pytest.approx(2.0)
    # every value is finite, except perhaps the applied inputs on the last row
    # (no interval starts there: nothing was applied after it)
    applied = [r.names.index(f"U{i}_applied") for i in range(1, 5)]
    others = [c for c in range(len(r.names)) if c not in applied]
    assert np.all(np.isfinite(r.data[:, others])) and np.all(np.isfinite(r.data[:-1, applied]))
    rm = r.rmse()
    assert all(0 < v < 1.5 for v in rm.values()), rm
    if scenario == "ideal":
        assert np.all(r["dU1"] == 0.0)
    else:
        assert np.std(r["dU1"]) > 0.1


def test_execution_order_of_the_paper_diagram(fmu_path, short):
    order = execution_order(paper_diagram(short, "fuzzy", "ideal", fmu_path=fmu_path))
    assert order[-1] == "plant"
    pos = {b: i for i, b in enumerate(order)}
    assert pos["trajectory"] < pos["scheduler_x"] < pos["reference_attitude"]
    assert pos["reference_attitude"] < pos["reference_derivatives"] < pos["attitude_smc"]
    assert pos["attitude_smc"] < pos["allocation"] and pos["thrust_hsmc"] < pos["allocation"]


def test_recorded_states_equal_what_the_fmu_reports(fmu_path, short):
    """Replay the recorded plant inputs through a separate fmpy session (its
    high-level wrapper methods) and compare the states, bit for bit."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    cfg = short.replace(simulation__stop_time=0.5)
    r = simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path)
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu_path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="replay")
    s.instantiate()
    s.setupExperiment(startTime=0.0, stopTime=cfg.stop_time)
    s.enterInitializationMode()
    s.exitInitializationMode()
    in_vr = [vr[n] for n in PLANT_INPUTS]
    st_vr = [vr[n] for n in STATES]
    u_vr = [vr[f"U{i}"] for i in range(1, 5)]
    assert s.getReal(st_vr) == [r[n][0] for n in STATES]
    h = cfg.step
    for k in range(len(r.time) - 1):
        s.setReal(in_vr, [float(r[n][k]) for n in PLANT_INPUTS])
        s.doStep(currentCommunicationPoint=r.time[k], communicationStepSize=h)
        assert s.getReal(st_vr) == [r[n][k + 1] for n in STATES], f"row {k + 1}"
        # applied inputs are recorded on the row of the interval they act on
        assert s.getReal(u_vr) == [r[f"U{i}_applied"][k] for i in range(1, 5)]
    s.terminate()
    s.freeInstance()


def test_same_seed_is_bit_identical_and_seed_matters(fmu_path, short):
    cfg = short.replace(noise__enabled=True)
    a = simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path)
    b = simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path)
    assert a.names == b.names
    assert np.array_equal(a.data, b.data, equal_nan=True)
    c = simulate(cfg.replace(simulation__seed=7), "fuzzy", "disturbed", fmu_path=fmu_path)
    assert not np.array_equal(a["dU1"], c["dU1"])
    assert not np.array_equal(a["x_meas"], c["x_meas"])


def test_measurement_noise_reaches_the_controllers_only(fmu_path, short):
    cfg = short.replace(noise__enabled=True, noise__std_position=0.01)
    r = simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path)
    assert r.complete
    n = r["x_meas"] - r["x"]
    assert 0.005 < np.std(n) < 0.02
    # held for 10 ms
    assert n[1] == n[0] and n[10] != n[9]


def test_communication_step_1ms_vs_10ms_changes_every_rmse_by_less_than_1_percent(
        fmu_path, paper_runs):
    """docs/results.md: "changing the communication step from 1 ms to 10 ms changes every
    RMSE by less than 1 %" (measured: at most 0.6 %), on the full 30 s spiral;
    the controllers follow the communication step."""
    base = default_config().replace(simulation__step=1e-2)
    for scenario in ("ideal", "disturbed"):
        for preset in ("fuzzy", "pd"):
            r1 = paper_runs[scenario][preset].rmse()
            r10 = simulate(base, preset, scenario, fmu_path=fmu_path).rmse()
            for a in "xyz":
                assert abs(r10[a] - r1[a]) / r1[a] < 0.01, (scenario, preset, a, r1, r10)


def test_paper_claim_holds_on_the_full_30s_spiral(paper_runs):
    """fuzzy lowers the x and y RMSE by >= 40 % against pd in both scenarios,
    and z is not worse by more than 10 % (the full 30 s runs at 1 ms)."""
    from cosim.experiment.claim import claim
    rm = {s: {p: paper_runs[s][p].rmse() for p in ("fuzzy", "pd")} for s in ("ideal", "disturbed")}
    st = {s: {p: paper_runs[s][p].status for p in ("fuzzy", "pd")} for s in ("ideal", "disturbed")}
    c = claim(rm, st)
    assert c["holds"] is True, c


def test_pd_stays_bounded_at_0_015_and_diverges_at_0_02_newton_metres(fmu_path):
    """docs/deviations.md: pd stays bounded with torque disturbances of 0.015 N*m RMS on U2,
    U3 (its x error reaches about 9 m) and diverges with 0.02 N*m."""
    cfg = default_config()
    r = simulate(cfg.replace(disturbance__amplitude=[1.0, 0.015, 0.015, 0.0005]), "pd",
                 "disturbed", fmu_path=fmu_path)
    assert r.complete, r.error
    assert 8.0 < np.max(np.abs(r["x_ref"] - r["x"])) < 10.0
    r = simulate(cfg.replace(simulation__stop_time=5.0,
                             disturbance__amplitude=[1.0, 0.02, 0.02, 0.0005]), "pd",
                 "disturbed", fmu_path=fmu_path)
    assert r.status == "diverged", r.error


# The documented disturbance under which the pd baseline diverges (docs/configuration.md).
STRONG = [1.5, 0.02, 0.02, 0.0005]


def test_diverged_run_is_marked_diverged_with_the_first_exceedance(fmu_path):
    cfg = default_config().replace(simulation__stop_time=5.0, disturbance__amplitude=STRONG)
    r = simulate(cfg, "pd", "disturbed", fmu_path=fmu_path)
    assert r.status == "diverged" and not r.complete
    assert len(r.time) == 5001  # every row is kept
    t = r.error["time"]
    assert 3.0 < t < 4.5, r.error
    k = int(round(t / cfg.step))
    assert r.time[k] == t
    before = slice(0, k)
    tilt = max(np.max(np.abs(r["phi"][before])), np.max(np.abs(r["theta"][before])))
    err = max(np.max(np.abs((r[f"{a}_ref"] - r[a])[before])) for a in "xyz")
    assert tilt < math.pi / 2 and err <= 10.0  # nothing exceeded before the reported row
    msg = r.error["message"]
    assert msg.startswith(f"diverged at t = {t:.6g} s: |")
    assert ("rad >= pi/2" in msg) or ("simulation.max_position_error = 10 m" in msg)
    with pytest.raises(RuntimeError, match="pd/disturbed diverged at t ="):
        simulate(cfg, "pd", "disturbed", fmu_path=fmu_path, raise_on_error=True)
    # the fuzzy controller stays bounded under the same disturbance
    assert simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path).complete


def test_divergence_criterion_on_recorded_rows():
    from cosim.recorder import SimulationResult
    from cosim.simulation import divergence
    names = ["time", "x", "x_ref", "y", "y_ref", "z", "z_ref", "phi", "theta"]
    data = np.zeros((5, len(names)))
    data[:, 0] = [0.0, 0.1, 0.2, 0.3, 0.4]
    r = SimulationResult(names=names, data=data)
    assert divergence(r, 10.0) is None
    data[3, names.index("theta")] = -math.pi / 2
    data[4, names.index("y")] = 2.5
    assert divergence(r, 10.0) == {
        "time": 0.3, "message": "diverged at t = 0.3 s: |theta| = 1.571 rad >= pi/2 "
                                "(the vehicle tilted past 90 degrees)"}
    data[2, names.index("y")] = 2.5
    d = divergence(r, 2.0)
    assert d["time"] == 0.2 and "|y_ref - y| = 2.5 m > simulation.max_position_error = 2 m" in d["message"]
    assert divergence(r, 2.5)["time"] == 0.3  # the bound itself is not an exceedance


def test_disturbance_start_time_zero_before_and_none_after_the_stop_time(fmu_path):
    cfg = default_config().replace(simulation__stop_time=1.0, disturbance__start_time=0.5)
    r = simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path)
    assert r.complete
    assert np.all(r["dU1"][r.time < 0.5] == 0.0) and np.all(r["dU1"][r.time >= 0.5] != 0.0)
    r = simulate(cfg.replace(disturbance__start_time=100.0), "fuzzy", "disturbed",
                 fmu_path=fmu_path)
    assert r.complete and len(r.time) == 1001
    assert all(np.all(r[f"dU{i}"] == 0.0) for i in range(1, 5))


def nan_after(block, t_bad):
    step = block.step

    def bad(t, *u):
        out = step(t, *u)
        return (math.nan,) + tuple(out[1:]) if t >= t_bad else out

    block.step = bad
    return block


def test_fmu_error_mid_run_leaves_partial_result_with_fmu_message(fmu_path, short):
    d = paper_diagram(short, "fuzzy", "disturbed", fmu_path=fmu_path)
    nan_after(d.blocks["disturbance"], 0.75)
    r = simulate(short, "fuzzy", "disturbed", diagram=d)
    d.blocks["plant"].close()
    assert r.status == "partial"
    assert r.error["time"] == pytest.approx(0.75)
    assert "fmi2SetReal" in r.error["message"] and "not finite" in r.error["message"]
    assert any("dU1" in m for m in r.error["fmu_log"])
    # rows up to and including the failing communication point are kept
    assert len(r.time) == 751 and np.all(np.isfinite(r["x"]))
    assert r.rmse()["x"] > 0


def test_plant_block_checks_names_and_status(fmu_path):
    with pytest.raises(ValueError, match="not a parameter"):
        FMUPlant(fmu_path, parameters={"x": 1.0})
    p = FMUPlant(fmu_path, parameters={"m": 1.6, "z_0": 2.0})
    p.start(0.0, 1.0, 1e-3)
    assert p.initial_outputs()[2] == 2.0
    assert p.get(["m"]) == [1.6]
    with pytest.raises(FMUError, match="not finite") as info:
        p.step(0.0, math.nan, 0, 0, 0, 0, 0, 0, 0)
    assert info.value.time == 0.0 and info.value.messages
    p.close()


def test_user_block_replaces_a_controller(fmu_path, short):
    from controllers.attitude_smc import AttitudeSMC

    class Wrapped:
        inner = AttitudeSMC()
        inputs = inner.inputs
        outputs = inner.outputs
        calls = 0

        def reset(self):
            self.inner.reset()

        def step(self, t, *u):
            Wrapped.calls += 1
            return self.inner.step(t, *u)

    r0 = simulate(short, "fuzzy", "ideal", fmu_path=fmu_path)
    r = simulate(short, "fuzzy", "ideal", fmu_path=fmu_path, replace={"attitude_smc": Wrapped()})
    assert Wrapped.calls == 2001
    assert np.array_equal(r.data, r0.data, equal_nan=True)


@pytest.mark.parametrize("doc", ["README.md", "docs/cosim.md"])
def test_the_documented_user_block_snippet_runs(fmu_path, doc, monkeypatch):
    """The docs' Python snippet with ``MyAttitudeController`` is self-contained."""
    import re
    from pathlib import Path

    import cosim.simulation
    root = Path(__file__).resolve().parents[2]
    blocks = re.findall(r"```python\n(.*?)```", (root / doc).read_text(), re.S)
    code = next(b for b in blocks if "class MyAttitudeController" in b)
    orig = cosim.simulation.simulate

    def short(config, *a, **kw):  # the snippet's run, shortened, on the test's FMU
        cfg = cosim.simulation.as_config(config).replace(simulation__stop_time=0.2)
        return orig(cfg, *a, fmu_path=fmu_path, **kw)

    monkeypatch.setattr(cosim.simulation, "simulate", short)
    monkeypatch.chdir(root)
    ns: dict = {}
    exec(compile(code, doc, "exec"), ns)
    assert ns["r"].complete and len(ns["r"].time) == 201


def test_disturbance_is_deterministic_and_bounded():
    d1 = Disturbance(seed=3, duration=5.0)
    d2 = Disturbance(seed=3, duration=5.0)
    t = np.arange(0, 5, 1e-3)
    a, b = d1.profile(t), d2.profile(t)
    assert np.array_equal(a, b)
    assert np.all(np.abs(a[:, 0]) < 4.0)
    # the sinusoidal part has the RMS of the amplitude, the noise adds ~30 %
    rms = np.sqrt(np.mean(a ** 2, axis=0))
    assert rms[0] == pytest.approx(math.hypot(1.0, 0.3), rel=0.2)
    assert not np.array_equal(a, Disturbance(seed=4, duration=5.0).profile(t))
    with pytest.raises(ValueError, match="amplitude"):
        Disturbance(amplitude=(1.0, 2.0))


def test_fmu_refusing_a_parameter_at_start_gives_an_empty_partial_result(fmu_path, short, tmp_path):
    from cosim.experiment.figures import run_figures
    from cosim.results import run_summary, write_csv, write_json
    cfg = short.replace()
    cfg.data["plant"]["h_internal"] = -1.0  # bypass validation: the FMU itself refuses it
    r = simulate(cfg, "pd", "ideal", fmu_path=fmu_path)
    assert r.status == "partial" and len(r.time) == 0
    assert "h_internal" in r.error["message"] and "must be > 0" in r.error["message"]
    s = run_summary(r)
    assert s["rows"] == 0 and math.isnan(s["rmse"]["x"])
    write_json(tmp_path / "s.json", s)
    write_csv(tmp_path / "r.partial.csv", r)
    run_figures({"ideal": {"pd": r}}, tmp_path)


def test_controller_period_holds_the_commands(fmu_path, short):
    cfg = short.replace(simulation__controller_period=5)
    r = simulate(cfg, "fuzzy", "ideal", fmu_path=fmu_path)
    assert r.complete
    u = r["U2_cmd"]
    k = np.arange(len(u))
    assert np.array_equal(u, u[k - k % 5])
    assert not np.array_equal(r["x"][1:6], np.full(5, r["x"][0]))  # the plant still moves every step
    rm, rm1 = r.rmse(), simulate(short, "fuzzy", "ideal", fmu_path=fmu_path).rmse()
    assert all(abs(rm[a] - rm1[a]) / rm1[a] < 0.1 for a in "xyz")


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_simulate_many_builds_the_controllers_once_while_only_seeds_change(fmu_path, monkeypatch,
                                                                          engine):
    """Runs that differ by their seed share the preset's blocks (built once,
    reset by each run), a gain change builds them anew; every row equals
    the same run made alone by ``simulate`` (its own blocks)."""
    import cosim.simulation as simulation
    from cosim.simulation import simulate_many, summary_row
    built = []
    real = simulation.controller_blocks
    monkeypatch.setattr(simulation, "controller_blocks",
                        lambda *a, **k: built.append(a[1]) or real(*a, **k))
    base = default_config().replace(simulation__stop_time=1.0)
    changes = [{"simulation.seed": 1}, {"simulation.seed": 2}, {"presets.pd.kp": 0.5},
               {"simulation.seed": 2}]
    rows = simulate_many(base=base, changes=changes, preset="pd", scenario="disturbed",
                         fmu_path=fmu_path, engine=engine)
    assert built == ["pd", "pd", "pd"]  # seeds 1, 2 share; kp = 0.5; back to the base's
    for row, change in zip(rows, changes):
        alone = summary_row(simulate(base.with_values(change), "pd", "disturbed",
                                     fmu_path=fmu_path, engine=engine, record="summary"))
        assert repr({k: v for k, v in row.items() if k not in ("run", "wall_s")}) == \
            repr({k: v for k, v in alone.items() if k != "wall_s"}), change  # NaN too
    assert rows[1]["rmse_x"] != rows[0]["rmse_x"] and rows[3]["rmse_x"] == rows[1]["rmse_x"]


def test_simulate_many_of_a_policy_preset_builds_no_preset_blocks(fmu_path, tmp_path):
    from cosim.simulation import simulate_many
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "p.npz", W0=rng.normal(0, 0.3, (4, 21)), b0=np.zeros(4),
             W1=rng.normal(0, 0.3, (3, 4)), b1=np.zeros(3), W2=rng.normal(0, 0.2, (3, 3)),
             b2=[0.0, 0.0, -0.5], low=[-0.4, -0.4, 0.0], high=[0.4, 0.4, 50.0])
    base = default_config().replace(simulation__stop_time=0.5, presets__learned__policy=str(
        tmp_path / "p.npz"))
    rows = simulate_many(base=base, changes=[{"simulation.seed": 1}], preset="learned",
                         fmu_path=fmu_path)
    alone = simulate(base, "learned", "ideal", fmu_path=fmu_path, record="summary")
    assert rows[0]["status"] == alone.status and rows[0]["rmse_x"] == alone.rmse()["x"]
