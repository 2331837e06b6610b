"""Elementwise losses and the hysteretic weighting shared by the learners."""

from __future__ import annotations

import torch
from torch.nn import functional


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
