"""Controller FMUs in ``quadcosim compare`` and ``quadcosim ensemble`` by
configuration alone (``[blocks.<name>] fmu``, ``presets``): the project's
own controller FMU of pd as the whole controller side gives the built-in
laws' RMSEs bit for bit, the pythonfmu mixer as fuzzy's allocation block
gives them to rounding (the same formula, written again), and the claim is
computed over the two."""
from __future__ import annotations

import json
import shutil

import pyarrow.parquet as pq
import pytest

from cosim.commands import cli
from cosim.config import load_config
from cosim.metrics import summarize
from cosim.simulation import simulate
from tests.fmi.conftest import STOP_TIME
from tests.fmu_helpers import fmu_path

BLOCKS = ('[blocks.controller]\nfmu = "Controller_pd.fmu"\npresets = ["pd"]\n'
          '[blocks.allocation]\nfmu = "Mixer.fmu"\nmap = { U1 = "thrust" }\npresets = ["fuzzy"]\n')


@pytest.fixture()
def folder(tmp_path, controller_fmus, foreign_fmus):
    shutil.copyfile(controller_fmus[2], tmp_path / "Controller_pd.fmu")
    shutil.copyfile(foreign_fmus["mixer"], tmp_path / "Mixer.fmu")
    return tmp_path


def _builtin(text: str, folder, preset: str, record: str = "full") -> dict:
    """The RMSEs of the same run with the built-in blocks (no [blocks]),
    recorded as compare (``full``) or an ensemble (``summary``) records."""
    (folder / "builtin.toml").write_text(text)
    cfg = load_config(folder / "builtin.toml")
    r = simulate(cfg, preset, "ideal", fmu_path=fmu_path(), record=record)
    return (r.summary if record == "summary" else summarize(r, cfg["simulation"]["max_position_error"]))["rmse"]


def test_compare_runs_controller_fmus_by_configuration(folder, capsys):
    text = (f'[simulation]\nstop_time = {STOP_TIME}\n'
            '[compare]\npresets = ["fuzzy", "pd"]\nscenarios = ["ideal"]\nrobustness = []\n')
    (folder / "c.toml").write_text(text + BLOCKS)
    out = folder / "out"
    status = cli.main(["compare", "--config", str(folder / "c.toml"), "--out", str(out),
                       "--seeds", "0", "--no-linearize", "--no-plots", "--jobs", "1"])
    assert status == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    runs = summary["results"]["ideal"]
    assert runs["pd"]["rmse"] == _builtin(text, folder, "pd")  # bit for bit
    fuzzy = _builtin(text, folder, "fuzzy")
    for axis in "xyz":
        assert runs["fuzzy"]["rmse"][axis] == pytest.approx(fuzzy[axis], rel=1e-9, abs=0.0)
    assert summary["claim"]["holds"] is not None  # computed over the FMU blocks' runs


def test_ensemble_runs_a_controller_fmu_by_configuration(folder, capsys):
    text = (f'[simulation]\nstop_time = {STOP_TIME}\n')
    spec = ('[ensemble]\nruns = 2\npresets = ["pd"]\nscenarios = ["ideal"]\n'
            '[ensemble.vary]\n"plant.x_0" = { uniform = [0.0, 0.05] }\n')
    (folder / "spec.toml").write_text(spec + text + BLOCKS)
    out = folder / "ens"
    status = cli.main(["ensemble", "--config", str(folder / "spec.toml"), "--out", str(out),
                       "--workers", "1", "--no-plots"])
    assert status == 0, capsys.readouterr().err
    table = pq.read_table(out / "runs.parquet").to_pydict()
    assert table["status"] == ["complete", "complete"] and len(set(table["plant.x_0"])) == 2
    # the start x varies (the FMU's laws are compiled with the default model copy: a
    # varied mass would change the built-in laws' copy, not the FMU's)
    for k, x0 in enumerate(table["plant.x_0"]):
        own = _builtin(f"{text}[plant]\nx_0 = {x0!r}\n", folder, "pd", "summary")
        assert [table[f"rmse_{a}"][k] for a in "xyz"] == [own[a] for a in "xyz"]  # bit for bit
