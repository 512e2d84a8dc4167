"""Fixtures shared by the end-to-end modules of tests/cosim."""
import pytest

from cosim import default_config


@pytest.fixture(scope="session")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()


@pytest.fixture(scope="session")
def paper_runs(fmu_path):
    """The full 30 s runs of ``quadcosim compare``'s main table with the
    defaults (every preset in ideal and disturbed), once."""
    from cosim.experiment.comparison import run_comparison
    return run_comparison(default_config().replace(compare__scenarios=["ideal", "disturbed"],
                                                   compare__robustness=[]), fmu_path, jobs=2)
