"""Above-median replay: a mixer's batches draw a share of their rows from the team decisions
whose return beats the replay's median, checked against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.data.joint_buffer import JointReplayBuffer
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from tests.tiny_parallel_envs import LineWorld, line_options


def _extend(buffer: JointReplayBuffer, returns: list[float]) -> JointReplayBuffer:
    """Append one zero decision per return (only the returns matter here)."""
    m, n_agents = len(returns), buffer.actions.shape[1]
    buffer.extend(
        np.zeros((m, n_agents, buffer.observations.shape[2]), np.float32),
        np.zeros((m, n_agents), np.int64),
        np.zeros((m, buffer.states.shape[1]), np.float32),
        np.asarray(returns, np.float32),
    )
    return buffer


def _buffer(returns: list[float], capacity: int = 8) -> JointReplayBuffer:
    return _extend(JointReplayBuffer(capacity, n_agents=2, obs_dim=3, state_dim=4), returns)


def test_the_slots_above_the_median_by_hand():
    assert _buffer([0.0, 0.5, 0.5, 1.0, 0.75]).above_median_slots().tolist() == [3, 4]  # median 0.5
    assert _buffer([0.75] * 6).above_median_slots().tolist() == []  # nobody beats the median
    assert _buffer([0.0, 1.0]).above_median_slots().tolist() == [1]  # median 0.5


def test_the_slots_follow_the_contents():
    buffer = _buffer([0.0, 0.0, 0.0, 1.0], capacity=4)
    assert buffer.above_median_slots().tolist() == [3]
    # the ring overwrites slots 0-1: returns [1, 0.5, 0, 1], median 0.75, slots 0 and 3 beat it
    _extend(buffer, [1.0, 0.5])
    assert buffer.above_median_slots().tolist() == [0, 3]
    restored = JointReplayBuffer(4, 2, 3, 4)
    restored.restore(buffer.state())
    assert restored.above_median_slots().tolist() == [0, 3]


def _mixing_model(share: float) -> OptionSelectors:
    env = VectorParallelEnv([lambda: LineWorld(n_agents=2, length=3, starts=[0, 2], max_cycles=10)])
    runner = BatchedOptionRunner(env, line_options(max_steps=2), decision_mode="fixed", period=2)
    config = SelectorConfig(
        mixer="vdn", n_parallel_episodes=1, learning_starts=1, batch_size=8, above_median_replay=share
    )
    return OptionSelectors(runner, config=config, seed=0)


def test_a_quarter_of_each_batch_comes_from_the_better_decisions():
    model = _mixing_model(0.25)
    _extend(model.learner.joint_buffer, [0.75] * 19 + [1.0])  # one decision beats the median (0.75)
    counts = np.zeros(20)
    for _ in range(2000):
        inds = model.learner.sample_indices()
        assert inds is not None and len(inds) == 8
        assert inds[-2:].tolist() == [19, 19]  # round(0.25 * 8) = 2 rows, placed last
        counts += np.bincount(inds, minlength=20)
    # the other 6 rows uniform over all 20 slots: slot 19 expects 2000 * (2 + 6 / 20) = 4,600 draws
    assert counts[19] == pytest.approx(4600, rel=0.05)
    assert counts[:19].mean() == pytest.approx(2000 * 6 / 20, rel=0.05)


def test_without_a_better_decision_the_batch_is_the_uniform_one():
    plain, shared = _mixing_model(0.0), _mixing_model(0.25)
    for model in (plain, shared):
        _extend(model.learner.joint_buffer, [0.5] * 20)
    for _ in range(5):
        a, b = plain.learner.sample_indices(), shared.learner.sample_indices()
        assert a is not None and b is not None
        assert a.tolist() == b.tolist()


def test_above_median_replay_needs_a_mixer():
    with pytest.raises(ValueError, match=r"above_median_replay=0.25: .*mixer: vdn or qmix"):
        SelectorConfig(above_median_replay=0.25)
    with pytest.raises(ValueError, match=r"above_median_replay=1.5"):
        SelectorConfig(mixer="qmix", above_median_replay=1.5)
