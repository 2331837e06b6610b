"""Population fitness from rollouts on any env with the batched protocol.

    env.reset(**reset_kwargs) -> obs [B, N, D]
    env.step(actions [B, N, A]) -> obs, reward [B], terminated [B], truncated [B], info

The B envs are split into P blocks of E = B / P: individual p drives every agent of the
envs p*E ... p*E + E - 1, so the whole population is one batched computation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from options_rl.evolution.batched_mlp import population_forward

StepScore = Callable[[np.ndarray, np.ndarray, dict[str, Any]], np.ndarray]


class BatchedEnv(Protocol):
    n_envs: int
    n_agents: int

    def reset(self, *args: Any, **kwargs: Any) -> np.ndarray: ...  # reset(**reset_kwargs) -> obs [B, N, D]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]: ...


def shared_policy_scores(
    env: BatchedEnv,
    params: np.ndarray,
    layer_sizes: Sequence[int],
    step_score: StepScore,
    *,
    input_indices: Sequence[int] | None = None,
    reset_kwargs: dict[str, Any] | None = None,
    activation: str = "tanh",
) -> np.ndarray:
    """Mean per-step score [P, E] of each individual on its E envs (all agents share its policy).

    step_score(obs, reward, info) -> [B] is called after every step; the episode runs until
    every env is done.
    """
    n_pop = len(params)
    if env.n_envs % n_pop:
        raise ValueError(f"env has {env.n_envs} envs, not a multiple of the population size {n_pop}")
    per = env.n_envs // n_pop
    obs = env.reset(**(reset_kwargs or {}))
    total = np.zeros(env.n_envs)
    steps = 0
    idx = None if input_indices is None else np.asarray(input_indices)
    while True:
        x = obs if idx is None else obs[..., idx]
        actions = population_forward(params, x.reshape(n_pop, per * env.n_agents, -1), layer_sizes, activation)
        obs, reward, terminated, truncated, info = env.step(actions.reshape(env.n_envs, env.n_agents, -1))
        total += step_score(obs, reward, info)
        steps += 1
        done = np.logical_or(terminated, truncated)
        if done.all():
            break
        if done.any():
            raise RuntimeError("shared_policy_scores needs envs that end together (lockstep episodes)")
    return (total / steps).reshape(n_pop, per)
