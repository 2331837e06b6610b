"""Option selectors (DQN-style, from SB3 parts): `OptionSelectors` is the entry (train on an env
with `learn`, act with `predict`, `save` / `load`), `evaluate_selectors` plays greedy episodes,
`SeedBatch` trains several seeds of one config as one computation, and `OptionDQN` /
`OptionReplayBuffer` make SB3's DQN learn semi-MDP values on an `OptionWrapper`. The parts
(controller, exploration, collector, learners, buffers, files) live in their own modules."""

from options_rl.learners.buffers import OptionReplayBuffer, PrioritizedOptionReplayBuffer
from options_rl.learners.callbacks import ProgressBarCallback, SelectorCallback
from options_rl.learners.config import SelectorConfig
from options_rl.learners.evaluation import evaluate_selectors
from options_rl.learners.learner_base import NonFiniteTrainingError
from options_rl.learners.option_dqn import OptionDQN
from options_rl.learners.seed_batch import SeedBatch
from options_rl.learners.selectors import OptionSelectors

__all__ = [
    "NonFiniteTrainingError",
    "OptionDQN",
    "OptionReplayBuffer",
    "OptionSelectors",
    "PrioritizedOptionReplayBuffer",
    "ProgressBarCallback",
    "SeedBatch",
    "SelectorCallback",
    "SelectorConfig",
    "evaluate_selectors",
]
