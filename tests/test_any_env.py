"""Bring your own env: VectorParallelEnv, the runner without lockstep, and learners that are
correct on any env (Discrete actions, early-finishing agents, truncation, initiation sets, gamma < 1)."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from options_rl.learners import OptionSelectors, SelectorConfig, evaluate_selectors
from options_rl.learners.acting.controller import MultiAgentController
from options_rl.learners.acting.exploration import ExplorationPlan, epsilon_greedy
from options_rl.learners.data.collector import SemiMDPCollector
from options_rl.wrappers import BatchedOptionRunner, ParallelOptionWrapper, VectorParallelEnv
from tests.tiny_parallel_envs import RIGHT, LineWorld, line_options

FAST = dict(n_parallel_episodes=4, learning_starts=4, batch_size=8, buffer_size=500)


def test_vector_env_matches_a_plain_loop_over_the_same_seeded_envs():
    kwargs = [dict(max_cycles=4 + b, step_cost=0.1) for b in range(3)]
    vec = VectorParallelEnv([lambda k=k: LineWorld(**k) for k in kwargs])
    plain = [LineWorld(**k) for k in kwargs]
    obs = vec.reset(seed=7)
    for b, env in enumerate(plain):
        o, _ = env.reset(seed=7 + b)
        np.testing.assert_array_equal(obs[b], np.stack([o[a] for a in env.possible_agents]))
    rng = np.random.default_rng(0)
    for _ in range(12):
        actions = rng.integers(0, 3, (3, 2))
        obs, reward, terminated, truncated, info = vec.step(actions)
        for b, env in enumerate(plain):
            live = list(env.agents)
            o, r, te, tr, _ = env.step({a: int(actions[b, i]) for i, a in enumerate(env.possible_agents) if a in live})
            if not env.agents:
                assert terminated[b] == all(te.values()) and truncated[b] == (not all(te.values()))
                np.testing.assert_array_equal(
                    info["final_obs"][b], np.stack([o.get(a, np.zeros(2)) for a in env.possible_agents])
                )
                o, _ = env.reset()
                np.testing.assert_array_equal(obs[b], np.stack([o[a] for a in env.possible_agents]))
            else:
                assert not terminated[b] and not truncated[b]
                for i, a in enumerate(env.possible_agents):
                    assert info["alive"][b, i] == (a in env.agents)
                    if a in o:
                        np.testing.assert_array_equal(obs[b, i], o[a])
            for i, a in enumerate(env.possible_agents):
                assert reward[b, i] == r.get(a, 0.0)
    assert vec.state().shape == (3, 2) and vec.horizon == 4


def test_agents_with_other_spaces_form_groups_and_options_of_no_group_are_refused():
    class Mixed(LineWorld):
        def action_space(self, agent):
            from gymnasium import spaces

            return spaces.Discrete(4) if agent == "agent_1" else super().action_space(agent)

    vec = VectorParallelEnv([Mixed])
    # both stems are "agent": the groups are told apart by their index
    assert vec.groups.names == ("agent_0", "agent_1") and vec.action_space.n == 4
    with pytest.raises(
        ValueError, match=r"belong to no group of this env, whose agents form groups agent_0 \(agent_0\)"
    ):
        BatchedOptionRunner(vec, line_options())


def test_episodes_end_on_their_own_and_finished_agents_decide_no_more():
    # env 0: both agents 1 step from the goal; env 1: far away, truncated after 6 steps
    vec = VectorParallelEnv(
        [
            lambda: LineWorld(length=3, starts=[2, 0], max_cycles=6),
            lambda: LineWorld(length=30, starts=[0, 0], max_cycles=6),
        ]
    )
    runner = BatchedOptionRunner(vec, line_options(max_steps=2), decision_mode="fixed", period=2)
    point = runner.reset(seed=0)
    decisions, ended_after_done = [], []
    while not point.done.all():
        decisions.append(point.needs_decision.copy())
        done_before = point.done.copy()
        point = runner.step(np.zeros((2, 2), dtype=np.int64))  # everyone runs "right"
        ended_after_done.append(point.ended[done_before].any())
        if point.ended[0, 0]:
            assert point.agent_terminal[0, 0]  # agent_0 of env 0 arrived: terminated
    assert not any(ended_after_done)
    # agent_0 of env 0 arrives after 1 step and never decides again; agent_1's option runs on to
    # step 2, it chooses again, and arrives at step 3
    assert decisions[1][0].tolist() == [False, False] and decisions[2][0].tolist() == [False, True]
    assert point.terminated.tolist() == [True, False] and point.truncated.tolist() == [False, True]


def test_primitive_actions_follow_a_discrete_space():
    vec = VectorParallelEnv([lambda: LineWorld()])
    runner = BatchedOptionRunner(vec, line_options())
    runner.reset(seed=0)
    runner.running.start(np.array([[0, 1]]), runner.needs_decision, runner.obs, runner.alive)
    actions = runner.primitive_actions(runner.obs)
    assert actions.dtype == np.int64 and actions.tolist() == [[RIGHT, 0]]


def test_masked_options_are_never_chosen():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(64, 2, 3))
    q[..., 2] = 10.0  # the masked option looks best
    mask = np.ones((64, 2, 3), dtype=bool)
    mask[::2, :, 2] = False
    plan = ExplorationPlan(
        explorer=np.ones((64, 2), bool),
        option=np.full((64, 2), 2),
        start=np.zeros((64, 2), int),
        end=np.full((64, 2), 100),
    )
    for epsilon, p in ((0.0, None), (1.0, None), (0.5, plan)):
        for _ in range(20):
            choices = epsilon_greedy(q, epsilon, rng, p, t=3, mask=mask)
            assert not (choices[::2] == 2).any()
    # training over an env where "left" may not start at position 0: the runner would raise on a masked pick
    vec = VectorParallelEnv([lambda: LineWorld(length=4, max_cycles=8) for _ in range(4)])
    model = OptionSelectors(
        BatchedOptionRunner(vec, line_options()),
        config=SelectorConfig(
            **FAST, exploration_initial_eps=1.0, exploration_final_eps=1.0, committed_exploration=0.5
        ),
        seed=0,
    )
    model.learn(40)
    obs = np.zeros((1, 2, 2), np.float32)  # both at position 0
    assert (model.predict(obs, mask=model.runner.action_mask(obs)) != 2).all()


def _collect(env_fns, gamma, target, team=False):
    runner = BatchedOptionRunner(VectorParallelEnv(env_fns), line_options(max_steps=2), gamma=gamma)
    collector = SemiMDPCollector(runner, gamma, target, team=team, team_state=team)
    controller = MultiAgentController(OptionSelectors(runner, config=SelectorConfig(gamma=gamma), seed=0).q_net)
    return collector.collect(controller, 0.0, np.random.default_rng(0), 0, None), runner


def test_smdp_and_mc_returns_with_gamma_below_one_match_a_hand_computation(monkeypatch):
    # one agent, 3 steps from the goal, cost 0.1 per step, options of 2 steps, always "right"
    monkeypatch.setattr(MultiAgentController, "explore", lambda self, obs, *a, **k: np.zeros(obs.shape[:2], int))
    fns = [lambda: LineWorld(n_agents=1, length=3, starts=[0], max_cycles=10, step_cost=0.1)]
    g = 0.9
    smdp, _ = _collect(fns, g, "smdp")
    first, second = -0.1 + g * -0.1, 0.9  # steps 1-2: cost only; step 3: arrival (+1 - 0.1)
    np.testing.assert_allclose(smdp.agents.returns, [first, second])
    assert smdp.agents.durations.tolist() == [2, 1] and smdp.agents.terminal.tolist() == [False, True]
    np.testing.assert_allclose(smdp.agents.next_observations[0], [2 / 3, 0.2])
    mc, _ = _collect(fns, g, "mc")
    # MC rows run backwards (last decision first)
    np.testing.assert_allclose(mc.agents.returns, [second, first + g**2 * second])


def test_a_time_limit_is_bootstrapped_through_and_an_arrival_is_not(monkeypatch):
    monkeypatch.setattr(MultiAgentController, "explore", lambda self, obs, *a, **k: np.zeros(obs.shape[:2], int))
    fns = [lambda: LineWorld(n_agents=1, length=30, starts=[0], max_cycles=3)]
    batch, _ = _collect(fns, 0.9, "smdp")
    assert batch.agents.terminal.tolist() == [False, False]  # truncated at t = 3: bootstrap
    np.testing.assert_allclose(batch.agents.next_observations[-1], [3 / 30, 1.0])  # the final obs, not a reset one


def test_team_returns_are_discounted_from_each_decisions_own_time(monkeypatch):
    monkeypatch.setattr(MultiAgentController, "explore", lambda self, obs, *a, **k: np.zeros(obs.shape[:2], int))
    fns = [lambda: LineWorld(n_agents=2, length=3, starts=[0, 2], max_cycles=10, step_cost=0.1)]
    g = 0.5
    batch, _ = _collect(fns, g, "mc", team=True)
    # team reward (mean over both agents) per step: t1: (-0.1 + 0.9) / 2; t2: -0.1 / 2; t3: 0.9 / 2
    r = [0.4, -0.05, 0.45]
    # team decision points: t = 0 (both choose) and t = 2 (agent_0's option ended; agent_1 left at t = 1
    # and chooses no more), each with the return from its own time on
    np.testing.assert_allclose(batch.team.returns, [r[0] + g * r[1] + g**2 * r[2], r[2]])
    assert batch.team.states.shape[1] == 2


def test_one_gamma_owned_by_the_learner():
    runner = BatchedOptionRunner(VectorParallelEnv([LineWorld]), line_options(), gamma=0.9)
    with pytest.raises(ValueError, match="differs from the runner's gamma"):
        OptionSelectors(runner, config=SelectorConfig(gamma=1.0))


def test_exploration_windows_use_the_env_horizon():
    runner = BatchedOptionRunner(VectorParallelEnv([lambda: LineWorld(max_cycles=7)] * 2), line_options())
    config = SelectorConfig(committed_exploration=1.0, **{**FAST, "n_parallel_episodes": 2})
    model = OptionSelectors(runner, config=config, seed=0)
    plan = model.schedule.exploration_plan(model.rng, (400, 2))
    assert plan.start.max() == 6 and plan.end.max() <= 14


@pytest.mark.slow
def test_qmix_and_independent_learners_train_on_the_tiny_env():
    # Greedy team returns on 40 fixed episodes, before and after 400 training episodes, seeds 1-3.
    # The independent learners find the optimum (every agent goes right: 0.873) on every seed;
    # the mixers, slower on this tiny task, improve on average.
    make = lambda: LineWorld(length=4, max_cycles=8, step_cost=0.05)  # noqa: E731
    for mixer in ("none", "vdn", "qmix"):
        before, after = [], []
        for seed in (1, 2, 3):
            model = OptionSelectors(make, line_options(), SelectorConfig(**FAST, mixer=mixer), seed=seed)
            before.append(evaluate_selectors(model, n_eval_episodes=40)[0])
            after.append(evaluate_selectors(model.learn(400), n_eval_episodes=40)[0])
        assert np.mean(after) > np.mean(before) + 0.1, (mixer, before, after)
        if mixer == "none":
            np.testing.assert_allclose(after, 0.873, atol=5e-4)


def test_the_option_wrapper_passes_the_api_test_with_early_finishing_agents():
    parallel_api_test(ParallelOptionWrapper(LineWorld(length=3, max_cycles=12), line_options()), num_cycles=40)
