"""What every learner shares: how it is built (LearnerContext), the optimiser with its
schedules, gradient clipping, and the finite checks."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.config import SelectorConfig
from options_rl.learners.networks.q_networks import StackedQNetwork

# observations [..., D] -> the options allowed there [..., K] (bool)
MaskFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LearnerContext:
    """Everything a learner is built from (the learner registry builds `cls(context)`).

    Attributes:
        config: the selector's hyperparameters.
        q_net: the agents' Q-networks, obs [N, M, D] -> [N, M, K] (a StackedQNetwork).
        q_target: their target copy (the learner copies q_net into it when due).
        observation_space: one agent's observation space (for SB3-style replay buffers).
        state_dim: S, the global state's size (1 where the mixer reads no state).
        rng: the model's numpy generator (replay sampling, leniency draws).
        generator: the model's torch generator (a mixer's initial weights).
        seed: the model's seed.
        mask_fn: the options' initiation sets at observations, or None where every option
            may always start (the max of TD targets runs over the allowed ones).
        device: where the networks and the sampled batches live.
    """

    config: SelectorConfig
    q_net: StackedQNetwork
    q_target: StackedQNetwork
    observation_space: spaces.Space
    state_dim: int
    rng: np.random.Generator
    generator: torch.Generator
    seed: int
    mask_fn: MaskFunction | None
    device: torch.device


class NonFiniteTrainingError(RuntimeError):
    """A loss or a parameter became NaN or infinite; the update that would apply it was not taken."""


def check_finite_loss(value: float, update: int, who: str = "") -> None:
    """Refuse a NaN or infinite loss at update number `update` (`who`: e.g. "seed 3: ")."""
    if not math.isfinite(value):
        raise NonFiniteTrainingError(
            f"{who}the loss is {value} at update {update}; the parameters are left at their last finite values"
        )


@torch.no_grad()
def clip_grad_norms_(parameters: Sequence[torch.Tensor], n_groups: int, max_norm: float | None) -> torch.Tensor | None:
    """Scale the gradients of each of `n_groups` groups so that the group's L2 norm is at most
    max_norm (torch's clip_grad_norm_, per group): every parameter's leading dimension holds the
    groups' blocks in order (N agents of a StackedQNetwork; 1 group: all parameters as one, as
    SB3 clips).

    Where a group may need clipping its norm is summed again in float64, so that it does not
    depend on the layout of the tensors it lies in (a seed alone or among S seeds; float32 sums
    of the same numbers in another order round differently). Returns the groups' norms
    [n_groups] before clipping, or None where max_norm is None (nothing is computed then).
    """
    if max_norm is None:
        return None
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return torch.zeros(n_groups, dtype=torch.float64)
    if n_groups == 1:
        norms = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))[None]
    else:
        norms = torch.linalg.vector_norm(torch.stack([g.view(n_groups, -1).norm(dim=1) for g in grads]), dim=0)
    # A norm well within the bound needs no clipping whatever its rounding (the factor is 1).
    if bool((norms < 0.999 * max_norm).all()):
        return norms.double()
    squares = sum(g.reshape(n_groups, -1).double().square().sum(dim=1) for g in grads)
    exact = torch.as_tensor(squares).sqrt()
    coefficients = (max_norm / (exact + 1e-6)).clamp(max=1.0)
    if bool((coefficients < 1.0).any()):  # (a factor of 1 leaves the gradient as it is)
        scale = coefficients.to(grads[0].dtype)
        for g in grads:
            g.view(n_groups, -1).mul_(scale.to(g.device)[:, None])
    return exact


class GradientLearner:
    """Adam over the given parameters, with the config's learning-rate and hysteresis schedules,
    and the members every learner has (see the Learner protocol in algorithms/registry.py)."""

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
        """The learning rate of the schedule at this point (1: the start of training, 0: its end)."""
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr_schedule(progress_remaining)

    def check_parameters(self) -> None:
        """Raise NonFiniteTrainingError if any parameter is NaN or infinite."""
        for p in self.parameters:
            if not bool(torch.isfinite(p).all()):
                raise NonFiniteTrainingError(
                    f"a parameter of shape {tuple(p.shape)} became non-finite by update {self.updates_done}"
                )
