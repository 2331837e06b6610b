"""The Q-networks that scored best on validation so far, kept beside the ones training updates
(SB3's EvalCallback keeps its best model the same way): a run tests and delivers them where
its settings say so, and the checkpoint carries them, so a resumed run keeps the same ones.

Only the acting networks are kept: the target network, the mixer and the optimiser go on as
training left them (a kept team acts per agent, on its own Q-network).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch


@dataclass(frozen=True)
class KeptNetworks:
    """A copy of the Q-networks' parameters and the validation score they were kept for.

    Attributes:
        score: the validation score (mean greedy return) that made them the best so far.
        episodes: training episodes done when they were kept.
        state: the Q-networks' state dict (copied tensors, on the networks' device).
    """

    score: float
    episodes: int
    state: dict[str, torch.Tensor]

    def to_json(self) -> dict[str, Any]:
        """The checkpoint's JSON record (the tensors go with the checkpoint's parameters)."""
        return {"score": self.score, "episodes": self.episodes}

    @classmethod
    def from_json(cls, data: Any, state: Any, source: str) -> KeptNetworks:
        """The record `to_json` wrote, with its tensors; ValueError naming a bad entry."""
        if not isinstance(data, dict) or set(data) != {"score", "episodes"}:
            raise ValueError(f"{source}: kept_networks={data!r} is not a record of score and episodes")
        score, episodes = data["score"], data["episodes"]
        if isinstance(score, bool) or not isinstance(score, (int, float)) or not math.isfinite(score):
            raise ValueError(f"{source}: the kept networks' score {score!r} is not a finite number")
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
            raise ValueError(f"{source}: the kept networks' episodes {episodes!r} is not a count")
        if not isinstance(state, dict):
            raise ValueError(f"{source}: the kept networks' parameters are missing")
        return cls(float(score), episodes, dict(state))


def copy_of(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The module's parameters and buffers as detached copies."""
    return {name: value.detach().clone() for name, value in net.state_dict().items()}


def keep_if_better(kept: KeptNetworks | None, net: torch.nn.Module, score: float, episodes: int) -> KeptNetworks | None:
    """A copy of `net` when `score` beats the kept one's (or none is kept yet), else `kept`.
    A tie keeps the earlier networks; a score that is not finite is refused."""
    if not math.isfinite(score):
        raise ValueError(f"validation score {score!r} is not finite: nothing to compare it with")
    if kept is not None and score <= kept.score:
        return kept
    return KeptNetworks(float(score), int(episodes), copy_of(net))


@contextlib.contextmanager
def acting_with(net: torch.nn.Module, kept: KeptNetworks) -> Iterator[None]:
    """Within the block `net` holds the kept parameters; after it, exactly its own again."""
    own = copy_of(net)
    net.load_state_dict(kept.state)
    try:
        yield
    finally:
        net.load_state_dict(own)
