"""Option selectors (DQN-style, from SB3 parts): `OptionSelectors` is the entry (train on an env
with `learn`, act with `predict`, `save` / `load`), `evaluate_selectors` plays greedy episodes,
`register_mixer` / `register_learner` add a mixer or a learner that configs name,
`SeedBatch` trains several seeds of one config as one computation, and `OptionDQN` /
`OptionReplayBuffer` make SB3's DQN learn semi-MDP values on an `OptionWrapper` (initiation sets masked, budgets in
env steps; `EnvStepBudget` gives any SB3 algorithm an env-step budget).

The parts live in packages by layer: `acting` (controller, exploration, callbacks), `data`
(transitions, collector, buffers, replay log), `algorithms` (the learner registry, the
independent and mixing learners with their one update each, over a seed stack; SB3's DQN on
options), `networks` (Q-networks, the mixer registry, seed stacking), `files` (checkpoints and
the model zip). `seed_batch` runs the ordinary update over several seeds at once."""

from options_rl.learners.acting.callbacks import ProgressBarCallback, SelectorCallback
from options_rl.learners.algorithms.env_step_budget import EnvStepBudget
from options_rl.learners.algorithms.learner_base import LearnerContext, NonFiniteTrainingError
from options_rl.learners.algorithms.option_dqn import OptionDQN
from options_rl.learners.algorithms.registry import Learner, register_learner
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer
from options_rl.learners.evaluation import evaluate_selectors
from options_rl.learners.networks.mixers import MixerSpec, register_mixer
from options_rl.learners.seed_batch import SeedBatch
from options_rl.learners.selectors import OptionSelectors

__all__ = [
    "EnvStepBudget",
    "Learner",
    "LearnerContext",
    "MixerSpec",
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
    "register_learner",
    "register_mixer",
]
