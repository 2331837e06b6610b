"""Wiring of the CCEA baselines to the multi-rover domain (direct policies on the sparse reward)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from envs.multi_rover import BatchedRoverCore, RoverConfig
from envs.multi_rover.skills import difference_rewards
from options_rl.evolution import EvolutionConfig
from options_rl.evolution.ccea import CCEA

METHODS = {"ccea": "CCEA (G)", "ccea_d": "CCEA (D)"}


def make_ccea(
    config: RoverConfig, credit: str, seed: int, hidden: int = 16, evolution: EvolutionConfig | None = None
) -> CCEA:
    evo = evolution or EvolutionConfig()
    sizes = [config.obs_dim, hidden, 2]

    def d_rewards(reward: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        return difference_rewards(config, np.stack([i["positions"] for i in infos]))

    return CCEA(
        BatchedRoverCore(config, n_envs=evo.population_size),
        sizes,
        evo,
        seed=seed,
        difference_rewards=d_rewards if credit == "ccea_d" else None,
    )


def evaluate_team(config: RoverConfig, ccea: CCEA, n_episodes: int, seed: int) -> np.ndarray:
    """Global reward of the team of champions over n_episodes fresh episodes."""
    team = np.repeat(ccea.champions()[None], n_episodes, axis=0)
    reward, _ = ccea.rollout(team, seed=seed, env=BatchedRoverCore(config, n_envs=n_episodes))
    return reward


def run_ccea(
    config: RoverConfig,
    credit: str,
    seed: int,
    n_episodes: int,
    n_eval_episodes: int = 200,
    eval_every: int = 500,
    evolution: EvolutionConfig | None = None,
) -> dict[str, Any]:
    """Train until n_episodes episodes were played; returns per-episode rewards and evaluations."""
    ccea = make_ccea(config, credit, seed, evolution=evolution)
    start = time.perf_counter()
    rewards: list[np.ndarray] = []
    evals: dict[int, float] = {}
    played = 0
    while played < n_episodes:
        rewards.append(ccea.generation())
        played += ccea.episodes_per_generation
        if played % eval_every < ccea.episodes_per_generation or played >= n_episodes:
            evals[played] = float(evaluate_team(config, ccea, n_eval_episodes, 10_000 + seed).mean())
    return {
        "method": credit,
        "seed": seed,
        "rewards": np.concatenate(rewards)[:n_episodes],
        "evaluations": evals,
        "seconds": time.perf_counter() - start,
        "episodes_per_batch": ccea.episodes_per_generation,
    }


def ccea_job(credit: str, seed: int, n_episodes: int, init_sigma: float | None = None) -> dict[str, Any]:
    """A job for zoo.jobs: one CCEA run on the default rover task (init_sigma: the initial weight
    scale, default EvolutionConfig's, the one tuned for the skills)."""
    evolution = EvolutionConfig() if init_sigma is None else EvolutionConfig(init_sigma=init_sigma)
    return run_ccea(RoverConfig(), credit, seed, n_episodes, evolution=evolution)
