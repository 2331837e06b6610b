"""Truncation is bootstrapped through for every target kind (hand computations): Monte Carlo
returns of independent learners end in the agent's value where its option ended, the team's
return ends in the mixer's value at the final state; termination adds nothing."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.acting.controller import MultiAgentController
from options_rl.learners.data.collector import SemiMDPCollector
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from tests.tiny_parallel_envs import LineWorld, line_options

G = 0.9


@pytest.fixture
def always_right(monkeypatch):
    monkeypatch.setattr(MultiAgentController, "explore", lambda self, obs, *a, **k: np.zeros(obs.shape[:2], int))


def _collector(n_agents: int, team: bool, max_cycles: int = 3, length: int = 30, bootstrap_truncation: bool = True):
    fns = [
        lambda: LineWorld(n_agents=n_agents, length=length, starts=[0] * n_agents, max_cycles=max_cycles, step_cost=0.1)
    ]
    runner = BatchedOptionRunner(VectorParallelEnv(fns), line_options(max_steps=2), gamma=G, decision_mode="fixed")
    model = OptionSelectors(runner, config=SelectorConfig(gamma=G, mixer="vdn" if team else "none"), seed=0)
    collector = SemiMDPCollector(
        runner, G, "mc", team=team, team_state=False, bootstrap_truncation=bootstrap_truncation
    )
    return collector, model


def test_a_truncated_mc_return_ends_in_the_agents_value(always_right):
    collector, model = _collector(1, team=False)
    seen = []

    def value(agent, next_obs):
        seen.append(next_obs.copy())
        return np.full(len(agent), 2.0)

    batch = collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None, value)
    # decisions at t = 0 (2 steps: -0.1 - 0.9 * 0.1) and t = 2 (1 step, -0.1, then truncated at t = 3)
    last = -0.1 + G * 2.0
    np.testing.assert_allclose(batch.agents.returns, [last, -0.1 - G * 0.1 + G**2 * last])  # rows run backwards
    assert len(seen) == 1
    np.testing.assert_allclose(seen[0], [[3 / 30, 1.0]])  # where the truncated option ended


def test_a_terminated_mc_return_adds_no_value(always_right):
    collector, model = _collector(1, team=False, max_cycles=10, length=3)

    def value(agent, next_obs):
        raise AssertionError("a terminated episode bootstraps from nothing")

    batch = collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None, value)
    np.testing.assert_allclose(batch.agents.returns, [0.9, -0.1 - G * 0.1 + G**2 * 0.9])


def test_truncated_mc_without_a_value_function_is_refused(always_right):
    collector, model = _collector(1, team=False)
    with pytest.raises(ValueError, match="truncated episodes need a value function"):
        collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None)


def test_a_truncated_team_return_ends_in_the_team_value(always_right):
    collector, model = _collector(2, team=True)
    seen = []

    def team_value(obs, alive, states):
        seen.append((obs.copy(), alive.copy()))
        return np.full(len(obs), 5.0)

    batch = collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None, None, team_value)
    assert batch.team is not None
    # team reward -0.1 per step; points at t = 0 and t = 2; truncated at t = 3
    second = -0.1 + G * 5.0
    np.testing.assert_allclose(batch.team.returns, [-0.1 - G * 0.1 + G**2 * second, second])
    ((obs, alive),) = seen
    assert alive.tolist() == [[True, True]]
    np.testing.assert_allclose(obs[0], [[3 / 30, 1.0]] * 2)


def test_the_models_team_value_is_the_mixer_of_each_agents_best_allowed_option():
    collector, model = _collector(2, team=True)
    obs = np.array([[[0.0, 1.0], [0.5, 1.0]]], dtype=np.float32)  # agent 0 at the start: "left" may not start
    q = model.q_values(obs)[0]  # [N, K]
    expected = q[0, :2].max() + q[1].max()
    got = model.team_value_fn()(obs, np.array([[True, True]]), np.zeros((1, 1)))
    np.testing.assert_allclose(got, [expected], rtol=1e-6)
    only_first = model.team_value_fn()(obs, np.array([[True, False]]), np.zeros((1, 1)))
    np.testing.assert_allclose(only_first, [q[0, :2].max()], rtol=1e-6)


def test_an_auto_reset_env_reports_its_final_state():
    env = VectorParallelEnv([lambda: LineWorld(n_agents=2, length=30, starts=[0, 1], max_cycles=2)])
    env.reset(seed=0)
    right = np.full((1, 2), 2)
    env.step(right)
    _, _, terminated, truncated, info = env.step(right)
    assert truncated.tolist() == [True] and not terminated.any()
    np.testing.assert_allclose(info["final_state"][0], [2 / 30, 3 / 30])
    np.testing.assert_allclose(env.state()[0], [0, 1 / 30])  # the new episode's


def test_training_with_a_time_limit_learns_finite_values():
    fns = [lambda: LineWorld(n_agents=2, length=30, max_cycles=4)] * 4
    for mixer in ("none", "vdn", "qmix"):
        runner = BatchedOptionRunner(VectorParallelEnv(fns), line_options(max_steps=2), gamma=G)
        config = SelectorConfig(gamma=G, mixer=mixer, n_parallel_episodes=4, learning_starts=4, batch_size=8)
        model = OptionSelectors(runner, config=config, seed=0).learn(24)
        assert np.isfinite(model.last_loss), mixer


def test_where_the_time_limit_is_the_task_a_truncation_ends_every_return(always_right):
    def refuse(*args):
        raise AssertionError("bootstrap_truncation=False bootstraps from nothing")

    collector, model = _collector(1, team=False, bootstrap_truncation=False)
    batch = collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None, refuse)
    np.testing.assert_allclose(batch.agents.returns, [-0.1, -0.1 - G * 0.1 + G**2 * -0.1])  # the plain sums
    collector, model = _collector(2, team=True, bootstrap_truncation=False)
    batch = collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None, None, refuse)
    assert batch.team is not None
    np.testing.assert_allclose(batch.team.returns, [-0.1 - G * 0.1 + G**2 * -0.1, -0.1])
    smdp = SemiMDPCollector(collector.runner, G, "smdp", team=False, team_state=False, bootstrap_truncation=False)
    rows = smdp.collect(model.controller, 0.0, np.random.default_rng(0), 0, None).agents
    assert rows.terminal.tolist().count(True) == 2  # both agents' last options: no bootstrap at the time limit


def test_selectors_take_the_setting_from_their_config():
    runner = BatchedOptionRunner(VectorParallelEnv([LineWorld]), line_options(), gamma=1.0, decision_mode="fixed")
    model = OptionSelectors(runner, config=SelectorConfig(bootstrap_truncation=False), seed=0)
    assert model.collector.bootstrap_truncation is False
    with pytest.raises(ValueError, match="bootstrap_truncation"):
        SelectorConfig(bootstrap_truncation="no")
