from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces

from options_rl.envs.multi_rover import RoverConfig
from options_rl.options import OptionLibrary


@pytest.fixture(autouse=True, scope="session")
def sb3_log_folder(tmp_path_factory):
    """SB3's learn() without a logger of its own makes a folder in $SB3_LOGDIR (else the system's
    temp folder): keep the tests' ones in pytest's temp folder."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))
        yield


@pytest.fixture
def config() -> RoverConfig:
    return RoverConfig()


@pytest.fixture(scope="session")
def library(tmp_path_factory) -> Path:
    """A saved library of the four random rover skills (tests/test_wrappers.py)."""
    from tests.test_wrappers import rover_skills

    cfg = RoverConfig()
    lib = OptionLibrary(
        rover_skills(),
        observation_space=spaces.Box(0, 1, (cfg.obs_dim,), np.float32),
        action_space=spaces.Box(-1, 1, (2,), np.float32),
        env_config=cfg.to_dict(),
    )
    return lib.save(tmp_path_factory.mktemp("skills") / "skills.npz")
