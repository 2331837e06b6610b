"""SB3's DQN on the option wrapper learns semi-MDP values: an option of k steps is discounted
by gamma^k (SB3's own buffer discounts every transition by gamma)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from options_rl.learners.algorithms.option_dqn import OptionDQN
from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.options import Option
from options_rl.wrappers import OptionWrapper
from tests.tiny_envs import StepLine, move_right

GAMMA = 0.5
OPTIONS = [Option(move_right, name="two", max_steps=2), Option(move_right, name="one", max_steps=1)]
# what DQN and QR-DQN learn the corridor with
LEARNING = dict(
    learning_starts=50,
    exploration_fraction=0.5,
    exploration_final_eps=0.3,
    train_freq=1,
    target_update_interval=25,
    learning_rate=3e-3,
)


def q_at_start(model) -> np.ndarray:
    obs = torch.as_tensor(np.eye(4, dtype=np.float32)[:1])
    with torch.no_grad():
        return model.q_net(obs).numpy()[0]


def test_dqn_on_the_option_wrapper_learns_gamma_to_the_k_values():
    # From 0, "two" reaches 2 after k = 2 steps with reward 0; from 2 either option reaches the
    # goal (3) in one step with reward 1. So Q(0, two) = gamma^2 * 1 = 0.25 (a gamma-discounted
    # DQN learns gamma * 1 = 0.5). Q(0, one) = gamma * V(1), V(1) = max(Q(1, two) = gamma * 1
    # inside the option, Q(1, one) = gamma * V(2) = 0.5) = 0.5, so Q(0, one) = 0.25 too.
    env = OptionWrapper(StepLine(), OPTIONS, gamma=GAMMA)
    model = OptionDQN("MlpPolicy", env, gamma=GAMMA, **LEARNING, policy_kwargs={"net_arch": [32]}, seed=0).learn(3000)
    np.testing.assert_allclose(q_at_start(model), [0.25, 0.25], atol=0.04)
    assert isinstance(model.replay_buffer, OptionReplayBuffer)
    durations = model.replay_buffer.durations[: model.replay_buffer.size(), 0]
    assert set(durations.tolist()) == {1, 2}


def test_the_buffer_takes_sb3s_arguments_and_refuses_a_missing_or_other_gamma():
    box, act = spaces.Box(0, 1, (4,), np.float32), spaces.Discrete(2)
    buffer = OptionReplayBuffer(100, box, act, device="cpu", n_envs=2, optimize_memory_usage=False, gamma=0.9)
    obs = np.zeros((2, 4), np.float32)
    buffer.add(obs, obs, np.array([0, 1]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), [{"option_duration": 3}, {}])
    assert buffer.durations[0].tolist() == [3, 1]
    sample = buffer.sample(64)
    np.testing.assert_allclose(np.unique(sample.discounts.numpy()), [0.9**3, 0.9], rtol=1e-6)
    with pytest.raises(ValueError, match="gamma=None"):
        OptionReplayBuffer(100, box, act)
    with pytest.raises(ValueError, match="the option wrapper discounts inside options by"):
        OptionDQN("MlpPolicy", OptionWrapper(StepLine(), OPTIONS, gamma=0.99), gamma=GAMMA)


def test_the_buffer_refuses_an_option_reward_discounted_with_another_gamma():
    box, act = spaces.Box(0, 1, (4,), np.float32), spaces.Discrete(2)
    buffer = OptionReplayBuffer(100, box, act, gamma=0.5)
    obs = np.zeros((1, 4), np.float32)
    buffer.add(obs, obs, np.array([0]), np.array([1.0]), np.array([0.0]), [{"option_duration": 2, "option_gamma": 0.5}])
    with pytest.raises(ValueError, match=r"discounts with gamma=0.99, the algorithm with gamma=0.5"):
        buffer.add(
            obs, obs, np.array([0]), np.array([1.0]), np.array([0.0]), [{"option_duration": 2, "option_gamma": 0.99}]
        )


@pytest.mark.slow
def test_qr_dqn_from_sb3_contrib_learns_gamma_to_the_k_values_with_the_option_buffer():
    from sb3_contrib import QRDQN

    env = OptionWrapper(StepLine(), OPTIONS, gamma=GAMMA)
    model = QRDQN(
        "MlpPolicy",
        env,
        gamma=GAMMA,
        replay_buffer_class=OptionReplayBuffer,
        replay_buffer_kwargs={"gamma": GAMMA},
        **LEARNING,
        policy_kwargs={"net_arch": [32], "n_quantiles": 11},
        seed=0,
    ).learn(3000)
    obs = torch.as_tensor(np.eye(4, dtype=np.float32)[:1])
    with torch.no_grad():
        q = model.policy.quantile_net(obs).mean(dim=1).numpy()[0]  # [K]: the mean over quantiles
    np.testing.assert_allclose(q, [0.25, 0.25], atol=0.05)  # gamma^2 * 1, as DQN's (plain gamma: 0.5)


def test_option_dqn_refuses_the_selectors_prioritized_buffer_by_name():
    from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer

    env = OptionWrapper(StepLine(), OPTIONS, gamma=GAMMA)
    with pytest.raises(ValueError, match="replay_buffer_class=PrioritizedOptionReplayBuffer is the selectors'"):
        OptionDQN("MlpPolicy", env, gamma=GAMMA, replay_buffer_class=PrioritizedOptionReplayBuffer)
