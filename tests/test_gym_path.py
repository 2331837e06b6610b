"""The single-agent Gymnasium path: observations of any rank, initiation sets that SB3's learners
respect (OptionDQN masks its exploration, its greedy choice and its target's max), budgets in
primitive env steps, and Gymnasium's and SB3's env checkers on `gym.make` envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import DQN
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.logger import configure

from options_rl.learners import EnvStepBudget, OptionDQN
from options_rl.options import MLPPolicy, Option
from options_rl.wrappers import OptionWrapper
from tests.tiny_envs import ImageGrid, agent_cell


def move(direction: int, name: str, max_steps: int = 8, **kwargs) -> Option:
    """An option that moves one way on ImageGrid, reading the image observation."""
    return Option(lambda image: direction, name=name, max_steps=max_steps, **kwargs)


def on_last_column(image: np.ndarray) -> bool:
    return agent_cell(image)[1] == image.shape[1] - 1


def off_last_column(image: np.ndarray) -> bool:
    return not on_last_column(image)


def grid_options() -> list[Option]:
    """right (until the last column, and only off it), down (anywhere)."""
    return [move(0, "right", termination=on_last_column, initiation=off_last_column), move(1, "down", max_steps=2)]


# ---------------------------------------------------------------------- observations
def test_options_receive_each_image_observation_in_its_own_shape():
    seen: list[tuple[int, ...]] = []

    def right(image):
        seen.append(image.shape)
        return 0

    env = OptionWrapper(ImageGrid(size=5), [Option(right, name="right", max_steps=3, termination=on_last_column)])
    obs, info = env.reset(seed=0)
    assert obs.shape == (5, 5, 2) and info["action_mask"].tolist() == [1]
    obs, _, _, _, info = env.step(0)
    assert seen == [(5, 5, 2)] * 3 and info["option_duration"] == 3 and agent_cell(obs) == (0, 3)
    _, _, _, _, info = env.step(0)  # one step to the last column: the termination ends it
    assert info["option_duration"] == 1 and agent_cell(env.runner.obs[0, 0]) == (0, 4)


def test_batched_options_receive_a_batch_of_images():
    shapes: list[tuple[int, ...]] = []

    def down(images):
        shapes.append(images.shape)
        return np.ones(len(images), dtype=np.int64)

    down.batched = True
    env = OptionWrapper(ImageGrid(size=4), [Option(down, name="down", max_steps=2)])
    env.reset(seed=0)
    env.step(0)
    assert shapes == [(1, 4, 4, 2)] * 2 and agent_cell(env.runner.obs[0, 0]) == (2, 0)


def test_vector_only_parts_and_dict_spaces_are_refused_by_name():
    mlp = MLPPolicy([np.zeros((50, 4))], [np.zeros(4)])
    with pytest.raises(ValueError, match="option 'mlp'.*MLPPolicy.*rank 3.*FlattenObservation"):
        OptionWrapper(ImageGrid(), [Option(mlp, name="mlp")])

    class DictObs(ImageGrid):
        def __init__(self):
            super().__init__()
            self.observation_space = gym.spaces.Dict({"image": self.observation_space})

    with pytest.raises(ValueError, match="Dict.*FlattenObservation"):
        OptionWrapper(DictObs(), [move(0, "right")])


def test_discrete_observations_reach_options_as_integers():
    seen = []
    env = OptionWrapper(
        gym.make("FrozenLake-v1", is_slippery=False), [Option(lambda s: seen.append(s) or 2, name="right", max_steps=2)]
    )
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(0)
    assert [int(s) for s in seen] == [0, 1] and int(obs) == 2


# ---------------------------------------------------------------------- env checkers
@pytest.mark.parametrize("with_initiation", [False, True])
def test_gymnasium_and_sb3_check_env_pass_on_gym_make_envs(with_initiation):
    options = grid_options() if with_initiation else [move(0, "right"), move(1, "down")]
    wrapped = OptionWrapper(gym.make("ImageGrid-v0"), options, gamma=0.9)
    assert wrapped.spec is not None and wrapped.spec.additional_wrappers[-1].name == "OptionWrapper"
    check_env(wrapped)  # rebuilds the env from its spec, OptionWrapper included
    sb3_check_env(OptionWrapper(gym.make("ImageGrid-v0"), options, gamma=0.9))


def test_a_choice_outside_the_initiation_set_runs_the_first_allowed_option_and_says_so():
    env = OptionWrapper(ImageGrid(size=3), grid_options())
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)  # right, to the last column
    assert info["action_mask"].tolist() == [0, 1] and env.action_masks().tolist() == [False, True]
    _, _, _, _, info = env.step(0)  # right may not start here: down runs
    assert info["masked_choice"] and info["option"] == "down" and agent_cell(env.runner.obs[0, 0]) == (2, 2)
    strict = OptionWrapper(ImageGrid(size=3), grid_options(), masked_choice="raise")
    strict.reset(seed=0)
    strict.step(0)
    with pytest.raises(ValueError, match="'right'.*initiation set"):
        strict.step(0)


# ---------------------------------------------------------------------- OptionDQN and masks
def quiet(model):
    model.set_logger(configure(None, []))
    return model


def test_the_target_max_skips_options_that_may_not_start_by_hand():
    env = OptionWrapper(ImageGrid(size=3), grid_options(), gamma=0.9)
    model = quiet(OptionDQN("MlpPolicy", env, gamma=0.9, learning_rate=0.0, policy_kwargs={"net_arch": [4]}))
    with th.no_grad():  # Q(s, .) = 0 everywhere; the target's Q(s', .) = (10, 1) everywhere
        for net, bias in ((model.q_net, (0.0, 0.0)), (model.q_net_target, (10.0, 1.0))):
            for p in net.parameters():
                p.zero_()
            net.q_net[-1].bias.copy_(th.tensor(bias))
    obs, _ = env.reset(seed=0)
    next_obs, *_ = env.step(0)
    info = {"option_duration": 2, "action_mask": np.array([0, 1], dtype=np.int8)}
    buffer = model.replay_buffer
    channels_first = (2, 0, 1)  # SB3 stores images channels first (VecTransposeImage)
    buffer.add(
        obs.transpose(channels_first)[None],
        next_obs.transpose(channels_first)[None],
        np.array([[0]]),
        np.array([0.5]),
        np.array([False]),
        [info],
    )
    model.train(gradient_steps=1, batch_size=4)
    target = 0.5 + 0.9**2 * 1.0  # the masked option's 10 is not the max
    assert model.logger.name_to_value["train/loss"] == pytest.approx(target - 0.5)  # Huber of |0 - target| > 1
    buffer.next_action_masks[0, 0] = [True, True]
    model.train(gradient_steps=1, batch_size=4)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(0.5 + 0.81 * 10 - 0.5)


def test_predict_takes_action_masks():
    env = OptionWrapper(ImageGrid(size=3), grid_options(), gamma=0.9)
    model = OptionDQN("MlpPolicy", env, gamma=0.9, policy_kwargs={"net_arch": [4]})
    with th.no_grad():
        model.q_net.q_net[-1].bias.copy_(th.tensor([100.0, 0.0]))
    obs, _ = env.reset(seed=0)
    assert int(model.predict(obs, deterministic=True)[0]) == 0
    assert int(model.predict(obs, deterministic=True, action_masks=np.array([0, 1]))[0]) == 1
    batch = np.stack([obs, obs])
    chosen, _ = model.predict(batch, deterministic=True, action_masks=np.array([[1, 1], [0, 1]]))
    assert chosen.tolist() == [0, 1]
    model.exploration_rate = 1.0
    drawn = {int(model.predict(obs, action_masks=np.array([0, 1]))[0]) for _ in range(30)}
    assert drawn == {1}
    with pytest.raises(ValueError, match="allows no option"):
        model.predict(obs, action_masks=np.array([0, 0]))


def test_option_dqn_never_chooses_a_masked_option_while_training():
    env = OptionWrapper(ImageGrid(size=4), grid_options(), gamma=0.9, masked_choice="raise")
    model = OptionDQN(
        "MlpPolicy",
        env,
        gamma=0.9,
        learning_starts=30,
        exploration_fraction=0.5,
        seed=0,
        policy_kwargs={"net_arch": [16]},
    )
    model.learn(300)  # warm-up, exploration and greedy choices: a masked choice would raise
    masks = model.replay_buffer.next_action_masks[: model.replay_buffer.size(), 0]
    assert not masks[:, 0].all()  # the masks reached the replay


# ---------------------------------------------------------------------- budgets in env steps
def test_option_dqn_counts_every_schedule_in_env_steps():
    env = OptionWrapper(ImageGrid(size=6, max_steps=30), [move(0, "right", 4), move(1, "down", 4)], gamma=0.9)
    model = quiet(
        OptionDQN(
            "MlpPolicy",
            env,
            gamma=0.9,
            timestep_unit="env_step",
            learning_starts=40,
            target_update_interval=25,
            seed=0,
            policy_kwargs={"net_arch": [8]},
        )
    )
    copies = []
    original = model._on_step

    def watch():
        before = model._last_target_update
        original()
        if model._last_target_update != before:
            copies.append(model.num_timesteps)

    model._on_step = watch
    model.learn(200)
    # SB3 ends a run after a whole rollout of train_freq = 4 decisions, of up to 4 steps each
    assert model.num_timesteps == env.env_steps and 200 <= env.env_steps < 200 + 4 * 4
    assert model.decisions < env.env_steps  # options of up to 4 steps
    assert all(b - a >= 25 for a, b in zip([0] + copies, copies)) and len(copies) >= 200 // 25 - 2


def test_env_step_budget_stops_any_sb3_algorithm():
    env = OptionWrapper(ImageGrid(size=6, max_steps=30), [move(0, "right", 4), move(1, "down", 4)], gamma=0.9)
    budget = EnvStepBudget(150)
    model = DQN("MlpPolicy", env, gamma=0.9, learning_starts=10, policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(10_000, callback=budget)
    assert 150 <= budget.env_steps < 150 + 4 and budget.env_steps == env.env_steps
    assert model.num_timesteps < 150  # SB3's own count is in decisions
    with pytest.raises(ValueError, match="max_env_steps=0"):
        EnvStepBudget(0)


# ---------------------------------------------------------------------- the termination trigger
def test_enter_and_level_differ_for_an_option_started_inside_its_termination():
    def at_bottom(image):
        return agent_cell(image)[0] == image.shape[0] - 1

    left = Option(lambda image: 2, name="left", max_steps=6, termination=at_bottom)
    down = move(1, "down", max_steps=6)
    lengths = {}
    for trigger in ("enter", "level"):
        env = OptionWrapper(ImageGrid(size=3, max_steps=50), [left, down], termination_trigger=trigger)
        env.reset(seed=0)
        env.step(1)  # down to the bottom row (the walls hold it there)
        _, _, _, _, info = env.step(0)  # left, whose termination already holds
        lengths[trigger] = info["option_duration"]
    assert lengths == {"enter": 6, "level": 1}


def test_option_dqn_masks_every_env_of_a_vec_env():
    from stable_baselines3.common.env_util import make_vec_env

    vec = make_vec_env(
        lambda: OptionWrapper(ImageGrid(size=4), grid_options(), gamma=0.9, masked_choice="raise"), n_envs=2, seed=0
    )
    model = OptionDQN("MlpPolicy", vec, gamma=0.9, learning_starts=20, seed=0, policy_kwargs={"net_arch": [16]})
    model.learn(200)  # a masked choice in either env would raise
    assert model.decisions >= 200 and model.replay_buffer.next_action_masks.shape[1] == 2


def test_maskable_ppo_reads_the_wrappers_action_masks():
    from sb3_contrib import MaskablePPO

    env = OptionWrapper(ImageGrid(size=4), grid_options(), gamma=0.9, masked_choice="raise")
    model = MaskablePPO(
        "MlpPolicy", env, gamma=0.9, n_steps=64, batch_size=32, seed=0, policy_kwargs={"net_arch": [16]}
    )
    model.learn(128)  # a masked choice would raise
    assert model.num_timesteps >= 128


def test_a_next_state_where_no_option_may_start_bootstraps_zero_by_hand():
    env = OptionWrapper(ImageGrid(size=3), grid_options(), gamma=0.9)
    model = quiet(OptionDQN("MlpPolicy", env, gamma=0.9, learning_rate=0.0, policy_kwargs={"net_arch": [4]}))
    with th.no_grad():  # Q(s, .) = 0; the target's Q(s', .) = (10, 1)
        for net, bias in ((model.q_net, (0.0, 0.0)), (model.q_net_target, (10.0, 1.0))):
            for p in net.parameters():
                p.zero_()
            net.q_net[-1].bias.copy_(th.tensor(bias))
    obs, _ = env.reset(seed=0)
    image = obs.transpose(2, 0, 1)[None]
    info = {"option_duration": 1, "action_mask": np.array([0, 0], dtype=np.int8)}
    model.replay_buffer.add(image, image, np.array([[1]]), np.array([2.0]), np.array([False]), [info])
    model.train(gradient_steps=1, batch_size=2)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(2.0 - 0.5)  # target 2 + 0.9 * 0


def test_the_wrapper_refuses_a_step_where_no_option_may_start():
    never = Option(lambda image: 0, name="never", initiation=lambda image: False)
    env = OptionWrapper(ImageGrid(size=3), [never])
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [0]
    with pytest.raises(ValueError, match="no option may start"):
        env.step(0)


def test_a_wrapped_gym_make_env_keeps_its_spec_with_options_that_cannot_be_deep_copied():
    class Unshareable:
        def __deepcopy__(self, memo):
            raise RuntimeError("a policy that cannot be copied (as an SB3 model's non-leaf tensors)")

        def __call__(self, image):
            return 0

    env = OptionWrapper(gym.make("ImageGrid-v0"), [Option(Unshareable(), name="right", max_steps=3)])
    rebuilt = env.spec.make()  # the same options, shared
    assert isinstance(rebuilt, OptionWrapper) and rebuilt.options[0] is env.options[0]
