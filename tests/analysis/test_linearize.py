"""Tests of the linearisation report (cosim/analysis/: linear_plant.py,
linear_controllers.py, linear_loops.py, describing_functions.py, linearize.py, report.py): the FMU's Jacobians against eq. (4), the SMC's design
poles, sampling limits against closed-form results and a real co-simulation,
describing functions, the gain map, the CLI and the JSON structure."""
from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cosim.config import config_from_dict, default_config
from cosim.analysis.describing_functions import SatLoop, describing_function_check
from cosim.analysis.linear_controllers import block_jacobian, linearize_controllers
from cosim.analysis.linear_loops import INNER_LOOPS, derivative_filter, inner_loop, position_loop
from cosim.analysis.linear_plant import GENERALIZED, INPUTS, ModelExchangePlant, OUTPUTS, OperatingPoint, analytic_jacobian, hover_point, hover_rotor_speed, mixer_jacobian
from cosim.signals import STATES
from cosim.analysis.linearize import (SCHEMA, analyse, controller_blocks_for,
                                      operating_point_from_run)
from cosim.analysis.report import _public, validate_report
from cosim.results.files import _jsonable

TOL = 1e-6

HOVER_CFG = {"trajectory": {"kind": "hover", "hover": {"position": [0.0, 0.0, 0.0], "yaw": 0.0}},
             "simulation": {"stop_time": 1.0, "step": 1e-3}}


@pytest.fixture(scope="module")
def me_plant():
    from fmu import build_fmu
    with ModelExchangePlant(build_fmu()) as mp:
        yield mp


@pytest.fixture(scope="module")
def hover_lin(me_plant):
    return me_plant.linearize(hover_point(me_plant.parameters, psi=0.5))


@pytest.fixture(scope="module")
def default_blocks():
    return controller_blocks_for(default_config(), "fuzzy")


# ---------------------------------------------------------------- plant

def test_hover_A_B_equal_analytic_jacobian(me_plant, hover_lin):
    p = me_plant.parameters
    pt = hover_lin.point
    A, B, B_U = analytic_jacobian(p, pt.x, pt.omega, pt.dU)
    np.testing.assert_allclose(hover_lin.A, A, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(hover_lin.B, B, rtol=TOL, atol=TOL)
    # an equilibrium: x' = 0
    assert np.max(np.abs(hover_lin.x_dot)) < 1e-12
    # hover at psi = 0.5: the tilt couplings are g (cos psi, sin psi)
    g = p["g"]
    assert hover_lin.A[6, 4] == pytest.approx(g * math.cos(0.5), rel=1e-12)
    assert hover_lin.A[6, 3] == pytest.approx(g * math.sin(0.5), rel=1e-12)
    assert hover_lin.A[7, 3] == pytest.approx(-g * math.cos(0.5), rel=1e-12)


def test_directional_derivatives_equal_finite_differences_at_hover(hover_lin):
    for exact, fd in ((hover_lin.A, hover_lin.A_fd), (hover_lin.B, hover_lin.B_fd),
                      (hover_lin.C, hover_lin.C_fd), (hover_lin.D, hover_lin.D_fd)):
        np.testing.assert_allclose(exact, fd, rtol=TOL, atol=TOL)
    assert hover_lin.max_fd_deviation < TOL


_angle = st.floats(-1.2, 1.2)
_pos = st.floats(-5.0, 5.0)
_rate = st.floats(-3.0, 3.0)


@settings(max_examples=25, deadline=None)
@given(x=st.tuples(*([_pos] * 3 + [_angle] * 3 + [_rate] * 6)),
       omega=st.tuples(*[st.floats(50.0, 860.0)] * 4),
       dU=st.tuples(st.floats(-2, 2), *[st.floats(-0.05, 0.05)] * 3))
def test_random_points_A_B_equal_analytic_and_finite_differences(me_plant, x, omega, dU):
    pt = OperatingPoint(x=np.array(x), omega=np.array(omega), dU=np.array(dU), label="random")
    lin = me_plant.linearize(pt)
    A, B, _ = analytic_jacobian(me_plant.parameters, pt.x, pt.omega, pt.dU)
    np.testing.assert_allclose(lin.A, A, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lin.B, B, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lin.A, lin.A_fd, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lin.B, lin.B_fd, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lin.D, lin.D_fd, rtol=TOL, atol=TOL)


def test_outputs_and_named_systems(me_plant, hover_lin, default_blocks):
    # C: the twelve states pass through; D: the applied U react to Omega (mixer) and dU (1)
    np.testing.assert_allclose(hover_lin.C[:12], np.eye(12), atol=1e-12)
    np.testing.assert_allclose(hover_lin.C[12:], 0.0, atol=1e-12)
    np.testing.assert_allclose(hover_lin.D[12:, :4],
                               mixer_jacobian(me_plant.parameters, hover_lin.point.omega),
                               rtol=TOL, atol=TOL)
    np.testing.assert_allclose(hover_lin.D[12:, 4:], np.eye(4), atol=1e-12)
    sys = hover_lin.ss()
    assert isinstance(sys, control.StateSpace)
    assert sys.state_labels == list(STATES)
    assert sys.input_labels == list(INPUTS)
    assert sys.output_labels == list(OUTPUTS)
    ctrl = linearize_controllers(default_blocks, hover_lin.point)
    sysU = hover_lin.ss_generalized(ctrl.J_alloc)
    assert sysU.input_labels == list(GENERALIZED)
    # through the allocation block's Jacobian, the rotor inputs act as the dU inputs
    np.testing.assert_allclose(sysU.B, hover_lin.B[:, 4:], rtol=1e-6, atol=1e-6)
    # the allocation inverts the mixer at hover
    np.testing.assert_allclose(ctrl.Omega0, hover_rotor_speed(me_plant.parameters), rtol=1e-12)


# ---------------------------------------------------------------- inner loops

def _design(name, smc, hs):
    return {"roll": (smc.c_phi, 1 + smc.K_phi), "pitch": (smc.c_theta, 1 + smc.K_theta),
            "yaw": (smc.c_psi, 1 + smc.K_psi), "altitude": (hs.c_z, hs.K + hs.eta)}[name]


@pytest.mark.parametrize("name", list(INNER_LOOPS))
def test_inner_loop_poles_where_the_smc_design_puts_them(hover_lin, default_blocks, name):
    ctrl = linearize_controllers(default_blocks, hover_lin.point)
    poles = inner_loop(name, hover_lin, ctrl).poles()
    a, b = _design(name, default_blocks["attitude_smc"], default_blocks["thrust_hsmc"])
    np.testing.assert_allclose(sorted(poles.real), sorted([-a, -b]), atol=TOL)
    np.testing.assert_allclose(poles.imag, 0.0, atol=TOL)
    expected = {"roll": (-3.5, -1.4), "pitch": (-3.5, -1.4), "yaw": (-0.5, -1.2),
                "altitude": (-1.0, -0.59)}[name]
    np.testing.assert_allclose(sorted(poles.real), sorted(expected), atol=TOL)


@pytest.mark.parametrize("name", ["roll", "yaw", "altitude"])
def test_sampling_limit_matches_jury_criterion(hover_lin, default_blocks, name):
    """ZOH double integrator with u = -kp e - kd e': stable iff
    T < min(2 / kd, 2 kd / kp) (Jury); kp, kd from the design."""
    ctrl = linearize_controllers(default_blocks, hover_lin.point)
    loop = inner_loop(name, hover_lin, ctrl)
    a, b = _design(name, default_blocks["attitude_smc"], default_blocks["thrust_hsmc"])
    kp, kd = a * b, a + b
    assert loop.max_stable_step() == pytest.approx(min(2 / kd, 2 * kd / kp), rel=1e-5)


def test_discrete_filter_model_matches_the_block(default_blocks):
    """The sampled position loop uses this model of ReferenceDerivatives."""
    from controllers.reference_derivatives import ReferenceDerivatives
    T = 0.02
    blk = ReferenceDerivatives(T, omega_f=default_blocks["reference_derivatives"].omega_f)
    F, G, C, D = derivative_filter(blk.omega_f, T)
    rng = np.random.default_rng(3)
    u = np.concatenate([[0.0], rng.normal(size=60)])
    w = np.zeros(2)
    for k, uk in enumerate(u):
        y = blk.step(k * T, uk, 0.0)
        model = C @ w + D * uk
        np.testing.assert_allclose([y[0], y[1]], model, rtol=1e-9, atol=1e-9)
        w = F @ w + G * uk


# ---------------------------------------------------------------- report at defaults

@pytest.fixture(scope="module")
def default_report():
    return analyse(default_config(), grid_n=11, extended_n=5)


def test_report_structure_and_default_numbers(default_report):
    r = default_report
    assert r["plant"]["checks"]["max_rel_deviation_finite_differences"] < TOL
    for name in INNER_LOOPS:  # the paper's (altitude_adaptive: tests/analysis/test_adaptive_loop.py)
        rep = r["inner_loops"][name]
        # continuous loops: infinite gain margin, phase margin ~ 77-79 deg
        assert rep["margins"]["gain"] == math.inf
        assert 70 < rep["margins"]["phase_deg"] < 85
        # damping from control.damp equals ours
        assert sorted(rep["control_damp"]["zeta"]) == pytest.approx(
            sorted(d["zeta"] for d in rep["damping"]))
        assert r["sampling"][name]["spectral_radius_at_step"] < 1
    # saturations: no limit cycle predicted, continuous or at the 1 ms step
    for name, rep in r["saturation"].items():
        assert rep["continuous"]["limit_cycle_predicted"] is False, name
        assert rep["discrete"]["limit_cycle_predicted"] is False, name
        assert rep["continuous"]["python_control_intersections"] == []
    g = r["outer_loop"]["grid"]
    assert len(g["kp"]) == 11 and len(g["kd"]) == 11
    assert g["kp"][0] == 0.8 and g["kp"][-1] == 1.3 and g["kd"][0] == 0.3 and g["kd"][-1] == 0.8
    assert g["all_stable"]
    assert r["outer_loop"]["points"]["pd"]["max_real_pole"] < 0
    assert r["sampling"]["limiting_loop"] == "position_fuzzy"
    # the whole closed loop (16 states) is limited by exactly that loop
    cl = r["closed_loop"]
    assert len(cl["poles"]) == 16 and cl["max_real_pole"] < 0
    assert cl["max_stable_step_s"] == pytest.approx(r["sampling"]["limiting_step_s"], rel=1e-5)
    # the position fix's latency and hold ([sensors]) take phase margin (test_estimator_delay.py)
    ed = r["estimator_delay"]
    assert ed["latency_s"] == 0.05 and ed["fix_period_s"] == pytest.approx(0.05)
    assert 0 == ed["margins"]["none"]["phase_taken_deg"] < ed["margins"]["latency"][
        "phase_taken_deg"] < ed["margins"]["latency_and_hold"]["phase_taken_deg"]


def test_outer_grid_point_equals_direct_loop(hover_lin, default_blocks, default_report):
    g = default_report["outer_loop"]["grid"]
    ctrl = linearize_controllers(default_blocks, default_report_point(default_report))
    i, j = 4, 7
    loop = position_loop(hover_lin, ctrl, default_blocks["reference_attitude"],
                         default_blocks["reference_derivatives"].omega_f, g["kp"][j], g["kd"][i],
                         hover_lin.point)
    assert np.max(loop.poles().real) == pytest.approx(g["max_real_pole"][i][j], abs=1e-9)


def default_report_point(report):
    op = report["operating_point"]
    x = np.array([op["state"][s] for s in STATES])
    om = np.array([op["inputs"][f"Omega{i}"] for i in range(1, 5)])
    return OperatingPoint(x=x, omega=om)


def test_frozen_gain_map_responds_to_the_gains(hover_lin, default_blocks):
    """A larger Kd with yaw rotation: x and y decouple, so every pole is
    double; Kp = 0 leaves a pole at the origin (no position feedback)."""
    ctrl = linearize_controllers(default_blocks, hover_lin.point)
    ra = default_blocks["reference_attitude"]
    wf = default_blocks["reference_derivatives"].omega_f
    p = position_loop(hover_lin, ctrl, ra, wf, 1.0, 0.5, hover_lin.point).poles()
    assert len(p) == 12
    # each pole appears twice (x and y axes identical after the yaw rotation)
    for q in p:
        assert np.sum(np.abs(p - q) < 1e-5) >= 2
    p0 = position_loop(hover_lin, ctrl, ra, wf, 0.0, 0.5, hover_lin.point).poles()
    assert np.min(np.abs(p0)) < 1e-8


# ---------------------------------------------------------------- describing functions

def test_describing_function_finds_python_controls_documented_limit_cycle():
    H = control.ss(control.tf([8], [1, 2, 2, 1]))
    sl = SatLoop(name="example", nonlinearity="sat", A=H.A, B=H.B, G0=np.zeros((1, H.nstates)),
                 k=np.ones((1, 1)), S=-H.C, limit=1.0)
    res = describing_function_check(sl)
    assert res["limit_cycle_predicted"]
    (hit,) = res["intersections"]
    assert hit["amplitude"] == pytest.approx(3.3438, rel=2e-3)
    assert hit["frequency_rad_s"] == pytest.approx(math.sqrt(2), rel=2e-3)


def test_sat_split_comes_from_the_block(hover_lin, default_blocks):
    """k_sat of the roll loop is -K_phi (the K sat(s) term of eq. 11)."""
    from cosim.analysis.describing_functions import smc_sat_loop
    ctrl = linearize_controllers(default_blocks, hover_lin.point)
    loop = inner_loop("roll", hover_lin, ctrl)
    sl = smc_sat_loop(loop, default_blocks, hover_lin.point, ctrl.refs, "s_phi")
    Ix = default_blocks["attitude_smc"].params.Ix
    assert sl.k[0, 0] == pytest.approx(-default_blocks["attitude_smc"].K_phi * Ix, rel=1e-6)
    # H = -S (sI - A - B G0)^-1 B k = K / (s + 1) on the nominal model
    H = sl.H()
    for w in (0.1, 1.0, 10.0):
        assert complex(H(1j * w)) == pytest.approx(0.4 / (1j * w + 1), rel=1e-6)


# ---------------------------------------------------------------- the co-simulation

def test_sampling_limit_is_real_in_a_cosimulation():
    """The whole closed loop of the fuzzy preset (fuzzy gains frozen at
    hover) loses stability at the step limit of its position loop (the
    limiting loop, about 0.13 s at the defaults); a hover co-simulation
    through the master at 0.9x that step stays bounded and at 1.3x diverges."""
    from cosim.simulation import simulate
    r = analyse(config_from_dict(HOVER_CFG), grid_n=2, extended_n=2)
    s = r["sampling"]
    T_lim = r["closed_loop"]["max_stable_step_s"]
    assert T_lim == pytest.approx(s["limiting_step_s"], rel=1e-5)
    assert s["limiting_loop"] == "position_fuzzy"
    assert 0.05 < T_lim < 0.5
    for factor, bounded in ((0.9, True), (1.3, False)):
        T = factor * T_lim
        n = 100
        cfg = config_from_dict({**HOVER_CFG, "simulation": {"stop_time": n * T, "step": T}})
        res = simulate(cfg, preset="fuzzy", scenario="ideal", engine="python")  # 100 steps:
        phi = np.abs(res["phi"])  # the master itself, no loop of its own to compile
        tail = float(np.max(phi[-20:])) if len(phi) >= 20 else math.inf
        if bounded:
            assert res.complete
            assert tail < 0.01, f"T = {T:.4g} s ({factor} x limit): |phi| tail {tail:.3g}"
        else:
            assert (not res.complete) or tail > 1.0, \
                f"T = {T:.4g} s ({factor} x limit) did not diverge: |phi| tail {tail:.3g}"


def test_operating_point_from_a_recorded_run(tmp_path, me_plant, default_blocks):
    from cosim.results import write_csv
    from cosim.simulation import simulate
    cfg = config_from_dict({"simulation": {"stop_time": 2.0, "step": 1e-3}})
    res = simulate(cfg, preset="fuzzy", scenario="disturbed")
    path = write_csv(tmp_path / "run.csv", res)
    pt, refs = operating_point_from_run(path, 1.5, me_plant.parameters)
    k = int(np.argmin(np.abs(res["time"] - 1.5)))
    assert pt.x[0] == res["x"][k] and refs["x_ref"] == pytest.approx(res["x_ref"][k])
    lin = me_plant.linearize(pt)
    A, B, _ = analytic_jacobian(me_plant.parameters, pt.x, pt.omega, pt.dU)
    np.testing.assert_allclose(lin.A, A, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lin.B, B, rtol=TOL, atol=TOL)
    ctrl = linearize_controllers(default_blocks, pt, refs)
    assert ctrl.K_U.shape == (4, 12)
    # the whole report at that point: the SMC cancels f, so the attitude poles stay put
    rep = analyse(cfg, point=pt, refs=refs, grid_n=2, extended_n=2)
    assert validate_report(json.loads(json.dumps(_jsonable(_public(rep))))) == []
    assert "run.csv at t = 1.5 s" in rep["operating_point"]["label"]
    roll = sorted(p[0] for p in rep["inner_loops"]["roll"]["poles"])
    assert roll == pytest.approx([-3.5, -1.4], abs=TOL)
    # a file without the needed columns is refused with exit status 2
    bad = tmp_path / "bad.csv"
    bad.write_text("time [s],x [m]\n0,0\n", encoding="utf-8")
    assert _cli(["--run", str(bad), "--out", str(tmp_path / "o")]) == 2


def test_time_outside_the_recorded_run_is_refused(tmp_path, capsys):
    from cosim.checks import ConfigError
    from cosim.results import write_csv
    from cosim.simulation import simulate
    cfg = config_from_dict({"simulation": {"stop_time": 0.2, "step": 1e-3}})
    path = write_csv(tmp_path / "run.csv", simulate(cfg, preset="pd", scenario="ideal"))
    from cosim.scenario import controller_parameters
    params = dataclasses.asdict(controller_parameters(cfg))
    for t in (99.0, -1.0, 0.2 + 1.5e-3):
        with pytest.raises(ConfigError) as info:
            operating_point_from_run(path, t, params)
        assert info.value.key == "--time"
        assert "covers t = 0 .. 0.2 s" in str(info.value)
    # within one step of the ends: the nearest row
    assert "t = 0.2 s" in operating_point_from_run(path, 0.2 + 0.5e-3, params)[0].label
    assert "t = 0 s" in operating_point_from_run(path, -0.5e-3, params)[0].label
    assert "t = 0.2 s" in operating_point_from_run(path, math.inf, params)[0].label
    capsys.readouterr()
    assert _cli(["--run", str(path), "--time", "99", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "'--time'" in err and "0 .. 0.2 s" in err and "99" in err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- CLI, config, JSON

def _cli(argv):
    from cosim.commands.cli import main
    return main(["linearize", *argv])


def test_cli_gain_change_moves_the_reported_poles(tmp_path):
    """Poles, design, sampling limit and the JSON all follow the configuration."""
    cfg = tmp_path / "gains.toml"
    cfg.write_text("[controller.attitude]\nc_phi = 2.0\nK_phi = 0.9\n"
                   "[controller.thrust]\nc_z = 2.0\nK = 0.5\n[sensors]\nposition_latency = 0.1\n",
                   encoding="utf-8")
    out = tmp_path / "rep"
    assert _cli(["--config", str(cfg), "--out", str(out), "--grid", "3"]) == 0
    data = json.loads((out / "linearization.json").read_text(encoding="utf-8"))
    assert validate_report(data) == []
    assert data["schema"] == SCHEMA
    roll = sorted(p[0] for p in data["inner_loops"]["roll"]["poles"])
    assert roll == pytest.approx([-2.0, -1.9], abs=TOL)          # -c, -(1 + K)
    pitch = sorted(p[0] for p in data["inner_loops"]["pitch"]["poles"])
    assert pitch == pytest.approx([-3.5, -1.4], abs=TOL)         # unchanged
    alt = sorted(p[0] for p in data["inner_loops"]["altitude"]["poles"])
    assert alt == pytest.approx([-2.0, -0.75], abs=TOL)          # -c_z, -(K + eta)
    kd = 2.0 + 1.9
    assert data["sampling"]["roll"]["max_stable_step_s"] == pytest.approx(
        min(2 / kd, 2 * kd / (2.0 * 1.9)), rel=1e-5)
    md = (out / "linearization.md").read_text(encoding="utf-8")
    assert "| roll | -1.9, -2 |" in md
    assert data["estimator_delay"]["latency_s"] == 0.1 and "| the fix's latency, 100 ms |" in md
    for f in data["figures"]:
        assert (out / f).stat().st_size > 1000
    assert not list(tmp_path.glob("rep.tmp-*"))
    # an existing folder is never overwritten silently
    assert _cli(["--config", str(cfg), "--out", str(out), "--grid", "3"]) == 2


def test_cli_bad_config_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller.attitude]\nc_phi = -1.0\n", encoding="utf-8")
    assert _cli(["--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "c_phi" in capsys.readouterr().err
    assert _cli(["--config", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_validate_report_rejects_broken_documents(default_report):
    doc = json.loads(json.dumps(_jsonable(_public(default_report))))
    assert validate_report(doc) == []
    broken = json.loads(json.dumps(doc))
    del broken["inner_loops"]["yaw"]["margins"]["phase_deg"]
    broken["plant"]["A"] = broken["plant"]["A"][:-1]
    broken["sampling"]["roll"].pop("max_stable_step_s")
    broken["outer_loop"]["grid"]["max_real_pole"][0] = [0.0]
    del broken["estimator_delay"]["margins"]["latency"]
    problems = validate_report(broken)
    assert any("estimator_delay.margins.latency" in p for p in problems)
    assert any("yaw.margins.phase_deg" in p for p in problems)
    assert any("plant.A" in p for p in problems)
    assert any("sampling.roll" in p for p in problems)
    assert any("max_real_pole" in p for p in problems)
    # infinite values are stored as null and accepted
    assert doc["inner_loops"]["roll"]["margins"]["gain"] is None


def test_block_jacobian_is_exact_on_the_linear_smc(default_blocks):
    smc = default_blocks["attitude_smc"]
    args = {n: 0.0 for n in smc.inputs}
    _, J = block_jacobian(smc, args)
    Ix, c, K = smc.params.Ix, smc.c_phi, smc.K_phi
    assert J["U2"]["phi"] == pytest.approx(-Ix * c * (1 + K), rel=1e-9)
    assert J["U2"]["phi_dot"] == pytest.approx(-Ix * (c + 1 + K), rel=1e-9)
    assert J["U2"]["phi_ref_ddot"] == pytest.approx(Ix, rel=1e-9)
    assert dataclasses.is_dataclass(smc.params)


def test_sampled_model_reproduces_the_master_schedule():
    """The ZOH model without extra delay (what the report uses) follows a
    real co-simulation step by step; a model with one more step of delay
    does not. Position loop of `fixed_mid` (fixed gains), hover, yaw 0,
    T = 50 ms, all states starting at 0.01."""
    from controllers.reference_derivatives import discretize
    from cosim.analysis.linear_controllers import IDX
    from cosim.analysis.linear_loops import HORIZONTAL_STATES, reference_attitude_rows
    from cosim.simulation import simulate
    from fmu import build_fmu
    T, n = 0.05, 60
    cfg = config_from_dict({**HOVER_CFG, "simulation": {"stop_time": n * T, "step": T}})
    res = simulate(cfg, preset="fixed_mid", scenario="ideal")
    with ModelExchangePlant(build_fmu()) as mp:
        pt = hover_point(mp.parameters, psi=0.0)
        lin = mp.linearize(pt)
    blocks = controller_blocks_for(cfg, "fixed_mid")
    ctrl = linearize_controllers(blocks, pt)
    wf = blocks["reference_derivatives"].omega_f
    kp, kd = blocks["scheduler_x"].kp, blocks["scheduler_x"].kd
    loop = position_loop(lin, ctrl, blocks["reference_attitude"], wf, kp, kd, pt)
    R = reference_attitude_rows(blocks["reference_attitude"], pt, ctrl.refs, kp, kd, kp, kd)
    x0 = np.full(len(HORIZONTAL_STATES), 0.01)
    r0 = R[:, [IDX[s] for s in HORIZONTAL_STATES]] @ x0
    Gb = discretize(wf, T)[2]
    # ReferenceDerivatives starts at x1 = u0, x2 = 0; standard-form state x - Gb u
    w0 = np.concatenate([np.array([r, 0.0]) - Gb * r for r in r0])
    sim = res["phi"][:n + 1]
    err = {}
    for delay in (0, 1):
        M = loop.discrete_matrix(T, delay)
        z = np.zeros(M.shape[0])
        z[:len(x0)] = x0
        z[-4:] = w0
        traj = [z[2]]
        for _ in range(n):
            z = M @ z
            traj.append(z[2])
        err[delay] = float(np.max(np.abs(np.array(traj) - sim)))
    amp = float(np.max(np.abs(sim)))
    assert err[0] < 0.02 * amp, err      # second-order (nonlinear) terms only
    assert err[1] > 0.2 * amp, err       # one more step of delay is clearly wrong


def test_the_fmi3_fmu_linearizes_like_the_fmi2_one(me_plant, hover_lin):
    """ModelExchangePlant on the FMI 3.0 FMU: its own directional derivatives
    (not the finite-difference fallback), every matrix equal to FMI 2.0's."""
    from fmu import build_fmu
    with ModelExchangePlant(build_fmu(fmi_version=3)) as mp:
        assert mp.directional_derivatives and me_plant.directional_derivatives
        lin = mp.linearize(hover_point(mp.parameters, psi=0.5))
    for name in ("A", "B", "C", "D", "A_fd", "B_fd", "C_fd", "D_fd", "x_dot", "y"):
        assert np.array_equal(getattr(lin, name), getattr(hover_lin, name)), name


def test_the_report_covers_the_adaptive_altitude_loop(default_report):
    """Issue 13: the loop of the adaptive thrust law (tests/analysis/test_adaptive_loop.py
    checks its numbers) is in the report: poles, design, margins, sampling."""
    rep = default_report["inner_loops"]["altitude_adaptive"]
    assert len(rep["poles"]) == 4 and max(p[0] for p in rep["poles"]) < 0
    np.testing.assert_allclose(sorted(map(tuple, rep["poles"])),
                               sorted(map(tuple, rep["design_poles"])), rtol=0, atol=1e-5)
    assert rep["law"]["preset"] == "fuzzy_adaptive" and rep["law_states"] == ["S3m", "m_hat"]
    assert 0 < rep["margins"]["gain_by_scaling"]["lower"] < 1 < 40 < rep["margins"]["phase_deg"]
    s = default_report["sampling"]["altitude_adaptive"]
    assert s["spectral_radius_at_step"] < 1 and s["max_stable_step_s"] > 0.13
    doc = json.loads(json.dumps(_jsonable(_public(default_report))))
    broken = json.loads(json.dumps(doc))
    del broken["sampling"]["altitude_adaptive"]
    assert validate_report(doc) == [] and any("sampling.altitude_adaptive" in p
                                              for p in validate_report(broken))
