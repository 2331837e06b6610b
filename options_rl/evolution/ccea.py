"""Cooperative co-evolution (CCEA) of direct per-agent policies on the batched protocol.

One population per agent. Each generation every population is shuffled by its own random
permutation and team j is made of the j-th individual of every population, so every
individual plays in exactly one team (on `envs_per_team` episodes). Fitness is the team's
global reward G, or each member's difference reward D_i = G(z) - G(z_-i) when a
`difference_rewards` callable is given. Then tournaments on random pairs, the elite kept,
Gaussian mutation: the same operators as the skills' neuroevolution.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from options_rl.evolution.batched_mlp import PerAgentMLPs
from options_rl.evolution.neuroevolution import EvolutionConfig, initial_population, next_generation
from options_rl.options.mlp import n_params

# difference_rewards(global_reward [B], infos of every step) -> D [B, N]
DifferenceRewards = Callable[[np.ndarray, list[dict[str, Any]]], np.ndarray]


def form_teams(pop_size: int, n_agents: int, rng: np.random.Generator) -> np.ndarray:
    """[pop_size, n_agents]: team j takes individual teams[j, a] of population a (a permutation per column)."""
    return np.stack([rng.permutation(pop_size) for _ in range(n_agents)], axis=1)


class CCEA:
    """Co-evolve one MLP population per agent against the env's sparse team reward."""

    def __init__(
        self,
        env: Any,
        layer_sizes: Sequence[int],
        config: EvolutionConfig | None = None,
        *,
        seed: int = 0,
        input_indices: Sequence[int] | None = None,
        difference_rewards: DifferenceRewards | None = None,
    ) -> None:
        self.env = env
        self.config = config if config is not None else EvolutionConfig()
        self.layer_sizes = list(layer_sizes)
        self.n_agents = env.n_agents
        pop = self.config.population_size
        if env.n_envs % pop:
            raise ValueError(f"env has {env.n_envs} envs, not a multiple of the population size {pop}")
        self.envs_per_team = env.n_envs // pop
        self.rng = np.random.default_rng(seed)
        self.populations = np.stack(
            [initial_population(n_params(self.layer_sizes), self.config, self.rng) for _ in range(self.n_agents)]
        )  # [N, P, n_params]
        self.input_indices = None if input_indices is None else np.asarray(input_indices)
        self.difference_rewards = difference_rewards
        self.generations_done = 0

    @property
    def episodes_per_generation(self) -> int:
        return self.env.n_envs

    def rollout(
        self, team_params: np.ndarray, seed: int | None = None, env: Any = None
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Run teams [T, N, n_params] on the B envs of `env` (default the training env), team t
        on B / T consecutive envs, for one episode; returns (G [B], every step's info)."""
        env = self.env if env is None else env
        if env.n_envs % len(team_params):
            raise ValueError(f"{len(team_params)} teams cannot share {env.n_envs} envs equally")
        policies = PerAgentMLPs(team_params, self.layer_sizes, envs_per_team=env.n_envs // len(team_params))
        obs = env.reset(seed=seed)
        infos, total = [], np.zeros(env.n_envs)
        while True:
            x = obs if self.input_indices is None else obs[..., self.input_indices]
            obs, reward, terminated, truncated, info = env.step(policies(x))
            total += reward
            infos.append(info)
            if np.logical_or(terminated, truncated).all():
                return total, infos

    def generation(self) -> np.ndarray:
        """One generation; returns the global reward of every episode played [n_envs]."""
        pop = self.config.population_size
        teams = form_teams(pop, self.n_agents, self.rng)  # [P, N]
        agents = np.arange(self.n_agents)
        team_params = self.populations[agents[None, :], teams]  # [P, N, n_params], each on envs_per_team envs
        seed = int(self.rng.integers(2**31))
        reward, infos = self.rollout(team_params, seed=seed)
        if self.difference_rewards is None:
            credit = np.repeat(reward[:, None], self.n_agents, axis=1)
        else:
            credit = self.difference_rewards(reward, infos)
        credit = credit.reshape(pop, self.envs_per_team, self.n_agents).mean(axis=1)  # [P teams, N]
        for a in range(self.n_agents):
            fitness = np.empty(pop)
            fitness[teams[:, a]] = credit[:, a]
            self.populations[a] = next_generation(self.populations[a], fitness, self.config, self.rng)
        self.generations_done += 1
        return reward

    def champions(self) -> np.ndarray:
        """[N, n_params]: each population's last elite (next_generation keeps it in row 0)."""
        return self.populations[:, 0]
