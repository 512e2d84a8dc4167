"""quadcosim compare's robustness table (issue 13): every preset in the load
scenarios, with altitude figures recomputed here from the files recorded at
every step (``--record-every 1``)."""
import json
import math

import numpy as np
import pytest

from cosim.commands import cli
from cosim.results import read_run

CONFIG = """
[simulation]
stop_time = 14.0
[compare]
presets = ["fuzzy", "fuzzy_adaptive"]
scenarios = ["ideal"]
settle_time = 5.0
[payload]
times = [5.0, 9.5]
masses = [0.3, 0.0]
"""


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rob")
    (tmp / "c.toml").write_text(CONFIG)
    out = tmp / "out"
    status = cli.main(["compare", "--config", str(tmp / "c.toml"), "--out", str(out), "--seeds", "0",
                       "--jobs", "2", "--no-linearize", "--record-every", "1"])
    return status, out


def test_every_preset_runs_in_every_load_scenario(compared, capsys):
    status, out = compared
    assert status == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["results"]) == {"ideal"}  # the paper's table keeps its scenarios
    rob = s["robustness"]
    assert (rob["altitude_tolerance"], rob["settle_time"]) == (0.05, 5.0)
    assert set(rob["scenarios"]) == {"payload", "mismatch"}
    for scenario, runs in rob["scenarios"].items():
        assert set(runs) == {"fuzzy", "fuzzy_adaptive"}
        for preset, entry in runs.items():
            assert entry["status"] == "complete"
            assert entry["file"] == f"{preset}-{scenario}.parquet"
            assert (out / entry["file"]).is_file()
        assert (out / f"robustness_error_z_{scenario}.png").stat().st_size > 1000


def test_the_altitude_figures_match_the_recorded_rows(compared):
    _, out = compared
    rob = json.loads((out / "summary.json").read_text())["robustness"]
    for scenario, runs in rob["scenarios"].items():
        for preset, entry in runs.items():
            data = read_run(out / entry["file"])
            assert len(data["time"]) == 14001  # every step
            t, e = data["time"], np.abs(data["z_ref"] - data["z"])
            a = entry["altitude"]
            assert a["rmse_z"] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-12)
            assert a["max_abs_z_after"] == pytest.approx(e[t >= 5.0].max(), rel=1e-12)
            changes = [5.0, 9.5] if scenario == "payload" else []
            assert [c["time"] for c in a["changes"]] == changes
            for c, end in zip(a["changes"], changes[1:] + [math.inf]):
                window = (t >= c["time"] - 1e-9) & (t < end - 1e-9)
                assert c["peak"] == pytest.approx(e[window].max(), rel=1e-12)
                outside = t[window][e[window] > 0.05]
                if c["recovery_s"] is None:  # never back: outside at the window's end
                    assert outside[-1] == t[window][-1]
                else:
                    back = c["time"] + c["recovery_s"]
                    assert outside.size == 0 or outside[-1] < back <= t[window][-1]
                    assert np.all(e[window][t[window] >= back - 1e-9] <= 0.05)
    paper = rob["scenarios"]["payload"]["fuzzy"]["altitude"]["changes"][0]
    adaptive = rob["scenarios"]["payload"]["fuzzy_adaptive"]["altitude"]["changes"][0]
    assert paper["recovery_s"] is None and adaptive["recovery_s"] < 3.0


def test_the_table_is_printed_and_in_the_report(compared, tmp_path, capsys):
    _, out = compared
    rob = json.loads((out / "summary.json").read_text())["robustness"]
    text = (out / "report.md").read_text()
    assert "## Robustness: unknown load" in text
    entry = rob["scenarios"]["payload"]["fuzzy_adaptive"]["altitude"]
    row = (f"| payload | `fuzzy_adaptive` | {entry['rmse_z']:.4f} | {entry['max_abs_z_after']:.4f} | "
           f"{entry['changes'][0]['peak']:.4f} | {entry['changes'][0]['recovery_s']:.2f} s |")
    assert row in text, row
    assert "| mismatch | `fuzzy` |" in text and "never" in text
    # printed: the same table as text; and it goes away with an empty list
    (tmp_path / "c.toml").write_text(CONFIG.replace('scenarios = ["ideal"]',
                                                    'scenarios = ["ideal"]\nrobustness = []'))
    capsys.readouterr()
    assert cli.main(["compare", "--config", str(tmp_path / "c.toml"), "--seeds", "0", "--out",
                     str(tmp_path / "o"), "--no-linearize", "--no-plots", "--jobs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "robustness" not in printed and "2 runs in" in printed
    assert "robustness" not in json.loads((tmp_path / "o" / "summary.json").read_text())
