"""Option selectors (DQN-style, from SB3 parts): controller, exploration, collector, learners,
replay, persistence; `OptionSelectors` is the entry, `SeedBatch` trains several seeds of one
config as one computation."""

from options_rl.learners.buffers import JointReplayBuffer, OptionReplayBuffer, PrioritizedOptionReplayBuffer, SumTree
from options_rl.learners.callbacks import SelectorCallback
from options_rl.learners.config import SelectorConfig
from options_rl.learners.learner_base import NonFiniteTrainingError
from options_rl.learners.losses import hysteretic_weights
from options_rl.learners.networks import StackedQNetwork
from options_rl.learners.option_dqn import OptionDQN
from options_rl.learners.seed_batch import SeedBatch
from options_rl.learners.selectors import OptionSelectors

__all__ = [
    "JointReplayBuffer",
    "NonFiniteTrainingError",
    "OptionDQN",
    "OptionReplayBuffer",
    "OptionSelectors",
    "PrioritizedOptionReplayBuffer",
    "SeedBatch",
    "SelectorCallback",
    "SelectorConfig",
    "StackedQNetwork",
    "SumTree",
    "hysteretic_weights",
]
