"""evaluate_selectors: SB3's `evaluate_policy` for option selectors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from options_rl.learners.env_setup import RunnerSettings, as_runner
from options_rl.learners.selectors import OptionSelectors
from options_rl.options import Option
from options_rl.validation import check_int
from options_rl.wrappers import BatchedOptionRunner, ParallelOptionWrapper

MAX_EVAL_EPISODES = 1_000_000


def evaluate_selectors(
    model: OptionSelectors,
    env: Any = None,
    n_eval_episodes: int = 10,
    *,
    options: Sequence[Option] | None = None,
    seed: int = 10_000,
    return_episode_rewards: bool = False,
) -> tuple[float, float] | list[float]:
    """Greedy episodes of `model`, every agent choosing its best allowed option.

    Args:
        model: the selectors.
        env: where to play: anything OptionSelectors takes (a runner, an env or a factory,
            with `options` or the model's own), None: the model's runner. Built here, it runs
            the model's n_parallel_episodes copies with the model's decision settings.
        n_eval_episodes: episodes to play, in batches of the env's n_envs (the first
            n_eval_episodes returns are kept).
        options: the options, where `env` is not a runner (default: the model's).
        seed: batch k is reset with seed + k: the same episodes for every model.
        return_episode_rewards: return every episode's team return instead of (mean, std).
    Returns:
        (mean, std) of the undiscounted team returns, or their list [n_eval_episodes].
    """
    n = check_int("n_eval_episodes", n_eval_episodes, 1, MAX_EVAL_EPISODES)
    if env is None:
        runner = model.runner
    else:
        if options is None and not isinstance(env, (BatchedOptionRunner, ParallelOptionWrapper)):
            options = model.runner.options
        runner = as_runner(env, options, model.config, RunnerSettings.of(model.runner))
    returns: list[float] = []
    batch = 0
    while len(returns) < n:
        returns.extend(model.evaluate(runner, seed=seed + batch).tolist())
        batch += 1
    returns = returns[:n]
    if return_episode_rewards:
        return returns
    return float(np.mean(returns)), float(np.std(returns))
