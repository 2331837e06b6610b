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

from options_rl.evolution.batched_mlp import per_agent_forward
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
        """Run teams [B, N, n_params] (one per env of `env`, default the training env) for one
        episode; returns (G [B], every step's info)."""
        env = self.env if env is None else env
        obs = env.reset(seed=seed)
        infos, total = [], np.zeros(env.n_envs)
        while True:
            x = obs if self.input_indices is None else obs[..., self.input_indices]
            obs, reward, terminated, truncated, info = env.step(per_agent_forward(team_params, x, self.layer_sizes))
            total += reward
            infos.append(info)
            if np.logical_or(terminated, truncated).all():
                return total, infos

    def generation(self) -> np.ndarray:
        """One generation; returns the global reward of every episode played [n_envs]."""
        teams, params, seed = self.plan_generation()
        reward, infos = self.rollout(params, seed=seed)
        self.select(teams, self.credit(reward, infos))
        return reward

    # The steps of one generation, shared with CCEABatch (which runs them for several seeds).
    def plan_generation(self) -> tuple[np.ndarray, np.ndarray, int]:
        """This generation's teams [P, N] (indices into the populations), the parameters of the
        team in each env [n_envs, N, n_params] and the episodes' reset seed."""
        teams = form_teams(self.config.population_size, self.n_agents, self.rng)  # [P, N]
        agents = np.arange(self.n_agents)
        team_params = self.populations[agents[None, :], teams]  # [P, N, n_params]
        seed = int(self.rng.integers(2**31))
        return teams, np.repeat(team_params, self.envs_per_team, axis=0), seed

    def credit(self, reward: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        """Each member's fitness in every episode [B, N]: G, or D_i where difference rewards are given."""
        if self.difference_rewards is None:
            return np.repeat(reward[:, None], self.n_agents, axis=1)
        return self.difference_rewards(reward, infos)

    def select(self, teams: np.ndarray, credit: np.ndarray) -> None:
        """The next populations, from each team's mean credit over its envs (credit [n_envs, N])."""
        pop = self.config.population_size
        credit = credit.reshape(pop, self.envs_per_team, self.n_agents).mean(axis=1)  # [P teams, N]
        for a in range(self.n_agents):
            fitness = np.empty(pop)
            fitness[teams[:, a]] = credit[:, a]
            self.populations[a] = next_generation(self.populations[a], fitness, self.config, self.rng)
        self.generations_done += 1

    def champions(self) -> np.ndarray:
        """[N, n_params]: each population's last elite (next_generation keeps it in row 0)."""
        return self.populations[:, 0]


class CCEABatch:
    """S CCEA runs of one configuration (distinct seeds) as one computation: one env of S x B
    envs plays every run's generation (block s: run s's teams, reset from run s's own seed,
    the protocol's block seeds), then each run selects its own next populations. Each run
    makes the same draws in the same order as alone, so it evolves exactly as alone."""

    def __init__(self, runs: Sequence[CCEA], env: Any) -> None:
        if not runs:
            raise ValueError("CCEABatch needs at least one CCEA run")
        first = runs[0]

        def setup(run: CCEA) -> tuple[Any, ...]:
            indices = None if run.input_indices is None else tuple(run.input_indices.tolist())
            return run.layer_sizes, run.config, run.env.n_envs, indices, run.difference_rewards is None

        if any(setup(run) != setup(first) for run in runs[1:]):
            raise ValueError("CCEABatch: every run must have the same network, evolution config, envs and credit")
        self.block = first.env.n_envs
        if env.n_envs != len(runs) * self.block:
            raise ValueError(
                f"env has {env.n_envs} envs; {len(runs)} runs of {self.block} envs need {len(runs) * self.block}"
            )
        self.runs, self.env = list(runs), env

    def blocks(self, array: np.ndarray) -> list[np.ndarray]:
        """Run s's part [B, ...] of a fused array [S * B, ...]."""
        return [array[s * self.block : (s + 1) * self.block] for s in range(len(self.runs))]

    def generation(self) -> list[np.ndarray]:
        """One generation of every run; returns each run's episode rewards [B]."""
        plans = [run.plan_generation() for run in self.runs]
        params = np.concatenate([p[1] for p in plans])
        reward, infos = self.runs[0].rollout(params, seed=[p[2] for p in plans], env=self.env)
        credit = self.runs[0].credit(reward, infos)  # per env, so each block's is the run's own
        for run, (teams, _, _), c in zip(self.runs, plans, self.blocks(credit)):
            run.select(teams, c)
        return self.blocks(reward)
