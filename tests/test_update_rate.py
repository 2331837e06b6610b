"""Fractional updates_per_episode accumulate over batches, and a learn() that would never take a
gradient step is refused (a rate was rounded per batch: 0.4 or 0.5 with 1-episode batches never trained)."""

from __future__ import annotations

import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.training_schedule import updates_between
from tests.tiny_parallel_envs import line_options, line_world


@pytest.mark.parametrize(
    ("rate", "batch", "per_batch"),
    [
        (0.4, 1, [0, 0, 1, 0, 1, 0, 0, 1, 0, 1]),  # 2 in every 5 episodes
        (0.5, 1, [0, 1] * 5),
        (0.5, 3, [1, 2, 1, 2, 1, 2, 1, 2, 1, 2]),  # 1.5 per batch
        (0.5, 5, [2, 3] * 5),
        (2.0, 5, [10] * 10),  # a whole product: the same every batch, as before
        (1.0, 50, [50] * 10),
    ],
)
def test_a_fractional_rate_accumulates_to_rate_times_episodes(rate, batch, per_batch):
    steps = [updates_between(rate, e - batch, e) for e in range(batch, 11 * batch, batch)]
    assert steps == per_batch
    assert sum(steps) == int(rate * 10 * batch)  # floor(rate * episodes) steps after every batch


def model(rate: float, batch: int, learning_starts: int = 1) -> OptionSelectors:
    config = SelectorConfig(
        n_parallel_episodes=batch, learning_starts=learning_starts, batch_size=2, updates_per_episode=rate
    )
    return OptionSelectors(line_world, line_options(), config, seed=0)


def test_learn_takes_the_accumulated_steps_with_one_episode_batches():
    trained = model(0.4, 1).learn(10)
    assert trained.updates_done == 4  # round(0.4) = 0 per batch took none


def test_a_learn_that_would_never_train_is_refused():
    with pytest.raises(ValueError, match=r"learn\(2\): with updates_per_episode=0.4.*no gradient step"):
        model(0.4, 1).learn(2)
    with pytest.raises(ValueError, match=r"learning_starts=100 .*no gradient step"):
        model(1.0, 4, learning_starts=100).learn(20)
