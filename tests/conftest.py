"""The suite's order (the slowest test files first) and its temporary folder.

scripts/test.sh runs pytest-xdist with ``--dist loadfile``: whole files go to
the workers in collection order, so a long file collected last runs alone
at the end while the other worker idles. :data:`SLOWEST` (measured with
``pytest --durations``; docs/testing.md) are collected first, the rest in
their usual order; the order inside a file does not change. pytest-xdist
(3.7 on) would reorder the files by their number of tests
(``--loadscope-reorder``, its default): the controller turns that off.

Every process of the session (the workers, the commands they start, their
children) makes its temporary files in one folder of pytest's own temporary
folder (``TMPDIR``, set before the workers start): a process the tests kill
cannot remove its FMU copies, and those stay there, not in /tmp, where
pytest removes old sessions' folders. The ones left when the workers have
ended are named in the summary.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent

#: the test files that take longest (about 10 s or more on one core), slowest first:
#: ``pytest --durations=100`` of the whole suite in a fresh clone, summed per file
SLOWEST = (
    "compiled/test_cloop.py",
    "ensemble/test_cli.py",
    "cosim/test_end_to_end_oracle.py",
    "tuning/test_tune.py",
    "ccode/test_fmus.py",
    "report/test_pages.py",
    "ccode/test_ssp.py",
    "controllers/fuzzy/test_inference.py",
    "benchmarks/test_bench_figures.py",
    "benchmarks/test_bench.py",
    "analysis/test_linearize.py",
    "compiled/test_reliability.py",
    "commands/test_signals.py",
    "commands/test_compare.py",
    "pil/test_run.py",
    "controllers/test_surfaces.py",
    "estimation/test_consistency.py",
    "commands/test_bad_input.py",
    "fmu/model/test_physics.py",
    "ensemble/test_spec.py",
    "cosim/test_config_property.py",
    "gym/test_vector.py",
    "gym/test_failures.py",
    "controllers/fuzzy/test_tables.py",
    "analysis/test_linearize_options.py",
    "commands/test_compare_robustness.py",
    "commands/test_compare_output.py",
    "tuning/test_branches.py",
    "gym/test_bench_steps.py",
    "compiled/test_engine.py",
    "tuning/test_study.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {str(ROOT / name): i for i, name in enumerate(SLOWEST)}
    last = len(SLOWEST)
    items.sort(key=lambda item: rank.get(str(item.path), last))  # a stable sort


#: the session's temporary folder, in the controller's stash
_TMP = pytest.StashKey[Path]()


@pytest.hookimpl(trylast=True)  # after pytest's tmp_path plugin
def pytest_configure(config):
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has set TMPDIR
        return
    if hasattr(config.option, "loadscopereorder"):  # the files in SLOWEST's order
        config.option.loadscopereorder = False
    folder = config._tmp_path_factory.getbasetemp() / "tmp"
    folder.mkdir(exist_ok=True)
    os.environ["TMPDIR"] = tempfile.tempdir = str(folder)
    config.stash[_TMP] = folder


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """The folders left once the workers have ended (without workers, -n 0, this
    process still has its own FMU copies, removed when it exits)."""
    folder = config.stash.get(_TMP, None)
    if folder is None or not config.pluginmanager.has_plugin("dsession"):
        return
    left = sorted(p.name for p in folder.glob("quadcosim*"))
    if left:
        terminalreporter.write_line(f"temporary folders left by the tests' processes in "
                                    f"{folder}: {', '.join(left)}", yellow=True)
