"""The fuzzy rule tables against the paper's Tables 1 and 2, typed in again here.

Nothing of ``controllers.fuzzy``'s tables is imported: the tables below are the
paper's text ("De/e" header: rows are the error-rate label, columns the error
label), and the membership functions are docs/deviations.md's assumption (five evenly
spaced triangles per input and output, shoulders at the range ends; ranges from
the paper's text: e in [-1, 1], e' in [-10, 10], Kp in [0.8, 1.3], Kd in
[0.3, 0.8]).

At the peak of an error label and an error-rate label every other input grade is
0, so exactly one rule fires, with grade 1, and the centroid is that of the rule's
output set: the block's output at the 25 peaks reads the table back, entry by
entry. Between the peaks four rules fire at 1/2; there scikit-fuzzy, built from
the typed-in tables, is the reference.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.peers import equations as peer
from controllers.fuzzy import FuzzyGainScheduler, default_rule_bases
from tests.controllers.fuzzy.test_inference import skfuzzy_system

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # scikit-fuzzy 0.5

PAPER_TABLE_1_KP = """
De/e  NB  NS  Z   PS  PB
NB    VL  VL  L   M   S
NS    VL  L   M   S   M
Z     L   M   VS  M   L
PS    M   S   M   L   VL
PB    S   M   L   VL  VL
"""
PAPER_TABLE_2_KD = """
De/e  NB  NS  Z   PS  PB
NB    VL  L   M   L   VL
NS    L   M   S   M   L
Z     M   S   VS  S   M
PS    L   M   S   M   L
PB    VL  L   M   L   VL
"""
INPUT = ("NB", "NS", "Z", "PS", "PB")
OUTPUT = ("VS", "S", "M", "L", "VL")
E_RANGE, DE_RANGE = (-1.0, 1.0), (-10.0, 10.0)
OUTPUT_RANGE = {"kp": (0.8, 1.3), "kd": (0.3, 0.8)}


def parse(text: str) -> tuple[tuple[str, ...], ...]:
    header, *rows = (line.split() for line in text.strip().splitlines())
    assert header == ["De/e", *INPUT]
    assert [r[0] for r in rows] == list(INPUT)
    return tuple(tuple(r[1:]) for r in rows)


PAPER = {"kp": parse(PAPER_TABLE_1_KP), "kd": parse(PAPER_TABLE_2_KD)}


def peaks(lo: float, hi: float) -> list[float]:
    return [lo + (hi - lo) * k / 4 for k in range(5)]


def triangles(lo: float, hi: float, labels) -> list[tuple[str, tuple[float, float, float]]]:
    p = peaks(lo, hi)
    return [(lab, (p[max(k - 1, 0)], p[k], p[min(k + 1, 4)])) for k, lab in enumerate(labels)]


def centroid(name: str, label: str) -> float:
    """Centroid of an output set: the peak of an inner triangle; a shoulder's
    right triangle has its centroid a third of its base from the vertical edge."""
    lo, hi = OUTPUT_RANGE[name]
    half = (hi - lo) / 4
    k = OUTPUT.index(label)
    return lo + half / 3 if k == 0 else hi - half / 3 if k == 4 else peaks(lo, hi)[k]


def test_the_typed_in_tables_are_tables_1_and_2():
    """The two spot checks a reader can do against the paper at a glance."""
    assert PAPER["kp"][0] == ("VL", "VL", "L", "M", "S") and PAPER["kp"][2][2] == "VS"
    assert PAPER["kd"][4] == ("VL", "L", "M", "L", "VL") and PAPER["kd"][1][2] == "S"


@pytest.fixture(scope="module")
def scheduler():
    return FuzzyGainScheduler()


@pytest.mark.parametrize("name", ["kp", "kd"])
def test_block_output_at_every_rule_peak_is_the_papers_entry(scheduler, name):
    """Kp (or Kd) of the scheduler block at (e, e') = (peak of column j, peak of
    row i) is the centroid of Table[i][j]; the exact evaluator agrees."""
    exact = default_rule_bases()[name]
    wrong = []
    for i, de in enumerate(peaks(*DE_RANGE)):
        for j, e in enumerate(peaks(*E_RANGE)):
            kp, kd, _, _ = scheduler.step(0.0, e, de, 0.0, 0.0)  # e = ref - pos, e' = ref' - vel
            want = centroid(name, PAPER[name][i][j])
            got = kp if name == "kp" else kd
            if abs(got - want) > 1e-9 or abs(exact.evaluate(e, de) - want) > 1e-12:
                wrong.append((INPUT[i], INPUT[j], PAPER[name][i][j], got))
    assert not wrong, f"(De, e, paper's label, block's output): {wrong}"


@pytest.mark.parametrize("name", ["kp", "kd"])
def test_block_between_the_peaks_matches_scikit_fuzzy_on_the_typed_in_table(scheduler, name):
    """Cell centres (four rules at 1/2) and random points: the scheduler against
    scikit-fuzzy built from the typed-in table (not the project's RuleBase)."""
    typed_in = SimpleNamespace(
        error_range=E_RANGE, error_rate_range=DE_RANGE, output_range=OUTPUT_RANGE[name],
        error_mfs=triangles(*E_RANGE, INPUT), error_rate_mfs=triangles(*DE_RANGE, INPUT),
        output_mfs=triangles(*OUTPUT_RANGE[name], OUTPUT), rules=PAPER[name])
    sk = skfuzzy_system(typed_in)
    pe, pd = peaks(*E_RANGE), peaks(*DE_RANGE)
    points = [((pe[j] + pe[j + 1]) / 2, (pd[i] + pd[i + 1]) / 2) for i in range(4) for j in range(4)]
    rng = np.random.default_rng(18)
    points += list(zip(rng.uniform(*E_RANGE, 24), rng.uniform(*DE_RANGE, 24)))
    k = 0 if name == "kp" else 1
    err = [abs(scheduler.step(0.0, e, de, 0.0, 0.0)[k] - sk(e, de)) for e, de in points]
    # the block's 401 x 401 table is within 3.3e-4 of the range of the exact centroid
    assert max(err) < 5e-4 * (OUTPUT_RANGE[name][1] - OUTPUT_RANGE[name][0]), max(err)


def test_project_and_peer_tables_are_the_papers():
    """The project's default rule bases and the benchmark peers' own copy."""
    rbs = default_rule_bases()
    for name in ("kp", "kd"):
        assert rbs[name].rules == PAPER[name], name
        assert rbs[name].output_range == OUTPUT_RANGE[name]
        assert (rbs[name].error_range, rbs[name].error_rate_range) == (E_RANGE, DE_RANGE)
    assert peer.TABLE_1_KP == PAPER["kp"] and peer.TABLE_2_KD == PAPER["kd"]
    assert (peer.KP_RANGE, peer.KD_RANGE) == (OUTPUT_RANGE["kp"], OUTPUT_RANGE["kd"])
