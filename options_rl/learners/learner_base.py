"""What both learner families share: the optimiser, its schedules, and the finite checks."""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.config import SelectorConfig


class NonFiniteTrainingError(RuntimeError):
    """A loss or a parameter became NaN or infinite; the update that would apply it was not taken."""


class GradientLearner:
    """Adam over the given parameters, with the config's learning-rate and hysteresis schedules."""

    def __init__(self, config: SelectorConfig, parameters: Iterable[torch.nn.Parameter]) -> None:
        self.config = config
        self.parameters = list(parameters)
        self.optimizer = torch.optim.Adam(self.parameters, lr=config.learning_rate, fused=True)
        final_lr = config.learning_rate if config.learning_rate_final is None else config.learning_rate_final
        self.lr_schedule = LinearSchedule(config.learning_rate, final_lr, 1.0)
        final_h = config.hysteretic_weight if config.hysteretic_weight_final is None else config.hysteretic_weight_final
        self.hysteresis_schedule = LinearSchedule(config.hysteretic_weight, final_h, 1.0)
        self.updates_done = 0

    def set_learning_rate(self, progress_remaining: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr_schedule(progress_remaining)

    def apply(self, loss: torch.Tensor) -> float:
        """One gradient step on `loss`; refuses a non-finite loss before touching the parameters."""
        value = loss.item()
        if not math.isfinite(value):
            raise NonFiniteTrainingError(
                f"the loss is {value} at update {self.updates_done + 1}; the parameters "
                "are left at their last finite values"
            )
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.updates_done += 1
        return value

    def check_parameters(self) -> None:
        """Raise NonFiniteTrainingError if any parameter is NaN or infinite."""
        for p in self.parameters:
            if not bool(torch.isfinite(p).all()):
                raise NonFiniteTrainingError(
                    f"a parameter of shape {tuple(p.shape)} became non-finite by update {self.updates_done}"
                )
