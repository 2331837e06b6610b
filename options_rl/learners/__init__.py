"""Per-agent option selectors (DQN-style, from SB3 parts): networks, replay, algorithm."""

from options_rl.learners.buffers import OptionReplayBuffer, PrioritizedOptionReplayBuffer, SumTree
from options_rl.learners.config import SelectorConfig
from options_rl.learners.networks import StackedQNetwork
from options_rl.learners.selectors import OptionSelectors, hysteretic_weights

__all__ = ["OptionReplayBuffer", "OptionSelectors", "PrioritizedOptionReplayBuffer", "SelectorConfig",
           "StackedQNetwork", "SumTree", "hysteretic_weights"]
