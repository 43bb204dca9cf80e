"""Shared fixtures: where the real CARMEN logs are (``pslam.io.datasets``), skipping when absent."""
import pytest

from pslam.io.datasets import ENV_VAR, datasets_dir


@pytest.fixture(scope="session")
def carmen_dir():
    """The ``carmen/`` folder of the data sets; the test is skipped, saying so, when it is missing."""
    base = datasets_dir()
    if base is None:
        pytest.skip(f"data sets not found (../shared/datasets beside the checkout, or ${ENV_VAR})")
    return base / "carmen"
