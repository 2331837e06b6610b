"""What both learner families share: the optimiser, its schedules, and the finite checks."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import torch
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.config import SelectorConfig


class NonFiniteTrainingError(RuntimeError):
    """A loss or a parameter became NaN or infinite; the update that would apply it was not taken."""


def check_finite_loss(value: float, update: int, who: str = "") -> None:
    """Refuse a NaN or infinite loss at update number `update` (`who`: e.g. "seed 3: ")."""
    if not math.isfinite(value):
        raise NonFiniteTrainingError(
            f"{who}the loss is {value} at update {update}; the parameters are left at their last finite values"
        )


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

    def sample(self, progress_remaining: float) -> Any:
        """A training batch, or None while the buffers are too small (each family's own)."""
        raise NotImplementedError

    def update(self, batch: Any, progress_remaining: float) -> float:
        """One gradient step on a sampled batch; the loss to report (each family's own)."""
        raise NotImplementedError

    def train_step(self, progress_remaining: float) -> float | None:
        """One update: the schedules' learning rate, a sampled batch and a gradient step on it;
        the loss, or None while the buffers are too small."""
        self.set_learning_rate(progress_remaining)
        batch = self.sample(progress_remaining)
        if batch is None:
            return None
        return self.update(batch, progress_remaining)

    def apply(self, loss: torch.Tensor) -> float:
        """One gradient step on `loss`; refuses a non-finite loss before touching the parameters."""
        value = loss.item()
        check_finite_loss(value, self.updates_done + 1)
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
