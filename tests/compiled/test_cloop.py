"""The compiled loop's C target (cosim/compiled/cloop.py) against the Python
master and the numba target: every preset in every scenario, the partial
results and error records, the record modes, FMU blocks; how the target is
chosen and said; a second process that loads the library without numba."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.block import LawBlock, NonFiniteInput
from controllers.presets import PRESETS
from cosim import default_config, simulate
from cosim.ccode import build
from cosim.compiled import cloop, engine
from cosim.compiled.engine import run_compiled
from cosim.config import SCENARIOS
from cosim.diagram import Diagram
from cosim.checks import ConfigError
from cosim.master import run_diagram
from cosim.sources.trajectories import TRAJECTORY_OUTPUTS
from tests.compiled.test_engine import NaNDisturbance, assert_same
from tests.fmu_helpers import fmu_path

ROOT = Path(__file__).resolve().parents[2]


def run(target: str, monkeypatch, cfg, preset: str, scenario: str, **kw):
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", target)
    r = simulate(cfg, preset, scenario, fmu_path=fmu_path(), engine="compiled", **kw)
    assert r.meta["engine_target"] == target and "engine_target_fallback" not in r.meta
    return r


def same(a, b) -> None:
    """The same rows, status, error and figures (NaN equal to NaN)."""
    assert_same(a, b)
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)


def test_every_preset_in_every_scenario_is_the_python_masters(monkeypatch):
    cfg = default_config().replace(simulation__stop_time=0.05)
    for preset in PRESETS:
        for scenario in SCENARIOS:
            rp = simulate(cfg, preset, scenario, fmu_path=fmu_path(), engine="python")
            rc = run("c", monkeypatch, cfg, preset, scenario)
            assert rp.complete and len(rp.time) == 51, (preset, scenario)
            assert_same(rp, rc)


@pytest.mark.parametrize("preset, scenario", [("fuzzy", "realistic"), ("pd_adaptive", "payload")])
def test_c_and_numba_agree_on_the_rows_and_every_record_mode(monkeypatch, preset, scenario):
    cfg = default_config().replace(simulation__stop_time=0.3)
    for kw in ({}, {"record_every": 7}, {"record": "summary"}):
        same(run("numba", monkeypatch, cfg, preset, scenario, **kw),
             run("c", monkeypatch, cfg, preset, scenario, **kw))


def late_nan(c, s, t):
    """A hover at 1 m whose x_ref is NaN from t = 0.25 s on."""
    x_ref = math.nan if t >= 0.25 else 0.0
    return (x_ref, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class LateNaN(LawBlock):
    outputs = TRAJECTORY_OUTPUTS
    law = staticmethod(late_nan)

    def __init__(self):
        self.bind(())


@pytest.mark.parametrize("replace, error", [
    (lambda: {"trajectory": LateNaN()}, "NonFiniteInput"),
    (lambda: {"disturbance": NaNDisturbance()}, "FMUError")])
def test_c_and_numba_agree_on_partial_results_and_error_records(monkeypatch, replace, error):
    cfg = default_config().replace(simulation__stop_time=0.4)
    rp = simulate(cfg, "fuzzy", "disturbed", fmu_path=fmu_path(), engine="python",
                  replace=replace())
    assert rp.status == "partial" and rp.error["type"] == error
    for kw in ({}, {"record_every": 4}, {"record": "summary"}):
        rn, rc = [run(t, monkeypatch, cfg, "fuzzy", "disturbed", replace=replace(), **kw)
                  for t in ("numba", "c")]
        same(rn, rc)
        if not kw:
            assert_same(rp, rc)


def test_c_and_numba_agree_on_a_divergence(monkeypatch):
    cfg = default_config().replace(simulation__stop_time=0.5,
                                   simulation__max_position_error=1e-4)
    for kw in ({"record_every": 3}, {"record": "summary"}):
        rs = [run(t, monkeypatch, cfg, "pd", "ideal", **kw) for t in ("numba", "c")]
        assert rs[0].summary["divergence"] is not None
        same(*rs)


def test_an_fmu_block_runs_alike_in_both_targets(monkeypatch, tmp_path):
    from tests.fmi.conftest import pd_controller_fmus, short_config

    slow = {"simulation__controller_period": 2}  # the FMU block every second step
    fmus = pd_controller_fmus(short_config(**slow), tmp_path, versions=(2,))
    cfg = short_config(blocks={"controller": {"fmu": str(fmus[2])}}, **slow)
    rs = [run(t, monkeypatch, cfg, "pd", "ideal") for t in ("numba", "c")]
    assert rs[0].meta["order"][-2:] == ["controller", "plant"]
    same(*rs)


# --------------------------------------------------------- constants and laws
def mixed(c, s, t, u):
    """Reads every kind of constant: an int, a float sequence, bytes, longs,
    a nested tuple, an empty sequence."""
    n, table, flags, ints, pair, empty = c
    gain = pair[0]
    s[0] += u
    acc = 0.0
    for i in range(n):
        acc += table[i] * flags[i] + ints[i]
    if not math.isfinite(acc + u):
        raise NonFiniteInput("Mixed", u)
    return (acc * gain + pair[1][1] + len(empty) + s[0],)


class Mixed(LawBlock):
    inputs = ("u",)
    outputs = ("y",)
    law = staticmethod(mixed)

    def __init__(self):
        self.bind((3, (0.5, 1.5, 2.5), b"\x01\x00\x01", (4, 5, 6), (2.0, (1.0, 0.25)), ()),
                  state=(1.0,))


def time_source(c, s, t):
    """t, and NaN from t = 0.005 s on."""
    return (t if t < 0.005 else math.nan,)


class TimeSource(LawBlock):
    outputs = ("u",)
    law = staticmethod(time_source)

    def __init__(self):
        self.bind(())


def mixed_diagram() -> Diagram:
    d = Diagram(plant=None)
    d.add("src", TimeSource())
    d.add("mixed", Mixed(), rate=2)
    d.connect("src.u", "mixed.u")
    return d


def test_every_kind_of_constant_and_a_law_error_as_the_master(monkeypatch):
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "c")
    d, dp = mixed_diagram(), mixed_diagram()
    rp, rc = run_diagram(dp, 0.0, 0.01, 1e-3), run_compiled(d, 0.0, 0.01, 1e-3)
    assert rc.meta["engine_target"] == "c" and rp.status == "partial"
    assert rc.error == rp.error and "Mixed: input u must be finite, got nan" in rc.error["message"]
    assert np.array_equal(rc.data, rp.data, equal_nan=True) and len(rc.time) == 6
    assert math.isnan(d.blocks["mixed"].state[0])  # as the law left it when it raised
    assert np.array_equal(d.blocks["mixed"].state, dp.blocks["mixed"].state, equal_nan=True)


def test_c_lines_reads_python_shaped_blocks_as_c():
    assert cloop.c_lines(["for k in range(a, b):", "    if x > 1:", "        y = 2",
                          "    else:", "        if z:", "            y = 3", "w = 1"]) == [
        "for (k = a; k < b; k++) {", "    if (x > 1) {", "        y = 2;", "    } else {",
        "        if (z) {", "            y = 3;", "        }", "    }", "}", "w = 1;"]
    assert cloop.c_lines(["if a:", "    if b:", "        c = 1"]) == [
        "if (a) {", "    if (b) {", "        c = 1;", "    }", "}"]


# ------------------------------------------------------------ the target chosen
def test_the_target_is_chosen_and_said(monkeypatch):
    cfg = default_config().replace(simulation__stop_time=0.02)
    plant = fmu_path()  # built before $CC is changed (the FMU's build would use it)
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "fortran")
    with pytest.raises(ConfigError, match=r"environment variable 'QUADCOSIM_LOOP_TARGET': "
                       r"must be one of \('auto', 'c', 'numba'\) \(got 'fortran'\)"):
        engine.loop_target()
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "c")
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(ConfigError, match=r"'QUADCOSIM_LOOP_TARGET': no C compiler "
                                          r"\(no-such-cc not found\) \(got 'c'\)"):
        simulate(cfg, "pd", "ideal", fmu_path=plant, engine="compiled")
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "auto")
    rn = simulate(cfg, "pd", "ideal", fmu_path=plant, engine="compiled")
    assert rn.meta["engine_target"] == "numba"
    assert rn.meta["engine_target_fallback"] == "no C compiler (no-such-cc not found)"
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    with pytest.raises(ConfigError, match=r"'NUMBA_DISABLE_JIT': the compiled engine's numba "
                                          r"target does not run with it \(no C compiler .*\): "
                                          r"unset it, or use engine='python' \(got '1'\)"):
        simulate(cfg, "pd", "ideal", fmu_path=plant, engine="compiled",
                 replace={"disturbance": NaNDisturbance()})  # a plan not made yet
    monkeypatch.delenv("NUMBA_DISABLE_JIT")
    monkeypatch.setenv("CC", "false")  # a compiler that fails
    build._compiler.cache_clear()
    try:
        rf = simulate(cfg, "pd", "ideal", fmu_path=plant, engine="compiled")
    finally:
        build._compiler.cache_clear()
    assert rf.meta["engine_target_fallback"].startswith(
        "C target: no C compiler: false --version failed")
    monkeypatch.delenv("CC")
    rc = simulate(cfg, "pd", "ideal", fmu_path=plant, engine="compiled")
    assert rc.meta["engine_target"] == "c" and "engine_target_fallback" not in rc.meta
    assert_same(rn, rc)


def untranslatable(c, s, t):
    """A law outside the C subset (a list comprehension), which numba compiles."""
    return (float(sum([t for _ in range(2)])),)


class Untranslatable(LawBlock):
    outputs = ("u",)
    law = staticmethod(untranslatable)

    def __init__(self):
        self.bind(())


def test_a_law_that_does_not_translate_runs_on_numba_under_auto(monkeypatch):
    d = Diagram(plant=None)
    d.add("src", Untranslatable())
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "c")
    with pytest.raises(ConfigError, match=r"'QUADCOSIM_LOOP_TARGET': C target: law "
                                          r"`untranslatable`"):
        run_compiled(d, 0.0, 0.003, 1e-3)
    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "auto")
    r = run_compiled(d, 0.0, 0.003, 1e-3)
    assert r.meta["engine_target"] == "numba" and r["u"].tolist() == [0.0, 0.002, 0.004, 0.006]
    assert r.meta["engine_target_fallback"].startswith("C target: law `untranslatable`")


_CHILD = """
import json, sys
from cosim import default_config, simulate
cfg = default_config().replace(simulation__stop_time=0.2)
r = simulate(cfg, "pd", "ideal", fmu_path=sys.argv[1], engine="compiled")
print(json.dumps({"target": r.meta["engine_target"], "numba": "numba" in sys.modules,
                  "x": r["x"].tolist()}))
"""


def test_a_second_process_loads_the_library_by_its_digest_without_numba(tmp_path):
    env = {**os.environ, "QUADCOSIM_CACHE_DIR": str(tmp_path / "cache"), "NUMBA_DISABLE_JIT": "1"}
    env.pop("QUADCOSIM_LOOP_TARGET", None)
    runs = []
    for i in range(3):
        if i == 2:  # an index naming a library that is not there: found again
            for index in (tmp_path / "cache" / "cloop").glob("*.path"):
                index.write_text(str(tmp_path / "gone.so"))
        out = subprocess.run([sys.executable, "-c", _CHILD, str(fmu_path())], cwd=ROOT, env=env,
                             capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        if i == 0:
            built = sorted(p.stat().st_mtime_ns for p in (tmp_path / "cache").rglob("*.so"))
        if i == 1:  # nothing compiled again
            assert sorted(p.stat().st_mtime_ns for p in (tmp_path / "cache").rglob("*.so")) == built
    assert all(r == {**runs[0], "numba": False, "target": "c"} for r in runs)
    assert len(list((tmp_path / "cache" / "cloop").glob("*.path"))) == 1


def test_a_laws_code_digest_is_the_same_in_every_process_and_tells_laws_apart():
    from cosim.compiled.laws import code_digest

    child = ("import sys; sys.path.insert(0, sys.argv[1]); from tests.compiled.test_cloop import "
             "in_a_set; from cosim.compiled.laws import code_digest; print(code_digest(in_a_set))")
    digests = {subprocess.run([sys.executable, "-c", child, str(ROOT)], capture_output=True,
                              text=True, check=True, env={**os.environ, "PYTHONHASHSEED": seed}
                              ).stdout.strip() for seed in ("1", "2")}
    assert digests == {code_digest(in_a_set)}
    assert len({code_digest(f) for f in (in_a_set, mixed, time_source, late_nan)}) == 4


def in_a_set(c, s, t, u):
    """A law with a set among its code's constants (ordered by the strings' hashes)."""
    return (1.0 if str(u) in {"nan", "inf", "-inf", "0.0"} else 0.0,)


def test_a_bad_target_is_the_command_lines_one_line_error(monkeypatch, tmp_path, capsys):
    from cosim.commands import cli

    monkeypatch.setenv("QUADCOSIM_LOOP_TARGET", "gpu")
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--no-plots",
                       "--fmu", str(fmu_path()), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    assert err.endswith("environment variable 'QUADCOSIM_LOOP_TARGET': must be one of "
                        "('auto', 'c', 'numba') (got 'gpu')")
