"""Agent groups: agents with different spaces (a signaller that says a word, a mover that moves
in a Box) in one batched env, one library per group, trained end to end through the library and
the zoo; the layout, masks, casts and baselines against hand values."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.wrappers import (
    AgentGroups,
    AsyncVectorParallelEnv,
    BatchedOptionRunner,
    VectorParallelEnv,
    group_options,
)
from options_rl.zoo import baselines, explain, train
from options_rl.zoo.domains.registry import EnvSpec, parse_skills
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.runs.records import collect
from options_rl.zoo.runs.trust import TRUST_VARIABLE
from tests.tiny_parallel_envs import LineWorld, SignalWorld, save_signal_skills, signal_libraries, signal_world

ENV = "tests.tiny_parallel_envs:signal_world"


def test_agents_with_other_spaces_form_named_groups_with_padded_rows_and_their_own_actions():
    groups = AgentGroups.of_env(SignalWorld())
    assert groups.names == ("signaller", "mover") and groups.members == (("signaller_0",), ("mover_0",))
    assert groups.obs_dims == (2, 3) and groups.obs_dim == 3 + 2  # the larger D and a one-hot of 2 groups
    np.testing.assert_array_equal(groups.pack(0, [0.0, 1.0]), [0, 1, 0, 1, 0])
    np.testing.assert_array_equal(groups.pack(1, [0.5, 1.0, 0.0]), [0.5, 1, 0, 0, 1])
    # a Box group among them: actions are padded rows, cast back to each agent's own space
    assert groups.action_space == spaces.Box(-np.inf, np.inf, (1,), np.float64)
    assert groups.cast_action(0, np.array([1.0])) == 1
    move = groups.cast_action(1, np.array([-1.0]))
    assert move.dtype == np.float32 and move.shape == (1,) and move[0] == -1.0
    with pytest.raises(ValueError, match=r"action of signaller_0: .* is not one integer"):
        groups.cast_action(0, np.array([0.5]))
    env = VectorParallelEnv([signal_world] * 3)
    obs = env.reset(seed=0)
    assert obs.shape == (3, 2, 5) and (obs[:, 0, 3] == 1).all() and (obs[:, 1, 4] == 1).all()
    assert (obs[:, 0, 2] == 0).all()  # the signaller's padding


def test_one_space_is_one_group_and_its_rows_are_the_env_own():
    env = VectorParallelEnv([lambda: LineWorld()] * 2)
    assert env.groups.homogeneous and env.groups.names == ("agent",) and env.obs_dim == 2
    assert env.action_space == spaces.Discrete(3)


def test_discrete_actions_are_cast_for_the_whole_batch_and_a_bad_one_is_named():
    env = VectorParallelEnv([lambda: LineWorld(starts=[0, 0])] * 2)
    groups = env.groups
    assert groups.cast_discrete_batch(np.array([[2, 1], [0, 2]])) == [[2, 1], [0, 2]]
    assert groups.cast_discrete_batch(np.array([[2.0, 1.0], [0.0, 2.0]])) == [[2, 1], [0, 2]]
    assert groups.cast_discrete_batch(np.array([[2.5, 1.0], [0.0, 2.0]])) is None  # cast one by one
    assert AgentGroups.of_env(SignalWorld()).cast_discrete_batch(np.zeros((2, 2))) is None  # a Box group
    env.reset(seed=0)
    obs, *_ = env.step(np.array([[2, 0], [2, 2]]))
    np.testing.assert_allclose(obs[:, :, 0], [[1 / 3, 0], [1 / 3, 1 / 3]])  # right moves, stay stays
    env.step(np.array([[2.5, 0.0], [2.0, 2.0]]), active=np.array([False, True]))  # copy 0 left out
    with pytest.raises(ValueError, match=r"action of agent_0: .*2\.5.* is not one integer"):
        env.step(np.array([[2.5, 0.0], [2.0, 2.0]]))


def test_group_map_is_checked_and_names_the_agents():
    with pytest.raises(ValueError, match=r"group_map leaves agents \['mover_0'\] in no group"):
        AgentGroups.of_env(SignalWorld(), {"all": ["signaller_0"]})
    with pytest.raises(ValueError, match="agent 'mover_0' has spaces"):
        AgentGroups.of_env(SignalWorld(), {"all": ["signaller_0", "mover_0"]})
    with pytest.raises(ValueError, match=r"names agents \['nobody'\]"):
        AgentGroups.of_env(SignalWorld(), {"a": ["signaller_0"], "b": ["mover_0", "nobody"]})


def test_each_group_chooses_among_its_own_options_only():
    env = VectorParallelEnv([signal_world] * 2)
    options = group_options(signal_libraries(), env.groups)
    assert options.names == ["signaller.say_0", "signaller.say_1", "mover.left", "mover.right"]
    runner = BatchedOptionRunner(env, options, decision_mode="fixed", period=2)
    point = runner.reset(seed=0)
    np.testing.assert_array_equal(runner.action_mask(point.obs)[0], [[1, 1, 0, 0], [0, 0, 1, 1]])
    with pytest.raises(ValueError, match="agent 1 .* chose option 'signaller.say_0', whose initiation set"):
        runner.step(np.array([[0, 0], [0, 2]]))
    with pytest.raises(ValueError, match=r"belong to no group of this env, whose agents form groups signaller"):
        BatchedOptionRunner(VectorParallelEnv([signal_world]), signal_libraries()["mover"])
    with pytest.raises(ValueError, match=r"no library for \['mover'\]"):
        group_options({"signaller": signal_libraries()["signaller"]}, env.groups)


def test_a_team_that_signals_wins_every_episode_and_the_mover_runs_in_its_box():
    env = VectorParallelEnv([signal_world] * 8)
    runner = BatchedOptionRunner(env, group_options(signal_libraries(), env.groups), decision_mode="fixed", period=2)
    point = runner.reset(seed=3)
    while not point.done.all():
        goal = point.obs[:, 0, 1].astype(np.int64)  # the signaller's one-hot: side 1?
        heard = np.where(point.obs[:, 1, 1:3].max(axis=1) > 0, point.obs[:, 1, 1:3].argmax(axis=1), 1)
        point = runner.step(np.stack([goal, 2 + heard], axis=1))  # say the side; move to the side heard
    # hand computation: heard at the decision of step 2, the mover goes back from +1 to -1 by step 6
    assert (point.episode_return == 1.0).all()


def test_async_workers_give_the_sync_rows_for_groups():
    sync = VectorParallelEnv([signal_world] * 4)
    workers = AsyncVectorParallelEnv([signal_world] * 4, n_workers=2)
    try:
        assert workers.groups == sync.groups
        np.testing.assert_array_equal(workers.reset(seed=5), sync.reset(seed=5))
        actions = np.array([[[1.0], [1.0]]] * 4)
        np.testing.assert_array_equal(workers.step(actions)[0], sync.step(actions)[0])
    finally:
        workers.close()


def test_independent_selectors_learn_to_signal_through_the_library():
    env = VectorParallelEnv([signal_world] * 32)
    options = group_options(signal_libraries(), env.groups)
    config = SelectorConfig(gamma=1.0, target="mc", hidden_sizes=(32,), learning_rate=1e-3, learning_starts=32)
    model = OptionSelectors(env, options, config, seed=0, decision_mode="fixed", period=2)
    model.learn(2048)
    # a fixed team wins only where the goal is on its side (about half); signalling wins everywhere
    assert model.evaluate().mean() >= 0.9


@pytest.fixture()
def signal_skills(tmp_path):
    return save_signal_skills(tmp_path)


def test_the_zoo_wants_one_library_per_group_and_names_them(signal_skills, monkeypatch):
    monkeypatch.setenv(TRUST_VARIABLE, "tests.tiny_parallel_envs")  # what --env module:factory does
    spec = EnvSpec(ENV)
    with pytest.raises(ValueError, match=r"form groups with different spaces.*--skills signaller=PATH,mover=PATH"):
        spec.load_library(signal_skills["mover"])
    with pytest.raises(ValueError, match=r"no library for \['signaller'\]"):
        spec.load_library(f"mover={signal_skills['mover']}")
    with pytest.raises(ValueError, match=r"--skills signaller=.*mover.npz: made for observations of shape \(3,\)"):
        spec.load_library(f"mover={signal_skills['signaller']},signaller={signal_skills['mover']}")
    with pytest.raises(ValueError, match="group 'mover' is given twice"):
        parse_skills("mover=a.npz,mover=b.npz")
    both = spec.load_library(f"signaller={signal_skills['signaller']},mover={signal_skills['mover']}")
    assert both.names == ["signaller.say_0", "signaller.say_1", "mover.left", "mover.right"]


def test_two_roles_train_and_meet_their_baselines_through_the_zoo(signal_skills, tmp_path):
    skills = ",".join(f"{name}={path}" for name, path in signal_skills.items())
    hp = tmp_path / "hp.yml"
    hp.write_text(
        f"{ENV}:\n  n_episodes: 64\n  decision_mode: fixed\n  decision_period: 2\n  eval_every: 32\n"
        "  n_eval_episodes: 16\n  n_test_episodes: 64\n  test_every: 64\n"
        "  selector: {n_parallel_episodes: 16, learning_starts: 16, batch_size: 16, gamma: 1.0, target: mc}\n"
    )
    common = ["--env", ENV, "--skills", skills, "--hyperparams", str(hp), "-f", str(tmp_path)]
    folder = baselines.main(common)
    (run,) = train.main(["selector", *common, "--seed", "0", "--no-progress", "--method", "selector"])
    runs = {r.method: r for r in collect([folder, run])}
    best = runs["best_fixed_assignment"]
    # 2 x 2 assignments, each role its own options; a fixed team wins where the goal is on its
    # side, so the two fixed teams that move apart win every test start between them
    assert "exhaustive over 4 on the validation starts" in (folder / "baselines.md").read_text()
    left = runs["everyone_mover.left"].score_at(0)
    right = runs["everyone_mover.right"].score_at(0)
    assert left + right == pytest.approx(1.0) and best.score_at(0) == pytest.approx(max(left, right))
    assert runs["selector"].env_id == ENV and 0.0 <= runs["selector"].score_at(64) <= 1.0
    loaded = load_run(run)  # the run folder names both libraries; reloaded, the model acts as trained
    runner = loaded.runner(16)
    returns = loaded.model(runner).evaluate(runner, seed=123)
    again = load_run(run)
    np.testing.assert_array_equal(again.model(again.runner(16)).evaluate(seed=123), returns)
    # explain: each agent's panel chooses among its own group's options
    _, grids, _, _ = explain.explain_features(run, (0, 1), resolution=6, out_dir=tmp_path / "explain")
    assert set(np.unique(grids[0, 0])) <= {0, 1} and set(np.unique(grids[0, 1])) <= {2, 3}


def test_the_pettingzoo_face_of_a_grouped_env_passes_the_api_test_with_each_agent_its_own_observation():
    from pettingzoo.test import parallel_api_test

    from options_rl.wrappers import ParallelOptionWrapper

    env = SignalWorld()
    wrapped = ParallelOptionWrapper(
        env, group_options(signal_libraries(), AgentGroups.of_env(env)), decision_mode="fixed", period=2
    )
    parallel_api_test(wrapped, num_cycles=20)
    obs, infos = wrapped.reset(seed=1)
    assert obs["signaller_0"].shape == (2,) and obs["mover_0"].shape == (3,)
    assert infos["mover_0"]["action_mask"].tolist() == [0, 0, 1, 1]
