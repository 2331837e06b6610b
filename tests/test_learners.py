"""Option selectors: learning on a known task, PER maths, files, resume, reproducibility."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import OptionSelectors, PrioritizedOptionReplayBuffer, SelectorConfig
from options_rl.learners.algorithms.losses import hysteretic_weights
from options_rl.learners.data.prioritized import SumTree
from options_rl.learners.networks.q_networks import StackedQNetwork
from options_rl.wrappers import BatchedOptionRunner
from tests.test_wrappers import rover_skills
from tests.tiny_envs import MatrixGame, index_options

FAST = dict(n_parallel_episodes=16, learning_starts=16, batch_size=16, buffer_size=2000)


def matrix_selectors(payoff, seed=0, **overrides) -> OptionSelectors:
    game = MatrixGame(payoff)
    runner = BatchedOptionRunner(game, index_options(len(payoff)))
    return OptionSelectors(runner, config=SelectorConfig(**{**FAST, **overrides}), seed=seed)


def test_independent_learners_reach_the_optimum_of_a_simple_team_game():
    payoff = [[0.0, 0.2, 0.0], [0.2, 1.0, 0.3], [0.0, 0.3, 0.1]]
    model = matrix_selectors(payoff).learn(1600)
    assert model.predict(np.ones((1, 2, 2), np.float32)).tolist() == [[1, 1]]
    q = model.q_values(np.ones((1, 2, 2), np.float32))[0]
    assert q[0, 1] == pytest.approx(1.0, abs=0.15)  # the MC target: the expected team reward


def test_smdp_target_with_double_q_learns_too():
    payoff = [[0.0, 0.2], [0.2, 1.0]]
    model = matrix_selectors(payoff, target="smdp", double_q=True, target_update_interval=20).learn(1600)
    assert model.predict(np.ones((1, 2, 2), np.float32)).tolist() == [[1, 1]]


def test_seeded_runs_are_reproducible_and_seeds_differ():
    a = matrix_selectors([[0, 1], [1, 0]], seed=3).learn(160)
    b = matrix_selectors([[0, 1], [1, 0]], seed=3).learn(160)
    c = matrix_selectors([[0, 1], [1, 0]], seed=4).learn(160)
    obs = np.ones((1, 2, 2), np.float32)
    np.testing.assert_array_equal(a.q_values(obs), b.q_values(obs))
    assert a.episode_rewards == b.episode_rewards
    assert not np.array_equal(a.q_values(obs), c.q_values(obs))


# ---------------------------------------------------------------------- prioritized replay
def test_per_probabilities_and_weights_match_a_hand_computation():
    buffer = PrioritizedOptionReplayBuffer(8, spaces.Box(0, 1, (1,)), spaces.Discrete(2), alpha=0.5, eps=0.0)
    buffer.extend(np.zeros((4, 1)), np.zeros(4), np.zeros(4), np.zeros((4, 1)), np.ones(4), np.ones(4))
    buffer.update_priorities(np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]))
    # p^alpha = 1, 2, 3, 4 -> P = 0.1, 0.2, 0.3, 0.4
    np.testing.assert_allclose(buffer.probabilities(np.arange(4)), [0.1, 0.2, 0.3, 0.4])
    rng = np.random.default_rng(0)
    inds, weights = buffer.sample_indices(4, beta=0.5, rng=rng)
    expected = (4 * np.array([0.1, 0.2, 0.3, 0.4])[inds]) ** -0.5
    np.testing.assert_allclose(weights, expected / expected.max(), rtol=1e-6)
    counts = np.bincount(np.concatenate([buffer.sample_indices(4, 0.5, rng)[0] for _ in range(5000)]), minlength=4)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.01)
    assert buffer.max_priority == 16.0


def test_sum_tree_finds_prefix_masses():
    tree = SumTree(5)
    tree.update(np.arange(5), np.array([1.0, 0.0, 2.0, 3.0, 4.0]))
    assert tree.total == 10.0
    assert tree.find(np.array([0.5, 1.5, 2.9, 3.1, 5.9, 6.1, 9.99])).tolist() == [0, 2, 2, 3, 3, 4, 4]


def test_hysteretic_weights_by_hand():
    td = torch.tensor([[0.5, -0.5, 0.0, -2.0]])
    np.testing.assert_allclose(hysteretic_weights(td, 0.2).numpy(), [[1.0, 0.2, 1.0, 0.2]])
    assert hysteretic_weights(td, 1.0).tolist() == [[1.0, 1.0, 1.0, 1.0]]
    model = matrix_selectors([[0, 1], [1, 0]], hysteretic_weight=0.2)
    batch = {
        "observations": torch.ones(2, 2, 2),
        "actions": torch.zeros(2, 2, dtype=torch.int64),
        "rewards": torch.tensor([[10.0, -10.0], [10.0, -10.0]]),
        "weights": torch.ones(2, 2),
    }
    q = model.q_net(batch["observations"])[..., 0].detach()
    td = batch["rewards"] - q
    expected = (torch.where(td < 0, 0.2, 1.0) * td**2).mean(dim=1).sum()
    loss, _ = model.loss(batch)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-6)


# ---------------------------------------------------------------------- files
def rover_selectors(seed=0, **overrides) -> OptionSelectors:
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    return OptionSelectors(
        runner,
        config=SelectorConfig(**{**FAST, "n_parallel_episodes": 8, "learning_starts": 8, **overrides}),
        seed=seed,
    )


def test_save_load_reproduces_q_values_and_exports_sb3_qnetworks(tmp_path):
    model = rover_selectors().learn(24)
    path = model.save(tmp_path / "model.zip")
    loaded = OptionSelectors.load(path, BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills()))
    obs = BatchedRoverCore(RoverConfig(), n_envs=5).reset(seed=1)
    np.testing.assert_array_equal(model.q_values(obs), loaded.q_values(obs))
    obs_space = spaces.Box(0, 1, (24,), np.float32)
    sb3 = model.q_net.to_sb3_qnetwork(3, obs_space, spaces.Discrete(4))
    with torch.no_grad():
        np.testing.assert_allclose(sb3(torch.as_tensor(obs[:, 3])).numpy(), model.q_values(obs)[:, 3], rtol=1e-5)
    other = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills()[:3])
    with pytest.raises(ValueError, match="4 options"):
        OptionSelectors.load(path, other)


def test_model_files_never_unpickle(tmp_path):
    import json
    import zipfile

    path = rover_selectors().save(tmp_path / "model.zip")
    with zipfile.ZipFile(path) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    data = json.loads(entries["data"])
    data["evil"] = {":serialized:": "gASVAAAA"}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    with pytest.raises(ValueError, match="pickled code"):
        OptionSelectors.read_model(path)
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable selector model"):
        OptionSelectors.read_model(tmp_path / "bad.zip")


def test_resume_after_an_interruption_equals_the_uninterrupted_run(tmp_path):
    for replay in ("uniform", "prioritized"):
        straight = rover_selectors(seed=5, replay=replay, committed_exploration=0.5).learn(48)
        first = rover_selectors(seed=5, replay=replay, committed_exploration=0.5)
        first.learn(48, callback=lambda m: m.episodes_done < 24)  # "Ctrl-C" after 24 episodes
        assert first.episodes_done == 24
        first.save_checkpoint(tmp_path / replay)
        resumed = rover_selectors(seed=5, replay=replay, committed_exploration=0.5)
        resumed.load_checkpoint(tmp_path / replay)
        resumed.learn(24, reset_num_episodes=False)
        obs = BatchedRoverCore(RoverConfig(), n_envs=4).reset(seed=2)
        np.testing.assert_array_equal(straight.q_values(obs), resumed.q_values(obs))
        assert straight.episode_rewards == resumed.episode_rewards
        assert straight.updates_done == resumed.updates_done


def test_stacked_network_agents_are_independent():
    net = StackedQNetwork(3, 4, 2, (5,))
    x = torch.randn(3, 7, 4, requires_grad=False)
    loss = net(x)[1].sum()  # only agent 1's output
    loss.backward()
    assert net.weights[0].grad[1].abs().sum() > 0
    assert net.weights[0].grad[0].abs().sum() == 0 and net.weights[0].grad[2].abs().sum() == 0


def test_bad_selector_config_is_named():
    with pytest.raises(ValueError, match="target='td'"):
        SelectorConfig(target="td")
    with pytest.raises(ValueError, match="hysteretic_weight=0.0"):
        SelectorConfig(hysteretic_weight=0.0)
    with pytest.raises(ValueError, match="gamma_typo"):
        SelectorConfig.from_dict({"gamma_typo": 0.9})


def test_sb3_style_add_records_option_durations_for_the_discounts():
    from options_rl.learners import OptionReplayBuffer

    buffer = OptionReplayBuffer(8, spaces.Box(0, 1, (1,)), spaces.Discrete(2), gamma=0.9)
    buffer.add(np.zeros(1), np.ones(1), np.array([1]), np.array([0.5]), np.array([0.0]), [{}], duration=5)
    buffer.add(np.zeros(1), np.ones(1), np.array([0]), np.array([0.5]), np.array([0.0]), [{}])  # a primitive step
    samples = buffer._get_samples(np.array([0, 1]))
    np.testing.assert_allclose(samples.discounts.numpy().ravel(), [0.9**5, 0.9], rtol=1e-6)
