import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def runner():
    """One ngspice worker for the whole test session (each test still gets a clean circuit)."""
    from pendulab.analysis.runner import Runner

    r = Runner(timeout_s=120)
    yield r
    r.close()


@pytest.fixture
def mplcleanup():
    import matplotlib.pyplot as plt

    yield
    plt.close("all")
