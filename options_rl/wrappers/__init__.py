"""Option wrappers: Gymnasium (single agent), PettingZoo (parallel), and batched semi-MDP rollouts."""

from options_rl.wrappers.batched_options import BatchedOptionRunner, DecisionPoint, ObservationChanged
from options_rl.wrappers.option_wrapper import OptionWrapper
from options_rl.wrappers.parallel_option_wrapper import ParallelEnvAsBatched, ParallelOptionWrapper

__all__ = [
    "BatchedOptionRunner",
    "DecisionPoint",
    "ObservationChanged",
    "OptionWrapper",
    "ParallelEnvAsBatched",
    "ParallelOptionWrapper",
]
