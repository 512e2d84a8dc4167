"""What ``quadcosim compare`` keeps of its runs (issue 26): every 10th row by
default (``[compare] record_every``), every row with ``--record-every 1``,
the tables and every figure of ``summary.json`` the same either way (over
every step), the columns of ``[output] signals``."""
import contextlib
import io
import json

import numpy as np
import pytest

from cosim.commands import cli
from cosim.results import read_run, run_description

CONFIG = """
[simulation]
stop_time = 1.0
[compare]
presets = ["fuzzy", "pd"]
scenarios = ["ideal"]
robustness = ["payload"]
settle_time = 0.5
[payload]
times = [0.3, 0.7]
masses = [0.3, 0.0]
"""


def _bits(a: np.ndarray) -> list[int]:
    return np.ascontiguousarray(a).view(np.uint64).tolist()


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """(folder, stdout) of compare by default, and at every step as CSV."""
    tmp = tmp_path_factory.mktemp("cmp")
    (tmp / "c.toml").write_text(CONFIG)
    out = {}
    base = ["compare", "--config", str(tmp / "c.toml"), "--seeds", "0", "--no-linearize",
            "--jobs", "2"]
    full = ["--record-every", "1", "--format", "csv", "--no-plots"]  # its figures: the default's
    for name, extra in (("default", []), ("full", full)):
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            assert cli.main(base + ["--out", str(tmp / name)] + extra) == 0
        out[name] = (tmp / name, printed.getvalue())
    return out


def test_the_files_keep_every_tenth_row_by_default_and_every_row_on_request(compared):
    (default, _), (full, _) = compared["default"], compared["full"]
    for scenario in ("ideal", "payload"):
        for preset in ("fuzzy", "pd"):
            kept = read_run(default / f"{preset}-{scenario}.parquet")
            every = read_run(full / f"{preset}-{scenario}.csv")
            assert len(every["time"]) == 1001 and len(kept["time"]) == 101
            assert list(kept) == list(every)
            for name in kept:  # 100 Hz: bit for bit every 10th row of the full run
                assert _bits(kept[name]) == _bits(every[name][::10]), name
            about = run_description(default / f"{preset}-{scenario}.parquet")
            assert (about["preset"], about["scenario"], about["record_every"]) == (
                preset, scenario, 10)
    # the figures drew from the kept rows
    assert (default / "robustness_error_z_payload.png").stat().st_size > 1000
    assert not (default / "disturbances.png").exists()  # no disturbed scenario here
    assert (default / "inputs_ideal.png").stat().st_size > 1000


def test_the_tables_and_figures_are_over_every_step_either_way(compared):
    (default, printed), (full, printed_full) = compared["default"], compared["full"]
    # the printed tables are the same but for the last line (timing, folder)
    assert printed.splitlines()[:-1] == printed_full.splitlines()[:-1]
    assert "robustness" in printed
    summaries = [json.loads((f / "summary.json").read_text()) for f in (default, full)]
    assert summaries[0]["config"]["compare"]["record_every"] == 10
    assert summaries[1]["config"]["compare"]["record_every"] == 1
    for a, b in zip(summaries[0]["results"]["ideal"].values(),
                    summaries[1]["results"]["ideal"].values()):
        assert (a["rows"], b["rows"]) == (101, 1001)
        assert (a["run"]["record_every"], b["run"]["record_every"]) == (10, 1)
        for key in ("rmse", "max_abs_error", "saturated_fraction", "simulated_time", "status"):
            assert a[key] == b[key], key
    rob = [s["robustness"]["scenarios"]["payload"] for s in summaries]
    for preset in ("fuzzy", "pd"):
        assert rob[0][preset]["altitude"] == rob[1][preset]["altitude"]
        assert rob[0][preset]["file"] == f"{preset}-payload.parquet"
        assert "altitude" not in rob[0][preset]["run"]
    assert summaries[0]["claim"] == summaries[1]["claim"]


def test_output_signals_choose_the_columns_of_every_run(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(CONFIG.replace("stop_time = 1.0", "stop_time = 0.2")
                                     .replace("settle_time = 0.5", "settle_time = 0.1")
                                     + "[output]\nsignals = ['x', 'x_ref', 'm_payload']\n")
    assert cli.main(["compare", "--config", str(tmp_path / "c.toml"), "--seeds", "0",
                     "--no-linearize", "--jobs", "1", "--out", str(tmp_path / "o")]) == 0
    for preset in ("fuzzy", "pd"):
        assert list(read_run(tmp_path / "o" / f"{preset}-ideal.parquet")) == ["time", "x_ref", "x"]
        assert list(read_run(tmp_path / "o" / f"{preset}-payload.parquet")) == [
            "time", "x_ref", "x", "m_payload"]
    # the figures still drew: they use the runs, not the files
    assert (tmp_path / "o" / "error_y_ideal.png").stat().st_size > 1000


@pytest.mark.parametrize("value,problem", [("0", "must be >= 1"), ("10000001", "must be at most")])
def test_a_bad_record_every_flag_is_refused_in_one_line(tmp_path, capsys, value, problem):
    assert cli.main(["compare", "--record-every", value, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "argument '--record-every'" in err and problem in err and value in err
    assert not (tmp_path / "o").exists()
