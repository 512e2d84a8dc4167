"""Branches of the command layer that the batteries do not reach: a
KeyboardInterrupt from elsewhere, an unexpected exception, an unreadable
file, a non-integer bound, signal handling outside the main thread, the
interruption message of a completed output, and a configuration that
cannot be linearised."""
from __future__ import annotations

import argparse
import threading

import pytest

from cosim.commands import cli, inputs, interrupt
from cosim.checks import ConfigError


def _args(main, command="run"):
    return argparse.Namespace(command=command, _main=main)


def test_a_keyboard_interrupt_from_elsewhere_is_reported_as_sigint(capsys):
    def main(args):
        raise KeyboardInterrupt

    assert cli._run(_args(main)) == 130
    assert capsys.readouterr().err.strip() == (
        "quadcosim run: interrupted by SIGINT; nothing was written")


def test_an_unexpected_exception_is_not_swallowed():
    def main(args):
        raise RuntimeError("a bug, with its traceback")

    with pytest.raises(RuntimeError, match="a bug, with its traceback"):
        cli._run(_args(main))


def test_an_unreadable_file_names_the_reason(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text("")
    real_open = open

    def no_permission(path, *a, **k):
        if str(path) == str(f):
            raise PermissionError(13, "Permission denied")
        return real_open(path, *a, **k)

    monkeypatch.setattr("builtins.open", no_permission)
    with pytest.raises(ConfigError, match=r"'--config': cannot be read: Permission denied"):
        inputs.input_file("--config", f)


@pytest.mark.parametrize("value, problem", [(2.5, "must be an integer"), (True, "must be an integer"),
                                            (0, "must be >= 1"), (11, r"must be at most 10 \(why\)")])
def test_bounded_names_the_bound(value, problem):
    with pytest.raises(ConfigError, match=problem):
        inputs.bounded("--n", value, 1, 10, "why")
    assert inputs.bounded("--n", 10, 1, 10) == 10


def test_signal_handlers_stay_as_they_are_outside_the_main_thread():
    seen = []

    def other_thread():
        with interrupt.handled():
            seen.append("ran")

    t = threading.Thread(target=other_thread)
    t.start()
    t.join()
    assert seen == ["ran"]


def test_the_message_of_an_interruption_after_the_output_is_complete(tmp_path):
    from cosim.results import OutputDir
    with interrupt.handled():
        out = OutputDir(tmp_path / "out")
        with out:
            (out.tmp / "summary.json").write_text("{}")
        interrupt.stage("printing")
        interrupt.watch(out)
        line = interrupt.message("run", interrupt.Interrupted(15))
    assert line == (f"quadcosim run: interrupted by SIGTERM while printing; the output in "
                    f"{tmp_path / 'out'} is complete")


def test_a_configuration_that_cannot_be_linearised_names_it(tmp_path, monkeypatch, capsys):
    import cosim.commands.linearize as command

    def refuse(*a, **k):
        raise ValueError("the hover point has no solution")

    monkeypatch.setattr(command, "analyse", refuse)
    out = tmp_path / "lin"
    assert cli.main(["linearize", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "argument '--config': cannot be linearised: the hover point has no solution" in err
    assert not out.exists()

    def config_error(*a, **k):
        raise ConfigError("trajectory.kind", "x", "bad")

    monkeypatch.setattr(command, "analyse", config_error)
    assert cli.main(["linearize", "--out", str(out)]) == 2
    assert "configuration key 'trajectory.kind': bad (got 'x')" in capsys.readouterr().err
