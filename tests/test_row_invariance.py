"""A row's action, termination and initiation never depend on the rows computed beside it:
the same rows give the same bits alone, inside 12,000 rows, and at any offset (what seeds
trained as one batch, replayed checkpoints and resumed runs rely on, on every CPU)."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.options import MLPPolicy, Option, SensorThreshold
from options_rl.options.dense import tanh32_array

pytestmark = pytest.mark.determinism

SIZES = [1, 2, 3, 7, 8, 15, 16, 63, 64, 80, 255, 256, 257, 400, 1000, 4000, 6000, 11999]


def assert_row_invariant(fn, obs: np.ndarray) -> None:
    full = np.asarray(fn(obs))
    for n in SIZES:
        for start in (0, len(obs) - n, (len(obs) - n) // 3):
            part = np.asarray(fn(obs[start : start + n]))
            assert np.array_equal(part, full[start : start + n]), (n, start)


def skill_mlp(rng: np.random.Generator) -> MLPPolicy:
    sizes = [20, 16, 2]
    weights = [rng.normal(0, 2, (a, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    biases = [rng.normal(0, 1, b) for b in sizes[1:]]
    return MLPPolicy(weights, biases, input_indices=list(range(2, 22)))


def test_mlp_skills_act_on_a_row_alone_as_inside_any_batch():
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (12000, 24)).astype(np.float32)
    for activation in ("tanh", "relu", "identity"):
        policy = skill_mlp(rng)
        policy = MLPPolicy(policy.weights, policy.biases, activation=activation, input_indices=policy.input_indices)
        assert_row_invariant(policy, obs)
    # and as rows of a [B, N, D] batch: the leading shape does not matter either
    policy = skill_mlp(rng)
    np.testing.assert_array_equal(policy(obs.reshape(1500, 8, 24)).reshape(12000, 2), policy(obs))


def test_the_kernel_computes_the_mlp_it_describes():
    rng = np.random.default_rng(1)
    policy = skill_mlp(rng)
    obs = rng.uniform(-1, 1, (500, 24)).astype(np.float64)
    x = obs[:, 2:22]
    for w, b in zip(policy.weights, policy.biases):
        x = np.tanh(x @ w.astype(np.float64) + b)
    np.testing.assert_allclose(policy(obs), x, atol=2e-5)


def test_the_kernels_tanh_is_within_4e_7_of_tanh_and_odd_and_bounded():
    x = np.linspace(-20, 20, 400_001).astype(np.float32)
    y = tanh32_array(x)
    assert np.abs(y - np.tanh(x.astype(np.float64))).max() < 4e-7
    np.testing.assert_array_equal(y, -tanh32_array(-x))
    assert np.abs(y).max() <= 1.0 and y.dtype == np.float32


def test_sb3_options_act_on_a_row_alone_as_inside_any_batch():
    import gymnasium as gym
    from stable_baselines3 import DQN, PPO

    obs = np.random.default_rng(2).normal(size=(12000, 3)).astype(np.float32)
    ppo = Option.from_sb3(PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0), name="ppo")
    assert_row_invariant(ppo.act_batch, obs)
    dqn = Option.from_sb3(DQN("MlpPolicy", gym.make("CartPole-v1"), seed=0), name="dqn")
    assert_row_invariant(dqn.act_batch, np.random.default_rng(3).normal(size=(12000, 4)).astype(np.float32))
    assert ppo.act(obs[0]).shape == (1,) and dqn.act_batch(np.zeros((0, 4), np.float32)).shape == (0,)


def scripted_towards_origin(obs: np.ndarray) -> np.ndarray:
    return -np.clip(np.asarray(obs)[..., :2] * 3.0, -1, 1)


scripted_towards_origin.batched = True  # type: ignore[attr-defined]


def test_scripted_options_and_predicates_decide_on_a_row_alone():
    obs = np.random.default_rng(4).uniform(-1, 1, (12000, 6)).astype(np.float32)
    option = Option(
        scripted_towards_origin,
        name="home",
        termination=SensorThreshold([0, 1], 0.9),
        initiation=SensorThreshold([2, 3, 4], 0.1),
    )
    for fn in (option.act_batch, option.terminates_batch, option.can_start_batch):
        assert_row_invariant(fn, obs)
