"""The controllers' argument checks that the other tests do not reach, and what
mutation testing found unchecked.

Each bad argument raises a ValueError (or AttributeError) whose message names the
parameter and the value; together with the modules' own tests this runs every
``raise`` of ``controllers/`` (coverage: docs/coverage.md).
"""
from __future__ import annotations

import math

import pytest

from controllers.allocation import Allocation
from controllers.attitude_smc import AttitudeSMC
from controllers.fuzzy import (FastEvaluator, FixedGains, FuzzyGainScheduler, RuleBase,
                               default_rule_bases, evaluate_exact, load_rule_bases)
from controllers.fuzzy.inference import default_rule_base, even_triangles
from controllers.parameters import QuadcopterParameters
from controllers.presets import Preset
from controllers.reference_attitude import ReferenceAttitude
from controllers.reference_derivatives import ReferenceDerivatives
from controllers.surfaces import write_surfaces
from controllers.thrust_hsmc import ThrustHSMC
from tests.controllers.test_attitude_smc import sdot

BAD_TABLES = [
    ({"kp": 3}, r"fuzzy\.kp must be a table, got 3"),
    ({"kp": {"error_range": [0.0, 1.0, 2.0]}}, r"fuzzy\.kp\.error_range must be a pair \[low, high\]"),
    ({"kp": {"error_mf": 3}}, r"fuzzy\.kp\.error_mf must be a table label -> \[a, b, c\]"),
    ({"kp": {"error_mf": {"Z": [-1, 0, 1]}}}, r"fuzzy\.kp\.error_mf needs at least two"),
    ({"kp": {"error_mf": [["N", [-1, -1, 0]], ["Z", [-1, 0, 1], "x"]]}}, r"fuzzy\.kp\.error_mf: bad entry"),
    ({"kp": {"error_mf": [["N", [-1, -1, 0]], ["", [-1, 0, 1]]]}}, r"label must be a non-empty string, got ''"),
    ({"kp": {"error_mf": [["N", [-1, -1, 0]], ["N", [-1, 0, 1]]]}}, r"duplicate label 'N'"),
    ({"kp": {"error_mf": {"N": [-3, -2, -1], "Z": [-1, 0, 1]}}},
     r"fuzzy\.kp\.error_mf\.N = \[-3, -2, -1\] lies outside the range \[-1\.0, 1\.0\]"),
    ({"kp": {"error_rate_mf": {}}}, r"fuzzy\.kp\.error_rate_mf must not be empty"),
    ({"kd": {"output_mf": {}}}, r"fuzzy\.kd\.output_mf must not be empty"),
    (["kp"], r"fuzzy must be a table with keys 'kp' and 'kd', got \['kp'\]"),
]


@pytest.mark.parametrize("table, message", BAD_TABLES)
def test_bad_rule_base_table(table, message):
    with pytest.raises(ValueError, match=message):
        load_rule_bases(table)


def test_a_membership_function_may_sit_on_a_range_end():
    """A set that is a single point at a range end (a degenerate shoulder) is allowed."""
    rb = load_rule_bases({"kp": {"error_mf": {"N": [-1, -1, -1], "Z": [-1, 0, 1],
                                              "P": [0, 1, 1]},
                                 "rules": [["VS", "M", "VL"]] * 5}})["kp"]
    assert rb.evaluate(1.0, 0.0) == pytest.approx(1.3 - 0.125 / 3)


def test_rule_base_and_evaluator_arguments():
    with pytest.raises(ValueError, match="at least two labels are needed, got \\['Z'\\]"):
        even_triangles(-1.0, 1.0, ["Z"])
    kp = default_rule_base("kp")
    with pytest.raises(ValueError, match="name must be a non-empty string, got ''"):
        RuleBase("", kp.error_range, kp.error_rate_range, kp.output_range, kp.error_mfs,
                 kp.error_rate_mfs, kp.output_mfs, kp.rules)
    with pytest.raises(ValueError, match="e and de must have the same size, got 2 and 1"):
        evaluate_exact(kp, [0.0, 0.1], [0.0])
    with pytest.raises(ValueError, match="default rule base name must be 'kp' or 'kd', got 'ki'"):
        default_rule_base("ki")
    with pytest.raises(ValueError, match="rule_bases must be RuleBase instances"):
        FastEvaluator([kp.to_table()])
    with pytest.raises(ValueError, match="grid must be a pair \\(n_e, n_de\\), got 401"):
        FuzzyGainScheduler(grid=401)


def test_an_output_set_without_sloped_edges_gives_its_centroid():
    """One rectangular output set over the whole range (no sloped edge): the
    centroid is the middle of the range wherever a rule fires."""
    rb = load_rule_bases({"kp": {"output_mf": {"ALL": [0.8, 0.8, 1.3, 1.3], "NONE": [0.8, 0.8, 0.8]},
                                 "rules": [["ALL"] * 5] * 5}})["kp"]
    assert rb.evaluate(0.3, -2.0) == pytest.approx(1.05, abs=1e-15)


def test_preset_arguments():
    with pytest.raises(ValueError, match="rotate_by_yaw must be True or False, got 'yes'"):
        Preset("p", "", "fuzzy", None, None, "error_rate", "yes")
    with pytest.raises(ValueError, match="preset 'p': fixed gains need kp and kd, got kp=0.1, kd=None"):
        Preset("p", "", "fixed", 0.1, None, "error_rate", True)


def test_a_bool_is_not_a_number_and_unset_parameters_do_not_exist():
    with pytest.raises(ValueError, match="c_phi must be a finite number, got True"):
        AttitudeSMC(c_phi=True)
    assert ThrustHSMC.K is ThrustHSMC.__dict__["K"]  # read on the class: the descriptor
    half_built = object.__new__(ThrustHSMC)
    with pytest.raises(AttributeError, match="'ThrustHSMC' object has no attribute 'K'"):
        half_built.K


class NotANumber:
    """An input that arithmetic accepts but ``math.isfinite`` cannot judge."""

    def __rsub__(self, other):
        return math.nan

    def __add__(self, other):
        return math.nan


def test_non_finite_inputs_name_the_port_or_the_intermediate_value():
    g = FixedGains(0.1, 0.15)
    with pytest.raises(ValueError, match=r"FixedGains: input vel must be finite, got <"):
        g.step(0.0, 0.0, 0.0, 0.0, NotANumber())
    with pytest.raises(ValueError, match=r"FixedGains: non-finite intermediate value from inputs "
                                         r"\{'ref': 1e\+308, 'ref_dot': 0.0, 'pos': -1e\+308"):
        g.step(0.0, 1e308, 0.0, -1e308, 0.0)


def test_surfaces_grid_and_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="grid must be an integer >= 41, got 40"):
        write_surfaces(tmp_path, grid=40)
    import controllers.surfaces as surfaces

    def broken_dumps(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(surfaces.json, "dumps", broken_dumps)
    with pytest.raises(OSError, match="disk full"):
        write_surfaces(tmp_path / "out", default_rule_bases(), plots=False)
    assert list((tmp_path / "out").iterdir()) == []


# ---- what mutation testing found unchecked (docs/coverage.md) -------------------

BLOCKS = {
    "AttitudeSMC": lambda: AttitudeSMC(),
    "ThrustHSMC": lambda: ThrustHSMC(),
    "ReferenceAttitude": lambda: ReferenceAttitude(),
    "ReferenceDerivatives": lambda: ReferenceDerivatives(1e-3),
    "Allocation": lambda: Allocation(),
    "FixedGains": lambda: FixedGains(0.1, 0.15),
    "FuzzyGainScheduler": lambda: FuzzyGainScheduler(),
}


@pytest.mark.parametrize("name", BLOCKS)
def test_a_non_finite_input_names_the_block_and_the_port(name):
    block = BLOCKS[name]()
    for k, port in enumerate(block.inputs):
        for started in (False, True):  # ReferenceDerivatives checks its first sample apart
            block.reset()
            if started:
                block.step(0.0, *[0.1] * len(block.inputs))
            args = [0.1] * len(block.inputs)
            args[k] = math.nan
            with pytest.raises(ValueError, match=rf"^{name}: input {port} must be finite, got nan$"):
                block.step(0.001, *args)


def test_the_exact_evaluator_names_a_non_finite_input():
    kp = default_rule_base("kp")
    with pytest.raises(ValueError, match=r"fuzzy.kp: input e must be finite, got nan"):
        kp.evaluate(math.nan, 0.0)
    with pytest.raises(ValueError, match=r"fuzzy.kp: input de must be finite, got inf"):
        kp.evaluate(0.0, math.inf)


def rotor_squares_to_U(w, p):
    """Eq. (2) applied to squared rotor speeds (any sign): the U that asks for them."""
    a = p.arm
    return (p.Ct * sum(w), a * p.Ct * (w[0] + w[1] - w[2] - w[3]),
            a * p.Ct * (w[0] - w[1] - w[2] + w[3]), p.Cd * (-w[0] + w[1] - w[2] + w[3]))


@pytest.mark.parametrize("rotor", range(4))
def test_each_rotor_alone_is_limited_and_reported(rotor):
    """One rotor asked below 0 or above Omega_max: that rotor is limited and the
    step is reported saturated (1.0); within 1e-9 of the limit (rounding) it is
    limited without being reported."""
    p = QuadcopterParameters()
    wmax = p.Omega_max ** 2
    for ask, limited, reported in ((-0.1 * wmax, 0.0, 1.0), (1.1 * wmax, p.Omega_max, 1.0),
                                   (-0.5e-9 * wmax, 0.0, 0.0),
                                   ((1 + 0.5e-9) * wmax, p.Omega_max, 0.0)):
        w = [0.5 * wmax] * 4
        w[rotor] = ask
        alloc = Allocation(p)
        *omega, sat = alloc.step(0.0, *rotor_squares_to_U(w, p))
        assert sat == reported and alloc.saturation_count == int(reported), (rotor, ask)
        assert omega[rotor] == pytest.approx(limited, abs=1e-6)
        others = [o for i, o in enumerate(omega) if i != rotor]
        assert others == pytest.approx([math.sqrt(0.5 * wmax)] * 3, rel=1e-9)


def test_eq15_with_three_different_inertias():
    """With Ix, Iy, Iz all different every gyroscopic term f_a of eq. (11)-(13)
    matters (with Ix = Iy, the default, f_psi is 0)."""
    p = QuadcopterParameters(Ix=0.002, Iy=0.0015, Iz=0.005)
    block = AttitudeSMC(p)
    state = (0.1, -0.2, 0.3, 4.0, -3.0, 2.0)
    refs = (0.05, 0.2, 3.0, -0.1, 0.1, -1.0, 0.5, 0.0, 0.0)
    for k, (s, s_dot) in enumerate(sdot(block, p, state, refs)):
        K = (block.K_phi, block.K_theta, block.K_psi)[k]
        assert s_dot == pytest.approx(-s - K * max(-1.0, min(1.0, s)), abs=1e-9)


@pytest.mark.parametrize("theta_offset, U1", [(1e-3, 0.0), (-1e-3, 50.0)])
def test_the_thrust_guard_keeps_the_sign_of_the_denominator(theta_offset, U1):
    """At psi = atan(-lambda1) and phi = 0 the b_x and b_y terms cancel, so the
    denominator of eq. (23)-(27) is b_z = cos(theta) / m: just past 90 degrees it
    is small and negative, and the guard replaces it by -denominator_min (U1 < 0,
    limited to 0), just before 90 degrees by +denominator_min (U1 limited to 50 N)."""
    block = ThrustHSMC()
    theta = math.pi / 2 + theta_offset
    assert 0 < abs(math.cos(theta) / 1.5) < block.denominator_min
    out = block.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, theta, math.atan(-0.05),
                     *[0.0] * 9)
    assert out[0] == U1 and out[2] == 1.0 and block.guard_count == 1
