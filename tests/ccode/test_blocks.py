"""The C of every law block equals the Python law bit for bit: on the inputs
the Python master fed it in every preset and scenario (outputs and state at
every step), and on a non-finite input (the same NonFiniteInput status and
state); the source blocks of every kind on a time grid; every law compiles
without a warning in double and in float."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from controllers.block import LawBlock, NonFiniteInput
from controllers.policy import MLPPolicy, PolicyObservation
from controllers.fuzzy.blocks import FuzzyGainScheduler
from cosim.ccode.build import BlockLibrary
from cosim.ccode.ssp import UnitDelay, ZeroStart
from cosim.gym.diagram import Setpoints
from cosim.sources.noise import MeasurementNoise
from cosim.sources.trajectories import FigureEight, Hover, Spiral, Square
from tests.ccode.recording import instance_key


def bits(a) -> np.ndarray:
    """The IEEE bits of an array of doubles (0.0 and -0.0 differ, NaNs compare)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_every_block_of_every_run_is_bit_identical(runs, distinct, library):
    names = {instance_key(b): n for n, b in distinct.items()}
    checked = set()
    for (preset, scenario), recs in runs.items():
        for block_name, rec in recs.items():
            t, x, y, s = rec.arrays()
            name = names[instance_key(rec.block)]
            done, out, states = library.run(name, t, x)
            where = f"{preset}/{scenario}/{block_name}"
            assert done == len(t) > 0, where
            np.testing.assert_array_equal(bits(out), bits(y), err_msg=where)
            np.testing.assert_array_equal(bits(states), bits(s), err_msg=where)
            checked.add(type(rec.block).__name__)
    assert checked >= {"FuzzyGainScheduler", "FixedGains", "ReferenceAttitude",
                       "ReferenceDerivatives", "AttitudeSMC", "ThrustHSMC",
                       "AdaptiveThrustHSMC", "Allocation", "Spiral", "NoDisturbance",
                       "Disturbance", "MeasurementNoise", "Wind", "PayloadSchedule"}


def test_a_non_finite_input_gives_the_same_status_and_state(runs, distinct, library):
    names = {instance_key(b): n for n, b in distinct.items()}
    raised = set()
    for recs in (runs[("fuzzy_adaptive", "realistic")], runs[("pd", "disturbed")]):
        for rec in recs.values():
            b = rec.block
            t, x, _, s = rec.arrays()
            k = len(t) // 2
            before = s[k - 1] if b.state else []
            for i in range(len(b.inputs)):
                inputs = list(x[k])
                inputs[i] = math.nan
                state = list(before)
                try:
                    expected = b.law(b.constants, state, t[k], *inputs)
                except NonFiniteInput:
                    expected = None
                status, out, c_state = library.step(names[instance_key(b)], before, t[k], inputs)
                assert status == (1 if expected is None else 0), (type(b).__name__, i)
                np.testing.assert_array_equal(bits(c_state), bits(state))
                if expected is None:
                    raised.add(type(b).__name__)
                else:
                    np.testing.assert_array_equal(bits(out), bits(expected))
    assert raised >= {"FuzzyGainScheduler", "ReferenceAttitude", "ReferenceDerivatives",
                      "AttitudeSMC", "ThrustHSMC", "AdaptiveThrustHSMC", "Allocation",
                      "FixedGains"}


SOURCES = {"spiral": Spiral(radius=2.0, phase=0.3), "eight": FigureEight(rise_time=2.0),
           "square": Square(segment_time=1.5), "hover": Hover((1.0, -2.0, 3.0), 0.25)}


def test_every_trajectory_kind_is_bit_identical():
    lib = BlockLibrary(SOURCES)
    t = np.concatenate([[-1.0, 0.0], np.linspace(1e-3, 14.0, 997), [4.5, 6.0]])
    for name, b in SOURCES.items():
        expected = np.array([b.step(float(ti)) for ti in t])
        done, out, _ = lib.run(name, t, np.zeros((len(t), 0)))
        assert done == len(t)
        np.testing.assert_array_equal(bits(out), bits(expected), err_msg=name)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_every_law_compiles_without_a_warning(distinct, precision):
    """-Wall -Wextra -Wconversion -pedantic -Werror (BlockLibrary's flags); the
    fuzzy scheduler on a small grid (the same law, small tables)."""
    small = {n: b for n, b in distinct.items() if not isinstance(b, FuzzyGainScheduler)}
    with warnings.catch_warnings():  # a coarse table: "use a finer grid"
        warnings.simplefilter("ignore", RuntimeWarning)
        small["fuzzy"] = FuzzyGainScheduler(grid=(9, 9))
    small["no_noise"] = MeasurementNoise(enabled=False)
    small["delay"], small["zero_start"] = UnitDelay(), ZeroStart()  # the SSP twin's blocks
    small["setpoints"], small["mlp"] = Setpoints(), MLPPolicy(_tiny_mlp())  # cosim.gym's
    small["observation"] = PolicyObservation()
    lib = BlockLibrary({**small, **SOURCES}, precision)
    laws = {b.law.__name__ for b in [*small.values(), *SOURCES.values()]}
    assert laws == every_law() | {"measurement_noise", "no_noise"}
    assert f"typedef {precision} qc_real;" in lib.source
    assert ("sinf(" in lib.source) == (precision == "float")
    status, out, _ = lib.step("hover", [], 0.0, [])
    assert status == 0 and list(out[:3]) == [1.0, -2.0, 3.0]


def _tiny_mlp() -> dict:
    rng = np.random.default_rng(0)
    return {"W0": rng.normal(0, 0.5, (3, 21)), "b0": rng.normal(0, 0.1, 3),
            "W1": rng.normal(0, 0.5, (2, 3)), "b1": rng.normal(0, 0.1, 2),
            "W2": rng.normal(0, 0.5, (3, 2)), "b2": rng.normal(0, 0.1, 3),
            "low": [-0.5, -0.5, 0.0], "high": [0.5, 0.5, 50.0]}


def test_the_policy_laws_in_c_equal_python():
    """cosim.gym's set points, the MLP policy and its observation (no
    paper preset runs them): C against the Python law bit for bit on random
    inputs."""
    blocks = {"setpoints": Setpoints(), "mlp": MLPPolicy(_tiny_mlp()),
              "observation": PolicyObservation()}
    lib = BlockLibrary(blocks)
    x = np.random.default_rng(2).normal(0, 1, (40, 21))
    t = np.arange(40) * 1e-3
    for name, inputs in (("setpoints", x[:, :0]), ("mlp", x), ("observation", x[:, :12])):
        b = blocks[name]
        expected = [b.step(ti, *row) for ti, row in zip(t, inputs)]
        done, out, states = lib.run(name, t, inputs)
        assert done == len(t)
        np.testing.assert_array_equal(bits(out), bits(expected), err_msg=name)
        np.testing.assert_array_equal(bits(states[-1]), bits(b.state), err_msg=name)


def every_law() -> set[str]:
    """The laws of every LawBlock class of the project (a class's ``law``)."""
    found, todo = set(), [LawBlock]
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if isinstance(cls.__dict__.get("law"), staticmethod) and cls.__module__.split(".")[0] in (
                "controllers", "cosim"):
            found.add(cls.__dict__["law"].__func__.__name__)
    return found
