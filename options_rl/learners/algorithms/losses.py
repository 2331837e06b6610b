"""What the learners' losses share: the value of the best allowed option at s' (TD targets),
elementwise losses, their weighted mean and the hysteretic weighting."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch.nn import functional

from options_rl.learners.acting.exploration import masked_argmax


def hysteretic_weights(td: torch.Tensor, weight_when_over: float) -> torch.Tensor:
    """1 where the target is at or above Q (td >= 0), `weight_when_over` where Q over-estimates it."""
    if weight_when_over == 1.0:
        return torch.ones_like(td)
    return torch.where(td < 0, torch.full_like(td, weight_when_over), torch.ones_like(td))


def elementwise_loss(td: torch.Tensor, kind: str) -> torch.Tensor:
    """Per-sample loss of TD errors: "mse" td^2, "huber" torch's Huber loss with delta 1."""
    if kind == "huber":
        return functional.huber_loss(td, torch.zeros_like(td), reduction="none", delta=1.0)
    if kind == "mse":
        return td**2
    raise ValueError(f"loss={kind!r}: must be 'mse' or 'huber'")


def mean_weighted_loss(td: torch.Tensor, weight: torch.Tensor, kind: str) -> torch.Tensor:
    """The mean over the last axis of weight * loss(td): td, weight [..., M] -> [...], one loss per
    agent (independent learners) or per team (mixers); the one reduction every learner uses."""
    return (weight * elementwise_loss(td, kind)).mean(dim=-1)


def target_copy_due(target: str, updates_done: int, interval: int) -> bool:
    """Whether the target network is copied after gradient step `updates_done` (never for "mc")."""
    return target != "mc" and updates_done % interval == 0


@torch.no_grad()
def best_next_values(
    q_net: torch.nn.Module,
    q_target: torch.nn.Module,
    next_obs: torch.Tensor,
    mask_fn: Callable[[np.ndarray], np.ndarray] | None,
    double_q: bool,
) -> torch.Tensor:
    """max over the options allowed at s' of Q_target(s', o') for G stacked agents: next_obs
    [G, M, D] -> [G, M]. With double_q the online network picks o' and the target values it.
    Where no option may start (as at a terminal state) the value is 0: there is nothing to
    bootstrap from (not the -inf of an empty max, nor the value of a forbidden option)."""
    device = next_obs.device
    next_q = q_target(next_obs)
    mask = None if mask_fn is None else torch.as_tensor(mask_fn(next_obs.cpu().numpy()), device=device)
    if double_q:
        online = q_net(next_obs)
        mask_np = None if mask is None else mask.cpu().numpy()
        best = torch.as_tensor(masked_argmax(online.cpu().numpy(), mask_np), device=device)[..., None]
        value = next_q.gather(-1, best).squeeze(-1)
    elif mask is not None:
        value = next_q.masked_fill(~mask, -torch.inf).max(dim=-1).values
    else:
        value = next_q.max(dim=-1).values
    if mask is not None:
        value = torch.where(mask.any(dim=-1), value, torch.zeros_like(value))
    return value
