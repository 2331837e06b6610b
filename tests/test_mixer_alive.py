"""Mixers and agents that leave early: a departed agent's Q-value adds nothing to the team
value (PyMARL feeds dead agents zeros), through the collector, the joint buffer and the loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.acting.controller import MultiAgentController
from options_rl.learners.algorithms.mixing import team_td
from options_rl.learners.data.collector import SemiMDPCollector
from options_rl.learners.networks.mixers import QMixer, VDNMixer
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from tests.tiny_parallel_envs import LineWorld, line_options


def _team_batch(monkeypatch):
    """Two agents, always "right": agent_1 (one step from the goal) leaves at t = 1."""
    monkeypatch.setattr(MultiAgentController, "explore", lambda self, obs, *a, **k: np.zeros(obs.shape[:2], int))
    env = VectorParallelEnv([lambda: LineWorld(n_agents=2, length=3, starts=[0, 2], max_cycles=10)])
    runner = BatchedOptionRunner(env, line_options(max_steps=2), decision_mode="fixed", period=2)
    model = OptionSelectors(
        runner, config=SelectorConfig(mixer="vdn", n_parallel_episodes=1, learning_starts=1), seed=0
    )
    collector = SemiMDPCollector(runner, 1.0, "mc", team=True, team_state=False)
    return collector.collect(model.controller, 0.0, np.random.default_rng(0), 0, None), model


def test_the_team_transitions_say_who_was_still_in_the_episode(monkeypatch):
    batch, _ = _team_batch(monkeypatch)
    assert batch.team is not None
    # team points at t = 0 (both choose) and t = 2 (agent_0 chooses; agent_1 left at t = 1)
    assert batch.team.alive.tolist() == [[True, True], [True, False]]


def test_a_departed_agents_q_value_adds_nothing_to_the_team_loss(monkeypatch):
    batch, model = _team_batch(monkeypatch)
    model.learner.store(batch.agents, batch.team)
    stored = model.learner.batch_at(np.arange(2))
    assert stored["alive"].tolist() == [[True, True], [True, False]]
    q = model.q_net(stored["observations"].transpose(0, 1)).gather(-1, stored["actions"].T[..., None]).squeeze(-1).T
    expected = ((stored["returns"][0] - q[0].sum()) ** 2 + (stored["returns"][1] - q[1, 0]) ** 2) / 2
    loss = model.learner.loss(stored)
    torch.testing.assert_close(loss, expected)
    loss.backward()
    # agent_1's network gets gradient from the first point only: zero its row there and none is left
    grads_before = [p.grad.clone() for p in model.q_net.parameters()]
    model.q_net.zero_grad()
    model.learner.loss({**stored, "alive": torch.tensor([[True, False], [True, False]])}).backward()
    agent_1 = [g[1] for g in (p.grad for p in model.q_net.parameters())]
    assert all(torch.count_nonzero(g) == 0 for g in agent_1)
    assert any(torch.count_nonzero(g[1]) > 0 for g in grads_before)


@pytest.mark.parametrize("mixer", ["vdn", "qmix"])
def test_the_mixed_value_does_not_depend_on_a_departed_agents_q(mixer):
    torch.manual_seed(0)
    mix = VDNMixer() if mixer == "vdn" else QMixer(3, 4, 8)
    qs = torch.randn(5, 3)
    states = torch.randn(5, 4)
    alive = torch.tensor([[True, True, False]] * 5)
    returns = torch.zeros(5)
    other = qs.clone()
    other[:, 2] = 1e6  # whatever the departed agent's network says
    torch.testing.assert_close(team_td(qs, alive, states, returns, mix), team_td(other, alive, states, returns, mix))
    zeroed = qs.clone()
    zeroed[:, 2] = 0.0
    torch.testing.assert_close(team_td(qs, alive, states, returns, mix), returns - mix(zeroed, states))
