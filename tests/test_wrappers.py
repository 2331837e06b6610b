"""Option wrappers: semi-MDP semantics, Gymnasium/PettingZoo API checks, SB3 interop, batched agreement."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test
from stable_baselines3 import DQN, PPO

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig, SingleRoverEnv, parallel_env
from options_rl.options import MLPPolicy, Option, SensorThreshold
from options_rl.options.mlp import n_params
from options_rl.wrappers import BatchedOptionRunner, ObservationChanged, OptionWrapper, ParallelOptionWrapper
from tests.tiny_envs import Corridor, DiscreteCorridor, KeyCorridor


def push(direction: float, max_steps: int = 10, **kwargs) -> Option:
    return Option(
        lambda obs: np.array([direction], dtype=np.float32),
        name=f"push_{direction:+.0f}",
        max_steps=max_steps,
        **kwargs,
    )


# ---------------------------------------------------------------------- single agent
def test_durations_and_discounted_returns_by_hand():
    env = OptionWrapper(Corridor(length=100, max_steps=12, step_reward=lambda t: float(t)), [push(1, 5)], gamma=0.5)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(0)
    assert info["option_duration"] == 5 and info["option_rewards"] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert reward == pytest.approx(1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 4 + 0.0625 * 5)
    assert info["option"] == "push_+1"
    env.step(0)
    _, reward, terminated, truncated, info = env.step(0)  # the episode's end cuts the third option to 2 steps
    assert info["option_duration"] == 2 and info["option_rewards"] == [11.0, 12.0] and truncated
    assert reward == pytest.approx(11 + 0.5 * 12)


def test_termination_cuts_an_option_short():
    stop_at_half = lambda obs: obs[0] >= 0.5  # noqa: E731
    env = OptionWrapper(Corridor(length=10), [push(1, 10, termination=stop_at_half)], gamma=1.0)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(0)
    assert info["option_duration"] == 5 and obs[0] == pytest.approx(0.5)


def test_action_masks_follow_initiation_sets():
    left_half = lambda obs: obs[0] < 0.5  # noqa: E731
    env = OptionWrapper(Corridor(length=10), [push(1, 3), push(-1, 3, initiation=left_half)], masked_choice="raise")
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [1, 1]
    env.step(0)
    _, _, _, _, info = env.step(0)  # x = 6: the second option may not start
    assert info["action_mask"].tolist() == [1, 0]
    with pytest.raises(ValueError, match="push_-1.*initiation set"):
        env.step(1)
    with pytest.raises(ValueError, match="chose 2: must be an option index"):
        env.step(2)


def test_option_wrapper_passes_check_env():
    check_env(OptionWrapper(Corridor(), [push(1), push(-1)]), skip_render_check=True)
    check_env(OptionWrapper(SingleRoverEnv(), [random_skill(0), random_skill(1)]), skip_render_check=True)


def greedy_return(model, env) -> float:
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            break
    return total


def decoy_corridor() -> Corridor:
    """Start 5 from a decoy end paying 0.1 and 35 from the goal paying 1 (60 steps)."""
    return Corridor(length=40, max_steps=60, start=5.0, near_reward=0.1)


@pytest.mark.slow
def test_sb3_dqn_with_two_options_solves_what_the_flat_agent_does_not():
    kwargs = dict(
        learning_starts=100,
        exploration_fraction=0.5,
        train_freq=1,
        target_update_interval=50,
        learning_rate=3e-3,
        seed=0,
        verbose=0,
        policy_kwargs={"net_arch": [32]},
    )
    options = [push(1), push(-1)]
    model = DQN("MlpPolicy", OptionWrapper(KeyCorridor(), options, gamma=0.99), **kwargs).learn(3000)
    # right x 4 (the key on the 5th step of the 4th), then left x 4 (x = 0 on the 10th step): 0.99^9
    assert greedy_return(model, OptionWrapper(KeyCorridor(), options, gamma=0.99)) == pytest.approx(0.99**9)
    for seed in (0, 1, 2):  # a negative claim, so over several seeds
        flat = DQN("MlpPolicy", DiscreteCorridor(KeyCorridor()), **{**kwargs, "seed": seed}).learn(3000)
        assert greedy_return(flat, DiscreteCorridor(KeyCorridor())) < 0.5  # the decoy, or nothing


# ---------------------------------------------------------------------- SB3 policies as options
def test_sb3_trained_policy_runs_as_an_option_in_both_wrappers():
    model = PPO("MlpPolicy", SingleRoverEnv(), n_steps=64, batch_size=32, n_epochs=1, seed=0).learn(64)
    option = Option.from_sb3(model, name="ppo", max_steps=5)
    env = OptionWrapper(SingleRoverEnv(), [option])
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert info["option_duration"] == 5
    parallel = ParallelOptionWrapper(parallel_env(n_rovers=3, coupling=1), [option, random_skill(1)])
    obs, _ = parallel.reset(seed=0)
    obs, rewards, *_, infos = parallel.step({a: 0 for a in parallel.agents})
    assert infos["rover_0"]["option"] == "ppo" and infos["rover_0"]["option_duration"] == 5
    # inside the option wrapper the rover follows exactly the trajectory of the option's actions,
    # which are the model's own (up to the rounding of torch's product for one row against a block)
    wrapped, plain, by_model = OptionWrapper(SingleRoverEnv(), [option]), SingleRoverEnv(), SingleRoverEnv()
    wrapped.reset(seed=3)
    o, _ = plain.reset(seed=3)
    m, _ = by_model.reset(seed=3)
    wrapped.step(0)
    for _ in range(5):
        np.testing.assert_allclose(option.act(o), model.predict(o, deterministic=True)[0], atol=1e-5)
        o, *_ = plain.step(option.act(o))
        m, *_ = by_model.step(model.predict(m, deterministic=True)[0])
    np.testing.assert_array_equal(wrapped.env.core.positions, plain.core.positions)
    np.testing.assert_allclose(by_model.core.positions, plain.core.positions, atol=1e-4)


# ---------------------------------------------------------------------- multi-agent
def random_skill(kind: int, seed: int = 0, max_steps: int = 10) -> Option:
    cfg = RoverConfig()
    sizes = [cfg.n_sensors, 16, 2]
    params = np.random.default_rng([seed, kind]).normal(0, 1.0, n_params(sizes))
    return Option(
        MLPPolicy.from_flat(params, sizes, input_indices=range(cfg.n_sensors)),
        name=f"to_type_{kind}",
        max_steps=max_steps,
        termination=SensorThreshold(range(4 * kind, 4 * kind + 4), 0.5),
    )


def rover_skills() -> list[Option]:
    return [random_skill(k) for k in range(4)]


def test_parallel_option_wrapper_passes_the_api_test_in_both_modes():
    parallel_api_test(ParallelOptionWrapper(parallel_env(), rover_skills()), num_cycles=20)
    parallel_api_test(
        ParallelOptionWrapper(
            parallel_env(),
            rover_skills(),
            decision_mode="termination",
            sync_event=ObservationChanged(RoverConfig().next_type_indices),
        ),
        num_cycles=80,
    )


def test_fixed_mode_decides_every_ten_steps_with_returns_at_the_end():
    env = ParallelOptionWrapper(parallel_env(), rover_skills())
    env.reset(seed=0)
    decisions = 0
    while env.agents:
        _, rewards, terms, _, infos = env.step({a: i % 4 for i, a in enumerate(env.agents)})
        decisions += 1
        # everyone chooses again every 10 steps; after the last step nobody does
        assert all(
            info["option_duration"] == 10 and info["needs_decision"] == bool(env.agents) for info in infos.values()
        )
        assert infos["rover_5"]["option"] == "to_type_1"
    assert decisions == 6 and all(terms.values())
    assert len(set(rewards.values())) == 1  # gamma = 1: every agent gets the final global reward


def test_termination_mode_asks_only_the_agent_whose_option_ended():
    env = ParallelOptionWrapper(
        parallel_env(),
        [random_skill(0, max_steps=10), Option(lambda o: np.zeros(2), name="wait", max_steps=3)],
        decision_mode="termination",
    )
    obs, infos = env.reset(seed=0)
    assert all(i["needs_decision"] for i in infos.values())
    choice = {a: (1 if a == "rover_2" else 0) for a in env.agents}
    _, rewards, _, _, infos = env.step(choice)
    assert infos["rover_2"]["needs_decision"] and infos["rover_2"]["option_duration"] == 3
    assert infos["rover_2"]["primitive_steps"] == 3
    others = [a for a in env.agents if a != "rover_2"]
    waiting = [a for a in others if not infos[a]["needs_decision"]]
    assert waiting and all(rewards[a] == 0.0 and infos[a]["option_duration"] == 0 for a in waiting)
    # Actions of agents that do not need a decision are ignored: an out-of-range one does no harm.
    _, _, _, _, infos2 = env.step({a: (99 if a in waiting else 1) for a in env.agents})
    assert all(infos2[a]["option"] == "to_type_0" for a in waiting)
    positions = env.env.core.positions.copy()
    with pytest.raises(ValueError, match="chose 7"):
        env.step({a: 7 for a in env.agents})
    np.testing.assert_array_equal(env.env.core.positions, positions)  # a refused choice moves nobody


def test_termination_fires_on_arrival_and_on_sequence_advance():
    cfg = RoverConfig()
    core = BatchedRoverCore(cfg, n_envs=1)
    wait = Option(lambda o: np.zeros(2), name="wait", max_steps=10, termination=SensorThreshold(range(0, 4), 0.5))
    runner = BatchedOptionRunner(
        core, [wait], decision_mode="termination", sync_event=ObservationChanged(RoverConfig().next_type_indices)
    )
    positions = np.full((1, 8, 2), [0.0, -9.0])
    positions[0, :3] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]  # three at type 0: it is observed at step 1
    positions[0, 3] = [-8.0, 6.5]  # outside the radius
    runner.reset(positions=positions, headings=np.zeros((1, 8)))
    point = runner.step(np.zeros((1, 8), dtype=np.int64))
    assert point.steps == 1 and point.needs_decision.all()  # the sequence advanced: everyone decides


def test_batched_runner_and_parallel_wrapper_agree_step_for_step():
    for mode in ("fixed", "termination"):
        sync = ObservationChanged(RoverConfig().next_type_indices)
        runner = BatchedOptionRunner(
            BatchedRoverCore(RoverConfig(), n_envs=1), rover_skills(), decision_mode=mode, sync_event=sync
        )
        wrapper = ParallelOptionWrapper(parallel_env(), rover_skills(), decision_mode=mode, sync_event=sync)
        point = runner.reset(seed=3)
        obs, _ = wrapper.reset(seed=3)
        rng = np.random.default_rng(0)
        while wrapper.agents:
            np.testing.assert_array_equal(np.stack([obs[a] for a in wrapper.possible_agents]), point.obs[0])
            choice = rng.integers(0, 4, size=(1, 8))
            point = runner.step(choice)
            obs, rewards, _, _, infos = wrapper.step({a: choice[0, i] for i, a in enumerate(wrapper.possible_agents)})
            assert [infos[a]["needs_decision"] for a in wrapper.possible_agents] == point.needs_decision[0].tolist()
            assert [rewards[a] for a in wrapper.possible_agents] == point.option_return[0].tolist()
        assert point.done.all()


def test_batched_runner_rejects_bad_choices():
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=2), rover_skills())
    runner.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2, 8\)"):
        runner.step(np.zeros((2, 7), dtype=np.int64))
    bad = np.zeros((2, 8), dtype=np.int64)
    bad[1, 4] = 4
    with pytest.raises(ValueError, match=r"agent 4 \(env 1\) chose 4"):
        runner.step(bad)
