"""The SB3-like API: OptionSelectors built from an env, learn / save / load / predict /
evaluate_selectors as an SB3 user expects, and one set of semi-MDP defaults on every face."""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig, evaluate_selectors
from options_rl.options import Option, batched
from options_rl.wrappers import BatchedOptionRunner, OptionWrapper, ParallelOptionWrapper, VectorParallelEnv
from options_rl.wrappers.decision_points import DEFAULT_DECISION_MODE, DEFAULT_GAMMA, DEFAULT_TERMINATION_TRIGGER
from tests.tiny_parallel_envs import LineWorld, line_options

FAST = dict(n_parallel_episodes=4, learning_starts=4, batch_size=8, buffer_size=500)


def test_selectors_build_their_runner_from_an_env_a_factory_or_a_wrapper():
    config = SelectorConfig(**FAST, gamma=0.9)
    from_factory = OptionSelectors(LineWorld, line_options(), config, decision_mode="fixed", period=2)
    assert from_factory.runner.n_envs == 4 and from_factory.runner.gamma == 0.9  # gamma given once
    assert from_factory.runner.decision_mode == "fixed" and from_factory.agent_names == ["agent_0", "agent_1"]
    one_env = LineWorld()
    from_instance = OptionSelectors(one_env, line_options(), config)
    envs = from_instance.runner.env.envs
    assert envs[0] is one_env and len({id(e) for e in envs}) == 4  # it and 3 copies
    wrapper = ParallelOptionWrapper(LineWorld(), line_options(), decision_mode="fixed", period=3)
    from_wrapper = OptionSelectors(wrapper, config=config)
    assert from_wrapper.runner.period == 3 and [o.name for o in from_wrapper.runner.options] == [
        "right",
        "stay",
        "left",
    ]
    from_wrapper.learn(8)
    assert from_wrapper.episodes_done == 8


def test_what_cannot_be_built_is_refused_by_name():
    runner = BatchedOptionRunner(VectorParallelEnv([LineWorld] * 2), line_options())
    with pytest.raises(ValueError, match="already holds its options"):
        OptionSelectors(runner, line_options())
    with pytest.raises(TypeError, match="config="):
        OptionSelectors(runner, SelectorConfig())
    with pytest.raises(ValueError, match="give the options"):
        OptionSelectors(LineWorld)
    with pytest.raises(ValueError, match="n_parallel_episodes=4 but the env runs 2 episodes"):
        OptionSelectors(runner, config=SelectorConfig(**FAST))
    taken = OptionSelectors(runner, config=SelectorConfig(**{**FAST, "n_parallel_episodes": None}))
    assert taken.config.n_parallel_episodes == 2  # the env's, and the saved config says so


def test_learn_counts_as_sb3_does():
    model = OptionSelectors(LineWorld, line_options(), SelectorConfig(**FAST))
    model.learn(8)
    model.learn(8)  # reset_num_episodes=True: counted from 0 again, schedules restart
    assert model.episodes_done == 8 and model.batches_done == 4  # new reset seeds all the same
    model.learn(8, reset_num_episodes=False)
    assert model.episodes_done == 16 and model.total_episodes == 16
    with pytest.warns(UserWarning, match="whole batches of 4 episodes, so 8 episodes"):
        model.learn(5)
    assert model.episodes_done == 8
    with pytest.raises(ValueError, match="total_episodes=-1"):
        model.learn(-1)


def test_a_progress_bar_runs_beside_a_callback_that_stops(capsys):
    model = OptionSelectors(LineWorld, line_options(), SelectorConfig(**FAST))
    model.learn(40, callback=lambda m: m.episodes_done < 12, progress_bar=True)
    assert model.episodes_done == 12
    assert "12/40" in capsys.readouterr().err


def test_a_saved_model_acts_without_an_env_and_trains_again_with_one(tmp_path):
    model = OptionSelectors(LineWorld, line_options(), SelectorConfig(**FAST), seed=3).learn(16)
    model.save(tmp_path / "m.zip")
    obs = np.array([[[0.0, 0.0], [0.6, 0.5]]], np.float32)  # agent_0 at the start: "left" may not start
    alone = OptionSelectors.load(tmp_path / "m.zip")
    np.testing.assert_array_equal(alone.q_values(obs), model.q_values(obs))
    assert alone.agent_names == ["agent_0", "agent_1"]
    with pytest.raises(RuntimeError, match="loaded without an env"):
        alone.learn(4)
    masked = OptionSelectors.load(tmp_path / "m.zip", options=line_options())
    np.testing.assert_array_equal(masked.predict(obs), model.predict(obs))
    assert masked.predict(obs)[0, 0] != 2
    again = OptionSelectors.load(tmp_path / "m.zip", LineWorld, line_options()).learn(8, reset_num_episodes=False)
    assert again.episodes_done == 24


def test_predict_takes_pettingzoo_observation_dicts_within_the_initiation_sets():
    model = OptionSelectors(LineWorld, line_options(), SelectorConfig(**FAST))
    # make "left" the best option everywhere; at position 0 it may not start
    with np.errstate(all="ignore"):
        last = model.q_net.biases[-1]
        last.data[..., 2] = 100.0
    choices = model.predict({"agent_1": np.array([0.0, 0.0], np.float32)})
    assert set(choices) == {"agent_1"} and choices["agent_1"] != 2
    assert model.predict({"agent_0": np.array([0.6, 0.0], np.float32)}) == {"agent_0": 2}
    one_env = model.predict(np.array([[0.0, 0.0], [0.6, 0.0]], np.float32))  # [N, D]: one env
    assert one_env.shape == (2,) and one_env[0] != 2 and one_env[1] == 2
    with pytest.raises(ValueError, match=r"agents \['agent_9'\] are not this model's"):
        model.predict({"agent_9": np.zeros(2, np.float32)})


def test_evaluate_selectors_plays_n_greedy_episodes_on_fixed_seeds():
    model = OptionSelectors(LineWorld, line_options(), SelectorConfig(**FAST)).learn(8)
    returns = evaluate_selectors(model, n_eval_episodes=10, return_episode_rewards=True)
    assert len(returns) == 10
    assert returns[:4] == model.evaluate(seed=10_000).tolist()
    mean, std = evaluate_selectors(model, n_eval_episodes=10)
    assert mean == pytest.approx(np.mean(returns)) and std == pytest.approx(np.std(returns))
    other = evaluate_selectors(model, LineWorld, n_eval_episodes=10, return_episode_rewards=True)
    assert other == returns  # an env built like the model's plays the same episodes
    with pytest.raises(ValueError, match="n_eval_episodes"):
        evaluate_selectors(model, n_eval_episodes=0)


def test_every_face_has_the_same_semi_mdp_defaults():
    for face in (BatchedOptionRunner.__init__, ParallelOptionWrapper.__init__, OptionWrapper.__init__):
        params = inspect.signature(face).parameters
        assert params["gamma"].default == DEFAULT_GAMMA
        assert params["decision_mode"].default == DEFAULT_DECISION_MODE == "termination"
        assert params["termination_trigger"].default == DEFAULT_TERMINATION_TRIGGER
    params = inspect.signature(OptionSelectors.__init__).parameters
    assert params["decision_mode"].default == DEFAULT_DECISION_MODE
    assert SelectorConfig().gamma == DEFAULT_GAMMA


def test_the_batched_decorator_marks_a_function_called_once_for_all_agents():
    calls = []

    @batched
    def right(obs):
        calls.append(obs.shape)
        return np.full(len(obs), 2)

    assert right.batched is True
    option = Option(right, name="right")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(option.act_batch(np.zeros((5, 2))), [2] * 5)
    assert calls == [(5, 2)]


def test_the_horizon_is_found_through_wrappers_or_given():
    from options_rl.wrappers.protocol import find_horizon
    from tests.tiny_parallel_envs import Wrapped, line_world_without_horizon

    assert find_horizon(Wrapped(LineWorld(max_cycles=7))) == 7
    assert VectorParallelEnv([lambda: Wrapped(LineWorld(max_cycles=7))]).horizon == 7
    assert find_horizon(line_world_without_horizon()) is None
    runner = BatchedOptionRunner(VectorParallelEnv([line_world_without_horizon]), line_options(), horizon=8)
    assert runner.horizon == 8
    with pytest.raises(ValueError, match="horizon=0"):
        BatchedOptionRunner(VectorParallelEnv([LineWorld]), line_options(), horizon=0)
