"""Team choice (wrappers/team.py): the agents as one team choosing among their joint options,
checked by hand on the tiny envs, and through the zoo's team_choice setting."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from options_rl.wrappers.group_options import group_options
from options_rl.wrappers.team import (
    JOINT_OPTIONS_AUTO_LIMIT,
    TeamBatchedEnv,
    TeamSyncEvent,
    count_joint_options,
    joint_options,
)
from options_rl.zoo import diagnose, explain, train
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.training.selector_settings import SelectorRunHyperparams, chooses_jointly
from tests.tiny_parallel_envs import LineWorld, line_options, save_signal_skills, signal_libraries, signal_world

SIGNAL = "tests.tiny_parallel_envs:signal_world"


def line_env(n_envs: int = 2, n_agents: int = 2, starts=(0, 1)) -> VectorParallelEnv:
    return VectorParallelEnv(
        [lambda: LineWorld(n_agents=n_agents, length=3, max_cycles=6, step_cost=0.1, starts=list(starts))] * n_envs
    )


def test_the_team_sees_every_row_acts_for_everyone_and_earns_the_agents_mean():
    agents = line_env()
    team = TeamBatchedEnv(agents)
    assert team.n_agents == 1 and team.team_size == 2 and team.obs_dim == 4
    assert team.observation_space.shape == (4,) and team.action_space.nvec.tolist() == [3, 3]
    obs = team.reset(seed=0)
    np.testing.assert_allclose(obs[:, 0], [[0, 0, 1 / 3, 0]] * 2)  # agent 0 at 0, agent 1 at 1
    obs, reward, terminated, truncated, info = team.step(np.array([[[2, 2]], [[1, 2]]]))  # right/right, stay/right
    np.testing.assert_allclose(obs[:, 0, [0, 2]], [[1 / 3, 2 / 3], [0, 2 / 3]])
    np.testing.assert_allclose(reward, [[-0.1], [-0.1]])  # the mean of the agents' step costs
    assert info["alive"].shape == (2, 1) and info["alive"].all()
    obs, reward, *_ = team.step(np.array([[[1, 2]], [[1, 2]]]))  # agent 1 arrives: +1 - 0.1 for it
    np.testing.assert_allclose(reward, [[(-0.1 + 0.9) / 2]] * 2)
    assert team.alive.tolist() == [[True], [True]]  # agent 0 is still walking


def test_joint_options_combine_each_agent_s_options_and_end_when_any_member_ends():
    agents = line_env()
    options = line_options(max_steps=3)
    joint = joint_options(options, agents)
    assert count_joint_options(options, agents) == len(joint) == 9
    assert [o.name for o in joint[:4]] == ["right|right", "right|stay", "right|left", "stay|right"]
    right_left = joint[2]
    assert right_left.max_steps == 3 and right_left.termination is None
    rows = np.array([[0, 0, 1 / 3, 0], [1 / 3, 0, 1 / 3, 0]], np.float32)
    np.testing.assert_array_equal(right_left.act_batch(rows), [[2, 1], [2, 1]])  # right = 2, left = 1
    # left may not start at position 0: the joint option starts where every member may
    np.testing.assert_array_equal(joint[6].can_start_batch(rows), [False, True])  # "left|right"
    np.testing.assert_array_equal(joint[2].can_start_batch(rows), [True, True])  # agent 1 is at 1
    shorter = joint_options([options[0].with_max_steps(2), options[1]], agents)
    assert [o.max_steps for o in shorter] == [2, 2, 2, 3]  # the fewest of the members'
    with pytest.raises(ValueError, match="pass the agents' env"):
        joint_options(options, TeamBatchedEnv(agents))


def test_a_joint_choice_gives_the_team_the_return_the_agents_get_with_the_same_choices():
    """Hand check: the team running "right|stay" has, episode for episode, the per-agent runner's
    return for agent 0 right and agent 1 staying, discounted the same way."""
    options = line_options(max_steps=2)
    per_agent = BatchedOptionRunner(line_env(), options, decision_mode="termination", gamma=0.9)
    agents = line_env()
    team = BatchedOptionRunner(TeamBatchedEnv(agents), joint_options(options, agents), decision_mode="termination")
    a, t = per_agent.reset(seed=0), team.reset(seed=0)
    while not a.done.all():
        a = per_agent.step(np.array([[0, 1], [0, 1]]))
    while not t.done.all():
        t = team.step(np.array([[1], [1]]))  # "right|stay"
    # agent 0 walks 0 -> 3 in 3 steps (+1 - 0.1, after two steps of -0.1), agent 1 pays -0.1 a step
    expected = (-0.1 - 0.1 + 0.9) / 2 + 3 * (-0.1) / 2 + 3 * (-0.1) / 2  # steps 1-3, then 4-6 for agent 1
    np.testing.assert_allclose(a.episode_return, expected)
    np.testing.assert_allclose(t.episode_return, a.episode_return)
    assert team.env_steps == per_agent.env_steps == 12


def test_roles_choose_only_their_own_options_and_a_team_that_sees_the_goal_wins_at_once():
    agents = VectorParallelEnv([signal_world] * 8)
    options = group_options(signal_libraries(), agents.groups)
    joint = joint_options(options, agents)
    assert [o.name for o in joint] == [
        "signaller.say_0|mover.left",
        "signaller.say_0|mover.right",
        "signaller.say_1|mover.left",
        "signaller.say_1|mover.right",
    ]
    team = TeamBatchedEnv(agents)
    assert team.action_space.shape == (2 * agents.groups.action_width,)  # the padded Box rows, side by side
    runner = BatchedOptionRunner(team, joint, decision_mode="fixed", period=2)
    point = runner.reset(seed=3)
    while not point.done.all():
        goal = point.obs[:, 0, 1].astype(np.int64)  # the signaller's row holds the goal's side
        point = runner.step((3 * goal)[:, None])  # say it and move there: joint option 0 or 3
    assert (point.episode_return == 1.0).all()


def test_a_sync_event_reads_the_agents_rows():
    agents = line_env()
    team = TeamBatchedEnv(agents)

    def moved_agent_1(prev, obs, info):
        assert prev.shape == (2, 2, 2)
        return prev[:, 1, 0] != obs[:, 1, 0]

    event = TeamSyncEvent(moved_agent_1, team)
    prev = np.array([[[0, 0, 0.5, 0]], [[0, 0, 0.5, 0]]])
    now = np.array([[[0.5, 0, 0.5, 0]], [[0, 0, 1, 0]]])
    assert event(prev, now, {}).tolist() == [False, True]


def test_team_choice_auto_chooses_jointly_only_for_small_joint_sets():
    three = line_env(n_agents=3, starts=(0, 0, 0))
    options = line_options()
    assert count_joint_options(options, three) == 27 <= JOINT_OPTIONS_AUTO_LIMIT
    assert chooses_jointly("auto", options, three) and chooses_jointly(True, options, three)
    assert not chooses_jointly(False, options, three)
    five = line_env(n_agents=5, starts=(0,) * 5)
    assert not chooses_jointly("auto", options, five)  # 243 combinations
    assert not chooses_jointly(True, options, line_env(n_agents=1, starts=(0,)))  # one agent: nothing to join
    eight = line_env(n_agents=8, starts=(0,) * 8)
    with pytest.raises(ValueError, match=r"team_choice=true: 6561 joint options \(8 agents\), more than 4096"):
        chooses_jointly(True, options, eight)
    with pytest.raises(ValueError, match=r"team_choice='sometimes': must be true, false or 'auto'"):
        SelectorRunHyperparams(team_choice="sometimes")


def test_one_centralised_selector_learns_the_signal_the_roles_must_otherwise_send():
    agents = VectorParallelEnv([signal_world] * 32)
    team = TeamBatchedEnv(agents)
    joint = joint_options(group_options(signal_libraries(), agents.groups), agents)
    config = SelectorConfig(gamma=1.0, target="mc", hidden_sizes=(32,), learning_rate=1e-3, learning_starts=32)
    model = OptionSelectors(team, joint, config, seed=0, decision_mode="fixed", period=2)
    model.learn(1024)
    assert model.evaluate().mean() >= 0.95  # a fixed joint choice wins about half


def test_a_zoo_run_with_team_choice_auto_trains_tests_and_replays_as_one_team(tmp_path):
    paths = save_signal_skills(tmp_path)
    hp = tmp_path / "hp.yml"
    hp.write_text(
        f"{SIGNAL}:\n  n_episodes: 1024\n  decision_mode: fixed\n  decision_period: 2\n  eval_every: 512\n"
        "  n_eval_episodes: 16\n  n_test_episodes: 64\n  test_every: 1024\n  team_choice: auto\n"
        "  selector: {n_parallel_episodes: 32, learning_starts: 32, batch_size: 64, gamma: 1.0, target: mc,"
        " learning_rate: 0.001, hidden_sizes: [32]}\n"
    )
    skills = ",".join(f"{name}={path}" for name, path in paths.items())
    common = ["--env", SIGNAL, "--skills", skills, "--hyperparams", str(hp), "-f", str(tmp_path)]
    (run,) = train.main(["selector", *common, "--seed", "0", "--no-progress"])
    loaded = load_run(run)
    runner = loaded.runner(16)
    assert isinstance(runner.env, TeamBatchedEnv) and runner.n_options == 4
    agents, names = loaded.labels(runner)
    assert agents == ["team"] and names[3] == "signaller.say_1|mover.right"
    returns = loaded.model(runner).evaluate(runner, seed=123)
    assert returns.mean() >= 0.9  # the team reads the goal in the signaller's row
    traces = diagnose.decision_traces(run, 1)
    assert "team signaller.say_" in traces
    _, grids, _, _ = explain.explain_features(run, (0, 1), resolution=4, out_dir=tmp_path / "explain")
    assert grids.shape[1] == 1 and set(np.unique(grids)) <= {0, 1, 2, 3}
