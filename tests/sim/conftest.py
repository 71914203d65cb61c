import pytest

from vehnav.sim.library import SCENARIOS
from vehnav.sim.scenario import build


@pytest.fixture(scope="session")
def paper_built():
    """The whole paper scenario (dynamics + truth), built once per session."""
    return build(SCENARIOS["paper"]())


@pytest.fixture(scope="session")
def paper_start():
    """The first 150 s of the paper scenario: static alignment, then the outage-1 launch."""
    return build(SCENARIOS["paper"](), duration_s=150.0)
