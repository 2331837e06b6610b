"""Team-value mixers for centralised training with decentralised execution (VDN, QMIX).

Both are monotonic in every agent's Q-value, so each agent's greedy option under its own
Q-network is also greedy for the team value: execution stays per agent.
"""

from __future__ import annotations

import torch
from torch import nn


class _WeightedAgentSum(torch.autograd.Function):
    """agent_qs [M, N], w1 [M, N, E] -> [M, E] = torch.bmm(q[:, None], w1), with the weights'
    gradient computed the cheap way. For these shapes (one row per sample) torch's CPU bmm runs
    a scalar loop, and in bmm's backward the weights' gradient is such a bmm with one term per
    element (an outer product): the elementwise product gives the same values at a tenth of the
    cost. The forward and the agents' gradient (sums whose order a rewrite would change) stay bmm."""

    @staticmethod
    def forward(ctx, agent_qs: torch.Tensor, w1: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(agent_qs, w1)
        return torch.bmm(agent_qs.unsqueeze(1), w1).squeeze(1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        agent_qs, w1 = ctx.saved_tensors
        grad_qs = torch.bmm(grad.unsqueeze(1), w1.transpose(1, 2)).squeeze(1)
        return grad_qs, agent_qs.unsqueeze(2) * grad.unsqueeze(1)


def weighted_agent_sum(agent_qs: torch.Tensor, w1: torch.Tensor) -> torch.Tensor:
    """agent_qs [M, N], w1 [M, N, E] -> [M, E]: QMIX's first mixing layer before its bias,
    sum_i agent_qs[:, i] * w1[:, i], with torch.bmm's values and gradients."""
    return _WeightedAgentSum.apply(agent_qs, w1)


class VDNMixer(nn.Module):
    """Q_tot = sum_i Q_i (Sunehag et al. 2018)."""

    def forward(self, agent_qs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        return agent_qs.sum(dim=-1)


class QMixer(nn.Module):
    """QMIX (Rashid et al. 2018): Q_tot = w2(s)^T elu(W1(s)^T q + b1(s)) + b2(s), with W1, w2 >= 0
    (absolute values of hypernetwork outputs), so dQ_tot / dQ_i >= 0."""

    def __init__(
        self,
        n_agents: int,
        state_dim: int,
        embed_dim: int = 32,
        hyper_hidden: int = 64,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.n_agents, self.embed_dim = n_agents, embed_dim
        # nn.Linear initialises from torch's global RNG: seed it from `generator` inside a fork,
        # so the mixer is reproducible without touching the caller's global RNG state.
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator)) if generator is not None else None
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            self._build(state_dim, embed_dim, hyper_hidden)

    def _build(self, state_dim: int, embed_dim: int, hyper_hidden: int) -> None:
        n_agents = self.n_agents
        self.hyper_w1 = nn.Sequential(
            nn.Linear(state_dim, hyper_hidden), nn.ReLU(), nn.Linear(hyper_hidden, n_agents * embed_dim)
        )
        self.hyper_b1 = nn.Linear(state_dim, embed_dim)
        self.hyper_w2 = nn.Sequential(nn.Linear(state_dim, hyper_hidden), nn.ReLU(), nn.Linear(hyper_hidden, embed_dim))
        self.hyper_b2 = nn.Sequential(nn.Linear(state_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, 1))

    def mixing_weights(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The non-negative weights (W1 [M, N, E], w2 [M, E]) for states [M, S]."""
        w1 = torch.abs(self.hyper_w1(state)).view(-1, self.n_agents, self.embed_dim)
        w2 = torch.abs(self.hyper_w2(state))
        return w1, w2

    def forward(self, agent_qs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """agent_qs [M, N], state [M, S] -> Q_tot [M]."""
        if state is None:
            raise ValueError("QMixer needs the global state [M, S]")
        w1, w2 = self.mixing_weights(state)
        hidden = nn.functional.elu(weighted_agent_sum(agent_qs, w1) + self.hyper_b1(state))
        return (hidden * w2).sum(dim=-1) + self.hyper_b2(state).squeeze(-1)
