"""The sample-efficiency levers: parameter sharing, lambda-returns over option decisions and
exploration that fades."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.data.collector import SemiMDPCollector, lambda_return
from options_rl.learners.networks.q_networks import SharedQNetwork
from options_rl.wrappers import BatchedOptionRunner
from tests.test_learners import FAST, matrix_selectors
from tests.test_wrappers import rover_skills


@pytest.mark.parametrize("sharing", ["full", "trunk"])
def test_agents_with_the_same_observation_can_hold_different_q_values(sharing):
    net = SharedQNetwork(3, 5, 4, (8,), generator=torch.Generator().manual_seed(0), sharing=sharing)
    obs = torch.rand(1, 6, 5).expand(3, -1, -1)  # every agent sees the same observations
    q = net(obs)
    assert q.shape == (3, 6, 4)
    assert not torch.allclose(q[0], q[1]) and not torch.allclose(q[1], q[2])


@pytest.mark.parametrize("sharing", ["full", "trunk"])
def test_a_shared_networks_gradient_reaches_every_agents_transitions(sharing):
    net = SharedQNetwork(3, 5, 4, (8,), generator=torch.Generator().manual_seed(0), sharing=sharing)
    obs = torch.rand(3, 6, 5)
    for agent in range(3):  # a loss on one agent's transitions only moves the shared trunk
        net.zero_grad()
        net(obs)[agent].sum().backward()
        trunk = net.weights[0].grad
        assert trunk is not None and trunk.abs().sum() > 0, agent
    # and an update from agent 0's transitions changes agent 1's Q-values (not so without sharing)
    before = net(obs)[1].detach().clone()
    opt = torch.optim.SGD(net.parameters(), lr=0.1)
    opt.zero_grad()
    net(obs)[0].sum().backward()
    opt.step()
    assert not torch.allclose(net(obs)[1], before)


def test_a_shared_network_exports_each_agent_as_its_own_sb3_qnetwork(tmp_path):
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    config = SelectorConfig(**{**FAST, "n_parallel_episodes": 8, "learning_starts": 8}, parameter_sharing="full")
    model = OptionSelectors(runner, config=config, seed=0).learn(24)
    obs = BatchedRoverCore(RoverConfig(), n_envs=5).reset(seed=1)
    for agent in (0, 5):
        sb3 = model.q_net.to_sb3_qnetwork(agent, spaces.Box(0, 1, (24,), np.float32), spaces.Discrete(4))
        with torch.no_grad():
            np.testing.assert_allclose(
                sb3(torch.as_tensor(obs[:, agent])).numpy(), model.q_values(obs)[:, agent], rtol=1e-5
            )
    loaded = OptionSelectors.load(model.save(tmp_path / "model.zip"), runner)
    np.testing.assert_array_equal(loaded.q_values(obs), model.q_values(obs))


def test_lambda_returns_match_a_hand_computation_with_option_durations():
    gamma, lam = 0.9, 0.5
    # one agent's decisions: (option return, duration, V(where the option ended), terminal)
    steps = [(0.0, 3, 0.5, False), (0.0, 2, 0.8, False), (1.0, 4, 0.3, True)]
    g3 = 1.0  # terminal: no bootstrap
    g2 = 0.9**2 * ((1 - lam) * 0.8 + lam * g3)
    g1 = 0.9**3 * ((1 - lam) * 0.5 + lam * g2)
    assert g1 == pytest.approx(0.4479705)
    future = None
    out = []
    for ret, dur, value, terminal in reversed(steps):
        future = lambda_return(ret, gamma**dur, terminal, value, future, lam)
        out.append(float(future))
    np.testing.assert_allclose(out[::-1], [g1, g2, g3])
    # a truncated last option bootstraps fully; lambda = 1 is Monte Carlo, lambda = 0 one-step SMDP
    assert float(lambda_return(0.2, 0.9, False, 0.7, None, lam)) == pytest.approx(0.2 + 0.9 * 0.7)
    assert float(lambda_return(0.0, 1.0, False, 0.1, 0.6, 1.0)) == pytest.approx(0.6)
    assert float(lambda_return(0.0, 1.0, False, 0.1, 0.6, 0.0)) == pytest.approx(0.1)


def test_the_collector_computes_lambda_returns_per_agent_backwards_in_time():
    collector = SemiMDPCollector(runner=None, gamma=0.9, target="lambda", team=False, team_state=False, td_lambda=0.5)
    obs = np.zeros((1, 2), np.float32)

    def decision(agent, ret, dur, value, terminal):
        nxt = np.full((1, 2), value, np.float32)  # the value function below reads V from next_obs
        return (
            np.array([0]),
            np.array([agent]),
            obs,
            np.array([1]),
            np.array([ret]),
            np.array([dur]),
            nxt,
            np.array([terminal]),
        )

    decisions = [
        decision(0, 0.0, 3, 0.5, False),
        decision(1, 0.0, 5, 0.2, False),
        decision(0, 0.0, 2, 0.8, False),
        decision(0, 1.0, 4, 0.3, True),
        decision(1, 1.0, 5, 0.9, True),
    ]
    got = collector._agent_transitions(decisions, (1, 2), value_fn=lambda agent, nxt: nxt[:, 0].astype(float))
    agent0 = got.returns[got.agent == 0][::-1]  # rows come in reversed order
    np.testing.assert_allclose(agent0, [0.4479705, 0.729, 1.0], rtol=1e-6)
    agent1 = got.returns[got.agent == 1][::-1]
    np.testing.assert_allclose(agent1, [0.9**5 * (0.5 * 0.2 + 0.5 * 1.0), 1.0], rtol=1e-6)
    assert got.terminal.all()  # stored as Monte Carlo-like targets: no bootstrap at training time


def test_lambda_targets_train_and_lambda_one_equals_monte_carlo():
    payoff = np.array([[1.0, 0.0], [0.0, 0.5]])
    mc = matrix_selectors(payoff, seed=2).learn(64)
    one = matrix_selectors(payoff, seed=2, target="lambda", td_lambda=1.0).learn(64)
    for p_mc, p_one in zip(mc.q_net.parameters(), one.q_net.parameters()):  # gamma = 1: the same targets
        torch.testing.assert_close(p_mc, p_one, rtol=0, atol=0)
    with pytest.raises(ValueError, match="mixer"):
        SelectorConfig(target="lambda", mixer="qmix")


def test_exploration_schedules_at_the_start_middle_and_end_of_training():
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=4), rover_skills())
    config = SelectorConfig(
        committed_exploration=0.6,
        committed_exploration_final=0.0,
        team_exploration=0.3,
        team_exploration_final=0.1,
        sub_team_exploration=0.4,
        sub_team_exploration_final=0.2,
        exploration_fraction=0.5,
    )
    model = OptionSelectors(runner, config=config, seed=0)
    assert model.schedule.exploration_probabilities(1.0) == pytest.approx((0.6, 0.3, 0.4))  # start
    assert model.schedule.exploration_probabilities(0.75) == pytest.approx(
        (0.3, 0.2, 0.3)
    )  # half-way through the decay
    assert model.schedule.exploration_probabilities(0.5) == pytest.approx((0.0, 0.1, 0.2))  # decay over
    assert model.schedule.exploration_probabilities(0.0) == pytest.approx((0.0, 0.1, 0.2))  # end
    constant = OptionSelectors(runner, config=SelectorConfig(committed_exploration=0.6), seed=0)
    assert constant.schedule.exploration_probabilities(0.0) == (0.6, 0.0, 0.0)
    with pytest.raises(ValueError, match="committed_exploration_final"):
        SelectorConfig(committed_exploration_final=1.5)
