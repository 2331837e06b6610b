"""The multi-agent controller: every agent's Q-network (stacked) and how agents choose options."""

from __future__ import annotations

import numpy as np
import torch

from options_rl.learners.acting.exploration import ExplorationPlan, epsilon_greedy, masked_argmax
from options_rl.learners.networks.q_networks import StackedQNetwork


class MultiAgentController:
    """Acting for N agents with K options: Q-values, greedy and exploring choices.

    Execution is decentralised: agent i's choice depends on its own observation only, through
    its own slice of the stacked Q-network.
    """

    def __init__(self, q_net: StackedQNetwork, device: torch.device | str = "cpu") -> None:
        self.q_net, self.device = q_net, torch.device(device)

    @property
    def n_agents(self) -> int:
        return self.q_net.n_agents

    @property
    def n_options(self) -> int:
        return self.q_net.n_options

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values [B, N, K] of every agent's network at obs [B, N, D]."""
        x = torch.as_tensor(np.ascontiguousarray(np.swapaxes(obs, 0, 1)), dtype=torch.float32, device=self.device)
        return self.q_net(x).cpu().numpy().swapaxes(0, 1)

    def greedy(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Greedy choices [B, N] among the options that the mask [B, N, K] allows (None: all)."""
        return masked_argmax(self.q_values(obs), mask)

    def explore(
        self,
        obs: np.ndarray,
        epsilon: float,
        rng: np.random.Generator,
        plan: ExplorationPlan | None = None,
        t: int = 0,
        mask: np.ndarray | None = None,
        deciding: np.ndarray | None = None,
    ) -> np.ndarray:
        """Exploring choices [B, N]: epsilon-greedy, overridden by the plan where it holds one
        (`deciding` [B, N]: the agents choosing now)."""
        return epsilon_greedy(self.q_values(obs), epsilon, rng, plan, t, mask, deciding)
