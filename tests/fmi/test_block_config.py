"""``[blocks.<name>]`` in the configuration: an FMU of another toolchain
(pythonfmu) runs as the whole controller side in ``quadcosim run`` by
configuration alone, its path relative to the configuration file; FMUs that
lie about their ports, have no binary for this platform or no co-simulation
interface, and malformed tables are one-line errors naming the key, the FMU
and the variable (exit 2 on the command line)."""
from __future__ import annotations

import json
import math
import re
import shutil

import pytest

from cosim.checks import ConfigError
from cosim.commands import cli
from cosim.config import load_config
from cosim.results import read_run
from cosim.simulation import build_diagram
from tests.fmi.conftest import model_exchange_only, rewritten, short_config
from tests.fmu_helpers import fmu_path


def test_a_foreign_controller_fmu_runs_in_quadcosim_run(foreign_fmus, tmp_path, capsys):
    shutil.copyfile(foreign_fmus["hover"], tmp_path / "HoverPD.fmu")
    cfg = tmp_path / "hover.toml"
    cfg.write_text('[simulation]\nstop_time = 0.3\n[trajectory]\nkind = "hover"\n'
                   '[blocks.controller]\nfmu = "HoverPD.fmu"\n')
    out = tmp_path / "out"
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", str(cfg),
                       "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["engine"] == "compiled"
    run = read_run(out / "pd-ideal.parquet")
    # the hover controller's command, and the climb it makes towards z_ref = 1 m, level
    assert run["U1_cmd"][0] == pytest.approx(1.5 * (9.81 + 6.0 * (1.0 - 0.01) - 4.0 * 0.01)
                                             / (math.cos(0.01) ** 2))
    assert run["z"][-1] > 0.05 and run["vz"][-1] > 0.3 and abs(run["phi"][-1]) < 0.01


CASES = [  # (the [blocks] table, an FMU of foreign_fmus or "none", needles of the message)
    ({"wing": {"fmu": "{mixer}"}}, ("blocks.wing", "unknown block", "controller, scheduler_x")),
    ({"allocation": {"fmu": "{mixer}", "gain": 1}}, ("blocks.allocation.gain", "unknown key")),
    ({"allocation": {"map": {}}}, ("blocks.allocation.fmu", "missing")),
    ({"allocation": {"fmu": 3}}, ("blocks.allocation.fmu", "must be the path")),
    ({"allocation": "x.fmu"}, ("blocks.allocation", "must be a table")),
    ({"allocation": {"fmu": "{mixer}", "map": []}}, ("blocks.allocation.map", "must be a table")),
    ({"allocation": {"fmu": "{mixer}", "map": {"U1": 1}}},
     ("blocks.allocation.map.U1", "FMU variable")),
    ({"allocation": {"fmu": "{mixer}", "presets": "pd"}},
     ("blocks.allocation.presets", "must be a list of preset names")),
    ({"allocation": {"fmu": "{mixer}", "presets": [1]}},
     ("blocks.allocation.presets", "must be a list of preset names")),
    ({"allocation": {"fmu": "{mixer}", "presets": ["nope"]}},
     ("blocks.allocation.presets[0]", "unknown preset")),
    ({"allocation": {"fmu": "{mixer}", "presets": ["pd", "pd"]}},
     ("blocks.allocation.presets[1]", "listed twice")),
    ({"allocation": {"fmu": "{mixer}", "map": {"U1": "thrust"}},
      "controller": {"fmu": "{hover}", "presets": ["pd"]}},
     ("blocks.allocation", "preset pd has the whole controller side as an FMU")),
    ({"allocation": {"fmu": "missing.fmu"}}, ("blocks.allocation.fmu", "file not found")),
    # lies about its ports
    ({"allocation": {"fmu": "{mixer}"}},
     ("blocks.allocation.fmu", "Mixer.fmu: no variable 'U1'", "map = { U1 = ")),
    ({"allocation": {"fmu": "{mixer}", "map": {"U1": "thrust", "Omega1": "U2"}}},
     ("Mixer.fmu: variable 'U2' (port 'Omega1') has causality 'input', not 'output'",)),
    ({"allocation": {"fmu": "{mixer}", "map": {"U1": "thrust", "Omega9": "U2"}}},
     ("blocks.allocation.map.Omega9", "block 'allocation' has no port 'Omega9'")),
    ({"allocation": {"fmu": "{integer_omega}", "map": {"U1": "thrust"}}},
     ("IntegerOmega.fmu: variable 'Omega4' is of type Integer, not a float64 (Real)",)),
    ({"allocation": {"fmu": "{mixer}", "map": {"U1": "U2"}}},
     ("blocks.allocation.fmu", "Mixer.fmu: input variable 'thrust' is fed by no port of the "
                               "block (its ports: U1, U2, U3, U4); it would keep its start value")),
    ({"attitude_smc": {"fmu": "{mixer}"}}, ("Mixer.fmu: no variable 'phi'",)),
    ({"controller": {"fmu": "{mixer}"}},
     ("blocks.controller.fmu", "Mixer.fmu: input variable 'thrust' is no signal the "
                               "controller can be fed", "known: x, y, z")),
    ({"controller": {"fmu": "{hover}", "map": {"Omega1": "psi_ref"}}},
     ("HoverPD.fmu: input variable 'psi_ref' (mapped to port 'Omega1') is no signal",)),
    ({"controller": {"fmu": "{hover}", "map": {"Omega1": "nothing"}}},
     ("HoverPD.fmu: no input or output variable 'nothing' (mapped to port 'Omega1')",)),
    ({"controller": {"fmu": "{mixer}", "map": {"z": "thrust", "psi": "U2", "vz": "U3",
                                               "x": "U4", "r1": "Omega1"}}},
     ("Mixer.fmu: no output variable for port 'Omega1' of the controller",)),
    ({"scheduler_x": {"fmu": "{mixer}"}}, ("Mixer.fmu: no variable 'ref'",)),
    ({"allocation": {"fmu": "{binaryless}", "map": {"U1": "thrust"}}},
     ("blocks.allocation.fmu", "no binary for this platform", "binaries for: win64")),
    ({"allocation": {"fmu": "{me_only}", "map": {"U1": "thrust"}}},
     ("has no co-simulation interface",)),
]


@pytest.fixture(scope="module")
def broken(foreign_fmus, tmp_path_factory):
    folder = tmp_path_factory.mktemp("broken")
    mixer = foreign_fmus["mixer"]
    return {**foreign_fmus,
            "binaryless": rewritten(mixer, folder / "Binaryless.fmu", drop="binaries/linux64"),
            "me_only": rewritten(mixer, folder / "MeOnly.fmu",
                                 description=model_exchange_only),
            "integer_omega": rewritten(mixer, folder / "IntegerOmega.fmu",
                                       description=integer_omega4)}


def integer_omega4(text: str) -> str:
    """A model description whose output Omega4 is an Integer, not a Real."""
    return re.sub(r'(name="Omega4"[^>]*?)(>\s*)<Real/>', r'\1 variability="discrete"\2<Integer/>',
                  text)


def _table(table, fmus):
    def fill(v):
        if isinstance(v, dict):
            return {k: fill(x) for k, x in v.items()}
        return v.format(**{k: str(p) for k, p in fmus.items()}) if isinstance(v, str) else v
    return fill(table)


@pytest.mark.parametrize("table, needles", CASES, ids=[str(i) for i in range(len(CASES))])
def test_a_block_table_that_does_not_fit_is_a_config_error(broken, table, needles):
    with pytest.raises(ConfigError) as err:
        short_config(blocks=_table(table, broken))
    message = str(err.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message


def test_a_map_that_gives_two_columns_one_name_is_refused(foreign_fmus):
    """The hover FMU's U1_cmd as the port U1_applied: the plant's applied U1
    already has that column (the configuration's own checks pass it; the
    diagram refuses it)."""
    cfg = short_config(blocks={"controller": {"fmu": str(foreign_fmus["hover"]),
                                              "map": {"U1_applied": "U1_cmd"}}})
    with pytest.raises(ConfigError, match=re.escape(
            "configuration key 'blocks.controller.map': HoverPD.fmu: recorded column names are "
            "not unique: ['U1_applied']; map the FMU's outputs to other port names (got ")):
        build_diagram(cfg, "pd", "ideal", fmu_path=fmu_path())


def test_an_unusable_block_fmu_is_exit_2_with_one_line(broken, tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f'[blocks.allocation]\nfmu = "{broken["binaryless"]}"\n'
                   'map = {{ U1 = "thrust" }}\n'.replace("{{", "{").replace("}}", "}"))
    with pytest.raises(ConfigError, match="no binary for this platform"):
        load_config(cfg)
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", str(cfg),
                       "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    assert "'blocks.allocation.fmu'" in err and "Binaryless.fmu" in err
    assert not (tmp_path / "out").exists()


def test_a_block_fmu_that_cannot_be_instantiated_is_exit_2_with_one_line(controller_fmus,
                                                                          tmp_path, capsys):
    """Its model description's GUID is not its binary's: fmi2Instantiate fails
    in the probe (a forked child, as the plant's), before any folder exists."""
    rewritten(controller_fmus[2], tmp_path / "BadToken.fmu", description=lambda text: re.sub(
        r'guid="[^"]*"', 'guid="{00000000-0000-0000-0000-000000000000}"', text))
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[simulation]\nstop_time = 0.3\n[blocks.controller]\nfmu = "BadToken.fmu"\n')
    status = cli.main(["run", "--preset", "pd", "--scenario", "ideal", "--config", str(cfg),
                       "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "'blocks.controller.fmu': cannot be used: BadToken.fmu: fmi2Instantiate failed" in err
    assert "does not match" in err and not (tmp_path / "out").exists()
