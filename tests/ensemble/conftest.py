import pytest


@pytest.fixture(scope="session")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()
