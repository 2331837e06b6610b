"""Option wrappers: Gymnasium (single agent), PettingZoo (parallel), B copies of any
PettingZoo env as one batched env (in this process or in subprocess workers), batched semi-MDP
rollouts, and a team of agents choosing among their joint options."""

from options_rl.wrappers.agent_groups import AgentGroups
from options_rl.wrappers.async_vector_parallel_env import AsyncVectorParallelEnv, EnvWorkerError
from options_rl.wrappers.batched_options import BatchedOptionRunner
from options_rl.wrappers.decision_points import DecisionPoint, ObservationChanged
from options_rl.wrappers.group_options import group_options
from options_rl.wrappers.option_wrapper import OptionWrapper
from options_rl.wrappers.parallel_option_wrapper import ParallelOptionWrapper
from options_rl.wrappers.protocol import BatchedMultiAgentEnv
from options_rl.wrappers.team import TeamBatchedEnv, joint_options
from options_rl.wrappers.tuple_parallel_env import TupleParallelEnv
from options_rl.wrappers.vector_parallel_env import VectorParallelEnv

__all__ = [
    "AgentGroups",
    "AsyncVectorParallelEnv",
    "BatchedMultiAgentEnv",
    "BatchedOptionRunner",
    "DecisionPoint",
    "EnvWorkerError",
    "ObservationChanged",
    "OptionWrapper",
    "ParallelOptionWrapper",
    "TeamBatchedEnv",
    "TupleParallelEnv",
    "VectorParallelEnv",
    "group_options",
    "joint_options",
]
