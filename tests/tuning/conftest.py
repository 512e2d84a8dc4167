import pytest


@pytest.fixture(scope="session")
def fmu_path():
    from fmu import build_fmu
    return build_fmu()


@pytest.fixture(scope="module")
def client():
    """A local cluster of two worker processes, as ``quadcosim tune`` starts."""
    from cosim.ensemble.runner import dask_client
    with dask_client(workers=2) as c:
        yield c
