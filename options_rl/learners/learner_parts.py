"""The parts of an OptionSelectors' learner, for inspection (SB3's `model.replay_buffer`,
`model.policy.optimizer`): its mixer, buffers, leniency table, optimiser, update count and loss."""

from __future__ import annotations

import torch

from options_rl.learners.algorithms.independent import IndependentLearner
from options_rl.learners.algorithms.mixing import MixingLearner
from options_rl.learners.algorithms.registry import Learner


class LearnerParts:
    """Read-only views of a model's `learner` (an IndependentLearner or a MixingLearner)."""

    learner: Learner

    @property
    def mixer(self) -> torch.nn.Module | None:
        """The mixing learner's mixer (VDN or QMIX), or None for independent learners."""
        return self.learner.mixer if isinstance(self.learner, MixingLearner) else None

    @property
    def joint_buffer(self):
        """The mixers' joint replay buffer (one row per joint decision), or None."""
        return self.learner.joint_buffer if isinstance(self.learner, MixingLearner) else None

    @property
    def buffers(self) -> list:
        """The independent learners' replay buffers, one per agent (empty for mixers)."""
        return self.learner.buffers if isinstance(self.learner, IndependentLearner) else []

    @property
    def leniency(self):
        """The lenient learners' temperature table, or None."""
        return self.learner.leniency if isinstance(self.learner, IndependentLearner) else None

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        """The learner's Adam optimiser."""
        return self.learner.optimizer

    @property
    def updates_done(self) -> int:
        """Gradient steps taken so far."""
        return self.learner.updates_done

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0):
        """The learner's loss on a batch (IndependentLearner.loss, MixingLearner.loss).

        Args:
            batch: a sampled batch of tensors by field (see the learner's `batch_at`).
            progress_remaining: 1 at the start of training, 0 at its end (for the schedules).
        """
        loss = getattr(self.learner, "loss", None)
        if loss is None:
            raise AttributeError(f"the {type(self.learner).__name__} learner has no loss to inspect")
        return loss(batch, progress_remaining)
