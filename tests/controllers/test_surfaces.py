"""``quadcosim fuzzy-surfaces`` (cosim/commands/fuzzy_surfaces.py) and controllers/surfaces.py."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.fuzzy import default_rule_bases, load_rule_bases
from cosim.commands.cli import main as cli

RB = default_rule_bases()


def test_writes_plots_and_json(tmp_path):
    out = tmp_path / "surf"
    assert cli(["fuzzy-surfaces", "--out", str(out)]) == 0
    for name in ("membership_kp", "membership_kd", "surface_kp", "surface_kd"):
        data = (out / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    doc = json.loads((out / "surfaces.json").read_text())
    for name in ("kp", "kd"):
        t = doc[name]
        e, de, v = np.array(t["e"]), np.array(t["de"]), np.array(t["values"])
        assert e.size >= 41 and de.size >= 41 and v.shape == (de.size, e.size)
        assert (e[0], e[-1], de[0], de[-1]) == (-1.0, 1.0, -10.0, 10.0)
        rng = np.random.default_rng(0)
        for _ in range(50):
            i, j = rng.integers(0, de.size), rng.integers(0, e.size)
            assert v[i][j] == pytest.approx(RB[name].evaluate(e[j], de[i]), abs=1e-12)
        # orientation check where it matters: Kp(e=1, de=-10) (table cell PB/NB = S)
        assert v[0][-1] == pytest.approx(RB[name].evaluate(1.0, -10.0), abs=1e-12)
    # no temporary files left behind, no temporary folder next to the output
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".quadcosim-output", "membership_kd.png", "membership_kp.png", "surface_kd.png",
         "surface_kp.png", "surfaces.json"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["surf"]


def test_config_file_is_used(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[fuzzy.kp]\noutput_range = [1.0, 2.0]\n')
    out = tmp_path / "o"
    assert cli(["fuzzy-surfaces", "--config", str(cfg), "--out", str(out)]) == 0
    doc = json.loads((out / "surfaces.json").read_text())
    v = np.array(doc["kp"]["values"])
    assert v.min() >= 1.0 and v.max() <= 2.0
    rb = load_rule_bases(cfg)["kp"]
    assert v[20][20] == pytest.approx(rb.evaluate(0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("content,needle", [
    ("[fuzzy.kp]\nrules = [['VL']]\n", "rules"),
    ("[fuzzy\n", "TOML"),
    ("[fuzzy.kx]\n", "kx"),
])
def test_bad_config_exits_2_with_message(tmp_path, capsys, content, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(content)
    assert cli(["fuzzy-surfaces", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "fuzzy-surfaces" in err
    assert not (tmp_path / "o").exists()


def test_missing_config_exits_2(tmp_path, capsys):
    assert cli(["fuzzy-surfaces", "--config", str(tmp_path / "nope.toml"),
                "--out", str(tmp_path / "o")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_existing_folder_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "surf"
    assert cli(["fuzzy-surfaces", "--out", str(out)]) == 0
    before = (out / "surfaces.json").read_text()
    (out / "surfaces.json").write_text("{}")  # mark the previous run
    capsys.readouterr()
    assert cli(["fuzzy-surfaces", "--out", str(out), "--grid", "43"]) == 2
    err = capsys.readouterr().err
    assert "fuzzy-surfaces" in err and "already exists" in err and "--force" in err
    assert (out / "surfaces.json").read_text() == "{}"  # untouched
    assert cli(["fuzzy-surfaces", "--out", str(out), "--force"]) == 0
    assert (out / "surfaces.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["surf"]


def test_an_empty_existing_folder_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert cli(["fuzzy-surfaces", "--out", str(out)]) == 0
    assert (out / "surfaces.json").is_file()


def test_default_out_is_a_new_timestamped_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli(["fuzzy-surfaces"]) == 0
    assert cli(["fuzzy-surfaces"]) == 0
    printed = capsys.readouterr().out.split()
    folders = sorted(p.name for p in (tmp_path / "results").iterdir())
    assert len(folders) == 2 and all(f.startswith("fuzzy-surfaces-") for f in folders)
    for f in folders:
        assert (tmp_path / "results" / f / "surfaces.json").is_file()
    assert {str(Path(p).parent.name) for p in printed} == set(folders)


def test_files_have_ordinary_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        assert cli(["fuzzy-surfaces", "--out", str(tmp_path / "a")]) == 0
        os.umask(0o002)
        assert cli(["fuzzy-surfaces", "--out", str(tmp_path / "b")]) == 0
    finally:
        os.umask(old)
    for folder, mode in (("a", 0o644), ("b", 0o664)):
        for p in (tmp_path / folder).iterdir():
            assert p.stat().st_mode & 0o777 == mode, (p, oct(p.stat().st_mode))


def test_bad_grid_exits_2(tmp_path, capsys):
    assert cli(["fuzzy-surfaces", "--grid", "40", "--out", str(tmp_path / "o")]) == 2
    assert "--grid" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_controllers_surfaces_does_not_import_cosim():
    code = ("import sys, controllers.surfaces; "
            "sys.exit(any(m == 'cosim' or m.startswith('cosim.') for m in sys.modules))")
    root = Path(__file__).resolve().parents[2]
    assert subprocess.run([sys.executable, "-c", code], cwd=root).returncode == 0
