"""Output folders that did not complete, signals during a commit, figures
written atomically, and what ``read_csv`` says about a damaged file."""
import json
import os
import signal
import time

import numpy as np
import pytest

from cosim.commands import interrupt
from cosim.recorder import SimulationResult
from cosim.results import (INCOMPLETE_MARKER, MARKER, OutputDir, OutputError, critical, read_csv,
                           save_figure,
                           write_csv)


def _result(rows: int = 5) -> SimulationResult:
    names = ["time", "x", "x_ref"]
    data = np.column_stack([np.linspace(0.0, 0.4, rows), np.arange(rows) * 0.1, np.ones(rows)])
    return SimulationResult(names=names, data=data)


def test_an_abandoned_folder_keeps_and_lists_only_complete_files(tmp_path):
    out = OutputDir(tmp_path / "r")
    with pytest.raises(KeyboardInterrupt):
        with out:
            write_csv(out.tmp / "a.csv", _result())
            (out.tmp / "sub").mkdir()
            (out.tmp / "sub" / "b.json").write_text("{}")
            (out.tmp / "c.csv.tmp").write_text("time [s]\n0.1,")  # a writer cut short
            raise KeyboardInterrupt
    assert not (tmp_path / "r").exists() and out.left == out.tmp
    marker = json.loads((out.tmp / INCOMPLETE_MARKER).read_text())
    assert marker["complete_files"] == ["a.csv", "sub/b.json"]
    assert marker["final_path"] == str(tmp_path / "r")
    assert sorted(str(p.relative_to(out.tmp)) for p in out.tmp.rglob("*") if p.is_file()) == [
        MARKER, "a.csv", INCOMPLETE_MARKER, "sub/b.json"]
    assert len(read_csv(out.tmp / "a.csv")["time"]) == 5


@pytest.mark.parametrize("complete", [False, True])
def test_a_crash_removes_an_empty_folder_or_names_the_one_it_leaves(tmp_path, capsys, complete):
    out = OutputDir(tmp_path / "r")
    with pytest.raises(RuntimeError):
        with out:
            (out.tmp / "a.csv.tmp").write_text("half")
            if complete:
                (out.tmp / "b.txt").write_text("1")
            raise RuntimeError("boom")
    if complete:
        assert out.left == out.tmp and (out.tmp / "b.txt").exists()
        assert capsys.readouterr().err.strip() == f"incomplete output left in {out.tmp}"
    else:
        assert out.left is None and list(tmp_path.iterdir()) == []
        assert capsys.readouterr().err == ""


def test_a_signal_inside_a_critical_section_waits_for_its_end():
    """The handler of the dispatcher defers its exception while a commit renames."""
    reached = []
    before = signal.getsignal(signal.SIGTERM)  # the default, or coverage's own handler
    with interrupt.handled():
        with pytest.raises(interrupt.Interrupted) as info:
            with critical():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler has run by now
                reached.append("end of the section")
        assert info.value.status == 143 and info.value.name == "SIGTERM"
    assert reached == ["end of the section"]
    assert signal.getsignal(signal.SIGTERM) is before  # restored


def test_a_commit_interrupted_by_a_signal_still_completes(tmp_path, monkeypatch):
    final = tmp_path / "r"
    final.mkdir()
    (final / "summary.json").write_text('{"old": 1}')
    (final / MARKER).write_text("{}")
    out = OutputDir(final, force=True)
    real_replace = os.replace

    def replace_then_signal(src, dst):  # a signal between the two renames of the commit
        real_replace(src, dst)
        if str(dst).endswith(f".old-{os.getpid()}"):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)

    monkeypatch.setattr(os, "replace", replace_then_signal)
    with interrupt.handled():
        with pytest.raises(interrupt.Interrupted):
            with out:
                (out.tmp / "summary.json").write_text('{"new": 1}')
    assert out.committed
    assert (final / "summary.json").read_text() == '{"new": 1}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_save_figure_renames_a_complete_file(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure()
    assert save_figure(fig, tmp_path / "f.png", dpi=50) == "f.png"
    plt.close(fig)
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


@pytest.mark.parametrize("edit,message", [
    (lambda t: t[:-5], "row 5 (line 6) has no line end: the file is truncated"),
    (lambda t: t.replace("\n", "\n,", 1), "row 1 (line 2) has 4 values, the header 3"),
    (lambda t: t.replace("\n0,", "\nnope,", 1),
     "row 1 (line 2), column 1: 'nope' is not a number"),
    (lambda t: t.split("\n", 1)[0] + "\n", "a header and no rows"),
    (lambda t: "x,y\n1,2\n", "not the header of a quadcosim CSV"),
    (lambda t: "", "empty, no header line"),
])
def test_read_csv_names_the_file_and_the_row(tmp_path, edit, message):
    good = write_csv(tmp_path / "good.csv", _result())
    bad = tmp_path / "bad.csv"
    bad.write_text(edit(good.read_text()))
    with pytest.raises(ValueError) as info:
        read_csv(bad)
    assert str(info.value).startswith(f"{bad}: ") and message in str(info.value)
    assert read_csv(good)["x"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])


def test_read_csv_rows_of_another_width_and_what_only_numpy_refuses(tmp_path):
    narrow = tmp_path / "narrow.csv"
    narrow.write_text("time [s],x [m],y [m]\n0,1\n0.1,2\n")  # every row one value short
    with pytest.raises(ValueError, match=r"narrow.csv: row 1 \(line 2\) has 2 values, the header 3"):
        read_csv(narrow)
    odd = tmp_path / "odd.csv"
    odd.write_text("time [s],x [m]\n0,1_000\n")  # a float for Python, not for the reader
    with pytest.raises(ValueError, match="odd.csv: not a CSV of numbers under its header"):
        read_csv(odd)


def test_force_replaces_only_what_quadcosim_wrote(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text("{}")  # looks like an output, but no marker
    (mine / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match=r"is not a quadcosim output \(no .quadcosim-output"):
        OutputDir(mine, force=True)
    with OutputDir(tmp_path / "ours", command="run") as out:
        (out.tmp / "summary.json").write_text("{}")
    assert json.loads((tmp_path / "ours" / MARKER).read_text())["command"] == "run"
    with OutputDir(tmp_path / "ours", force=True) as again:  # replaced: its own marker
        (again.tmp / "x.json").write_text("{}")
    assert sorted(p.name for p in (tmp_path / "ours").iterdir()) == [MARKER, "x.json"]
    assert (mine / "thesis.tex").read_text() == "years of work"


@pytest.mark.parametrize("where, why", [("home", "is your home folder"),
                                        ("cwd", "is the working folder"),
                                        ("above", "holds the working folder")])
def test_force_never_replaces_home_the_working_folder_or_above_it(where, why, tmp_path,
                                                                   monkeypatch):
    home, work = tmp_path / "home", tmp_path / "home" / "work"
    work.mkdir(parents=True)
    for folder in (home, work):
        (folder / MARKER).write_text("{}")  # even with a marker
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(work)
    target = {"home": "~", "cwd": ".", "above": str(tmp_path)}[where]
    (tmp_path / MARKER).write_text("{}")
    with pytest.raises(OutputError, match=why):
        OutputDir(target, force=True)
    assert (work / MARKER).is_file() and (home / MARKER).is_file()
