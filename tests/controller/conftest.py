"""The controller's tests: the stored hand model, a clean reading of the default grasp."""

import pytest
from hand_fixture import load


@pytest.fixture(scope="session")
def hand():
    """(HandKinematics, ctrl0 (14,), clean Observation at the default 5 cm sphere's grasp)."""
    return load()
