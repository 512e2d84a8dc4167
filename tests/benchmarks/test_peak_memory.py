"""benchmarks/peak_memory.py: the PSS of a command's whole process tree, and
compare's parts marked by its driver (the structure, not the figures)."""
import json
import sys

from benchmarks import peak_memory

# a parent holding 60 MB whose child holds 80 MB more, both alive for a while
TREE = ("import subprocess, sys, time\n"
        "a = bytearray(60_000_000)\n"
        "child = subprocess.Popen([sys.executable, '-c', "
        "'import time; b = bytearray(80_000_000); time.sleep(1.5)'])\n"
        "child.wait()\n")


def test_the_peak_sums_the_tree_and_counts_its_processes():
    f = peak_memory.measure([sys.executable, "-c", TREE], interval=0.05)
    assert f["status"] == 0 and f["most_processes"] == 2
    assert 140 <= f["peak_pss_mb"] <= 200 and f["peak_rss_mb"] >= f["peak_pss_mb"]
    assert 0 < f["peak_at_s"] < f["wall_s"] and f["cpu_s"] > 0
    assert max(mb for _, mb in f["timeline"]) == round(f["peak_pss_mb"], 1)
    assert "parts" not in f
    (first, big), (second, small) = f["peak_processes"]  # the child's 80 MB, the command's 60
    assert first.startswith("child ") and second == "command" and big > small > 55
    assert abs(big + small - f["peak_pss_mb"]) < 1e-6
    assert "at the peak: child" in peak_memory.lines(f)[1]


def test_compare_is_measured_in_its_parts(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[simulation]\nstop_time = 0.2\n[compare]\npresets = ['fuzzy', 'pd']\n"
                      "scenarios = ['ideal']\nrobustness = []\n")
    status = peak_memory.main(["--json", str(tmp_path / "f.json"), "--interval", "0.1",
                               "compare", "--config", str(config), "--seeds", "2",
                               "--no-linearize", "--no-plots", "--out", str(tmp_path / "out")])
    printed = capsys.readouterr().out
    assert status == 0 and printed.startswith("wall ")
    f = json.loads((tmp_path / "f.json").read_text())
    assert set(f["parts"]) == {"runs", "seeds", "seeds.chunks", "seeds.finish", "writing"}
    top = sum(p["wall_s"] for k, p in f["parts"].items() if "." not in k)
    assert abs(top + f["rest_s"] - f["wall_s"]) < 1e-6  # no part beside another here
    assert f["parts"]["seeds.chunks"]["wall_s"] <= f["parts"]["seeds"]["wall_s"]
    assert "42 runs" not in f["stdout"] and "2 runs in" in f["stdout"]


def test_parts_that_run_at_once_cover_their_union_once():
    assert peak_memory.covered([]) == 0.0
    # the seeds (10 .. 30) with the figures and the linearisation beside them
    # (12 .. 20, 20 .. 35), the runs before (0 .. 8) and the report after (36 .. 38)
    spans = [(0.0, 8.0), (10.0, 30.0), (12.0, 20.0), (20.0, 35.0), (36.0, 38.0)]
    assert peak_memory.covered(spans) == 8.0 + 25.0 + 2.0
    assert peak_memory.covered([(1.0, 5.0), (2.0, 3.0)]) == 4.0  # one inside another
