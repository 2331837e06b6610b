"""The multi-rover domain: config, batched core (the one source of dynamics), PettingZoo face."""

from pettingzoo import parallel_registry, register

from options_rl.envs.multi_rover.config import RoverConfig
from options_rl.envs.multi_rover.core import BatchedRoverCore
from options_rl.envs.multi_rover.gym_env import SingleRoverEnv
from options_rl.envs.multi_rover.multi_rover_v0 import MultiRoverParallelEnv, env, parallel_env, raw_env

ENV_ID = "MultiRover-v0"

if ENV_ID not in parallel_registry:
    register("parallel", ENV_ID, entry_point="options_rl.envs.multi_rover.multi_rover_v0:parallel_env")

__all__ = [
    "ENV_ID",
    "BatchedRoverCore",
    "SingleRoverEnv",
    "MultiRoverParallelEnv",
    "RoverConfig",
    "env",
    "parallel_env",
    "raw_env",
]
