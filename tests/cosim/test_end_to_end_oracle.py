"""The README's end-to-end numbers rest on two implementations that agree.

The oracle is the benchmark's NumPy peer (benchmarks/peers: the closed loop
written anew as plain functions, a NumPy RK4 plant, a textbook Mamdani inference
over 1001 output points, the rule tables, Table 3, the presets and the
disturbance profile typed in from the paper and the docs; no code of
``controllers/``, ``cosim/`` or ``fmu/``). It runs every preset in both scenarios
over the full 30 s, the disturbance seeds 0-4 and the stronger torques of
docs/results.md. The co-simulation must reproduce it (positions within 1e-5 m: the
only intended difference is the fuzzy evaluator, the project's 401 x 401 table
against the peer's Mamdani; measured 4e-6 m for the fuzzy presets, 1e-14 m for
the fixed gains), and the numbers printed in the README and docs/results.md must be
the oracle's, rounded as printed: no number here is copied from either output.
"""
from __future__ import annotations

import re
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from benchmarks.peers import numpy_loop
from cosim import default_config
from cosim.experiment.claim import claim
from cosim.experiment.comparison import run_comparison
from tests.fixtures import unmeasured_process

ROOT = Path(__file__).resolve().parents[2]
PRESETS = ("fuzzy", "pd", "pd_error_rate", "fixed_mid", "fuzzy_velocity")
SEEDS = (0, 1, 2, 3, 4)
#: docs/results.md, "three times stronger torque disturbances"
STRONG = (1.0, 0.003, 0.003, 0.001)
#: |position_oracle - position_project| (m): measured 3.8e-6 (fuzzy presets), 1.1e-14 (fixed)
POSITION_TOLERANCE = {"fuzzy": 1e-5, "fuzzy_velocity": 1e-5}
FIXED_TOLERANCE = 1e-9


def oracle_run(preset: str, seed: int | None, amplitude=None) -> dict[str, np.ndarray]:
    """One 30 s run of the oracle (seed None: ideal), as numpy arrays."""
    return numpy_loop.prepare(30.0, preset=preset, seed=seed, amplitude=amplitude)()


def rmse(run) -> dict[str, float]:
    return {a: float(np.sqrt(np.mean((run[f"{a}_ref"] - run[a]) ** 2))) for a in "xyz"}


@pytest.fixture(scope="module")
def oracle():
    """(scenario, preset, seed, amplitude) -> run, for every case of this module."""
    cases = [("ideal", p, None, None) for p in PRESETS]
    cases += [("disturbed", p, 0, None) for p in PRESETS]
    cases += [("disturbed", p, s, None) for s in SEEDS[1:] for p in ("fuzzy", "pd")]
    cases += [("disturbed", p, 0, STRONG) for p in ("fuzzy", "pd")]
    # the oracle runs no measured code: its processes without coverage's tracer
    with ProcessPoolExecutor(max_workers=2, initializer=unmeasured_process) as pool:
        runs = pool.map(oracle_run, *zip(*[(p, s, a) for _, p, s, a in cases]))
        return dict(zip(cases, runs))


def _disturbed(fmu_path, **changes):
    """fuzzy and pd in the disturbed scenario (30 s) with configuration changes."""
    cfg = default_config().replace(compare__presets=["fuzzy", "pd"],
                                   compare__scenarios=["disturbed"], compare__robustness=[], **changes)
    return run_comparison(cfg, fmu_path, jobs=2)["disturbed"]


def assert_reproduces(run, result, preset):
    """The co-simulation's positions and RMSE against the oracle's."""
    assert result.complete, result.error
    np.testing.assert_array_equal(run["time"], result.time)
    tol = POSITION_TOLERANCE.get(preset, FIXED_TOLERANCE)
    for a in "xyz":
        np.testing.assert_allclose(result[f"{a}_ref"], run[f"{a}_ref"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(result[a], run[a], rtol=0, atol=tol, err_msg=(preset, a))
    ours, theirs = result.rmse(), rmse(run)
    assert all(abs(ours[a] - theirs[a]) < tol for a in "xyz"), (preset, ours, theirs)


@pytest.mark.parametrize("scenario", ["ideal", "disturbed"])
@pytest.mark.parametrize("preset", PRESETS)
def test_cosimulation_reproduces_the_oracle_over_30_s(oracle, paper_runs, scenario, preset):
    seed = None if scenario == "ideal" else 0
    assert_reproduces(oracle[(scenario, preset, seed, None)], paper_runs[scenario][preset], preset)


def improvement(pd: dict[str, float], fuzzy: dict[str, float]) -> list[float]:
    return [100.0 * (pd[a] - fuzzy[a]) / pd[a] for a in "xyz"]


def printed_tables():
    """The RMSE tables of the README (text) and docs/results.md (Markdown):
    {(scenario, preset or "improvement"): [x, y, z]} for each document."""
    number = r"(-?\d+\.\d+)\s*%?"
    readme = (ROOT / "README.md").read_text()
    text = {(s, p): [float(v) for v in vals] for s, p, *vals in re.findall(
        rf"^(ideal|disturbed)\s+(\w+)\s+{number}\s+{number}\s+{number}", readme, re.M)}
    docs = (ROOT / "docs" / "results.md").read_text()
    markdown = {}
    for s, p, *vals in re.findall(rf"^\| (ideal|disturbed) \| `?([\w ]+?)`? \| {number} \| "
                                  rf"{number} \| {number} \|", docs, re.M):
        markdown[(s, "improvement" if p.startswith("improvement") else p)] = [float(v) for v in vals]
    return {"README.md": text, "docs/results.md": markdown}


#: presets of the printed tables that are not the paper's or its ablations: the
#: adaptive thrust law (not from the paper, issue 13) has no oracle; its rows are
#: checked against the co-simulation (test_the_adaptive_rows_are_the_co_simulations)
BEYOND_THE_PAPER = ("fuzzy_adaptive", "pd_adaptive")


def test_the_printed_rmse_tables_are_the_oracles_numbers(oracle):
    """Every RMSE and improvement of the README's table and of docs/results.md's
    is the oracle's, rounded as printed (4 decimals, 0.1 %)."""
    rm = {(s, p): rmse(oracle[(s, p, None if s == "ideal" else 0, None)])
          for s in ("ideal", "disturbed") for p in PRESETS}
    for doc, table in printed_tables().items():
        table = {k: v for k, v in table.items() if k[1] not in BEYOND_THE_PAPER}
        assert set(table) == {*rm, ("ideal", "improvement"), ("disturbed", "improvement")}, doc
        for (s, p), printed in table.items():
            if p == "improvement":
                want, half = improvement(rm[(s, "pd")], rm[(s, "fuzzy")]), 0.05
            else:
                want, half = [rm[(s, p)][a] for a in "xyz"], 5e-5
            assert all(abs(g - w) <= half + 1e-5 for g, w in zip(printed, want)), (doc, s, p, want)


def test_the_adaptive_rows_are_the_co_simulations(paper_runs):
    """The README's rows of the presets beyond the paper are what the
    co-simulation gives, rounded as printed (the law itself is tested in
    tests/controllers/test_thrust_adaptive.py and
    tests/cosim/scenarios/test_load.py)."""
    table = printed_tables()["README.md"]
    for s in ("ideal", "disturbed"):
        for p in BEYOND_THE_PAPER:
            got = paper_runs[s][p].rmse()
            assert all(abs(g - got[a]) <= 5e-5 + 1e-9 for g, a in zip(table[(s, p)], "xyz")), \
                (s, p, table[(s, p)], got)


def test_the_claim_holds_in_both_implementations(oracle, paper_runs):
    for runs in ({s: {p: rmse(oracle[(s, p, None if s == "ideal" else 0, None)]) for p in
                      ("fuzzy", "pd")} for s in ("ideal", "disturbed")},
                 {s: {p: paper_runs[s][p].rmse() for p in ("fuzzy", "pd")}
                  for s in ("ideal", "disturbed")}):
        status = {s: {p: "complete" for p in runs[s]} for s in runs}
        assert claim(runs, status)["holds"] is True, runs
    assert "): HOLDS" in (ROOT / "README.md").read_text()


def docs_numbers(pattern: str) -> list[float]:
    text = " ".join((ROOT / "docs" / "results.md").read_text().split())
    m = re.search(pattern, text)
    assert m, pattern
    return [float(v) for v in m.groups()]


def test_seeds_0_to_4_as_docs_results_says(oracle, paper_runs, fmu_path):
    """docs/results.md: with seeds 0-4 the disturbed fuzzy x/y RMSE range, pd's, the
    improvements and the z extremes (with the seed of the worst) are the oracle's,
    and the co-simulation reproduces the oracle at every seed."""
    project = {0: paper_runs["disturbed"]}
    for seed in SEEDS[1:]:
        project[seed] = _disturbed(fmu_path, simulation__seed=seed)
    fuzzy_xy, pd_xy, imp_xy, imp_z = [], [], [], {}
    for seed in SEEDS:
        runs = {p: oracle[("disturbed", p, seed, None)] for p in ("fuzzy", "pd")}
        for p, run in runs.items():
            assert_reproduces(run, project[seed][p], p)
        f, b = rmse(runs["fuzzy"]), rmse(runs["pd"])
        fuzzy_xy += [f["x"], f["y"]]
        pd_xy += [b["x"], b["y"]]
        ix, iy, imp_z[seed] = improvement(b, f)
        imp_xy += [ix, iy]
    f_lo, f_hi, p_lo, p_hi, i_lo, i_hi, z_worse, z_seed, z_better = docs_numbers(
        r"with seeds 0-4 the disturbed `fuzzy` x/y RMSE is ([\d.]+)-([\d.]+) m against "
        r"([\d.]+)-([\d.]+) m for `pd` \(improvements ([\d.]+)-([\d.]+) %\), and the z RMSE of "
        r"`fuzzy` ranges from ([\d.]+) % worse \(seed (\d)\) to ([\d.]+) % better")
    assert (round(min(fuzzy_xy), 3), round(max(fuzzy_xy), 3)) == (f_lo, f_hi)
    assert (round(min(pd_xy), 3), round(max(pd_xy), 3)) == (p_lo, p_hi)
    assert (round(min(imp_xy), 1), round(max(imp_xy), 1)) == (i_lo, i_hi)
    worst = min(imp_z, key=imp_z.get)
    assert (worst, round(-imp_z[worst], 1)) == (z_seed, z_worse)
    assert round(max(imp_z.values()), 1) == z_better


def test_three_times_stronger_torques_as_docs_cosim_says(oracle, fmu_path):
    project = _disturbed(fmu_path, disturbance__amplitude=list(STRONG))
    runs = {p: oracle[("disturbed", p, 0, STRONG)] for p in ("fuzzy", "pd")}
    for p, run in runs.items():
        assert_reproduces(run, project[p], p)
    fx, fy, px, py = docs_numbers(r"\(x/y ([\d.]+)/([\d.]+) m against ([\d.]+)/([\d.]+) m\)")
    f, b = rmse(runs["fuzzy"]), rmse(runs["pd"])
    assert [round(v, 2) for v in (f["x"], f["y"], b["x"], b["y"])] == [fx, fy, px, py]
    rm = {"disturbed": {p: rmse(r) for p, r in runs.items()}}
    assert claim(rm, {"disturbed": {"fuzzy": "complete", "pd": "complete"}})["holds"] is True
