import pytest

from envs.multi_rover import RoverConfig


@pytest.fixture
def config() -> RoverConfig:
    return RoverConfig()
