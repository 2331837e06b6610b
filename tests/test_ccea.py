"""CCEA team formation, difference rewards on hand-placed states, and a run on the rover core."""

import numpy as np
import pytest

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.envs.multi_rover.skills import difference_rewards, sequence_progress
from options_rl.evolution import EvolutionConfig
from options_rl.evolution.ccea import CCEA, form_teams


def test_team_formation_covers_every_individual_once():
    teams = form_teams(50, 8, np.random.default_rng(0))
    assert teams.shape == (50, 8)
    for a in range(8):
        assert sorted(teams[:, a]) == list(range(50))
    assert not np.array_equal(teams[:, 0], teams[:, 1])


def hold(positions: np.ndarray, steps: int = 3) -> np.ndarray:
    """A trajectory [T, 1, N, 2] standing still at `positions` [N, 2]."""
    return np.repeat(positions[None, None], steps, axis=0)


def test_difference_rewards_on_hand_placed_states():
    cfg = RoverConfig()
    far = np.stack([np.linspace(-2, 2, 8), np.full(8, -9.5)], axis=-1)
    positions = far.copy()
    positions[0:3] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]  # exactly 3 at type 0: each is needed
    d = difference_rewards(cfg, hold(positions))
    np.testing.assert_allclose(d[0, :3], 0.25)
    np.testing.assert_allclose(d[0, 3:], 0.0)  # far rovers contribute nothing
    positions[3] = [-8.2, 4.2]  # a fourth rover: no single one is needed any more
    np.testing.assert_allclose(difference_rewards(cfg, hold(positions))[0], 0.0)


def test_difference_rewards_follow_the_sequence_in_time():
    cfg = RoverConfig()
    far = np.stack([np.linspace(-2, 2, 8), np.full(8, -9.5)], axis=-1)
    first, second = far.copy(), far.copy()
    first[0:3] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]  # type 0 at step 0
    second[0:3] = [[8.0, 4.0], [8.5, 4.0], [7.5, 4.0]]  # then type 1 at step 1
    trajectory = np.stack([first, second])[:, None]
    assert sequence_progress(cfg, trajectory, np.ones((1, 8), bool)).tolist() == [2]
    np.testing.assert_allclose(difference_rewards(cfg, trajectory)[0], [0.5] * 3 + [0.0] * 5)


def test_difference_rewards_match_the_core_on_a_rollout():
    cfg = RoverConfig()
    core = BatchedRoverCore(cfg, n_envs=64)
    core.reset(seed=0)
    rng = np.random.default_rng(0)
    trail = []
    for _ in range(cfg.max_cycles):
        *_, reward, _, _, info = core.step(rng.uniform(-1, 1, (64, 8, 2)))
        trail.append(info["positions"])
    replay = sequence_progress(cfg, np.stack(trail), np.ones((64, 8), bool))
    np.testing.assert_array_equal(replay, info["progress"])


def test_ccea_runs_on_the_rover_core_and_counts_episodes():
    cfg = RoverConfig(max_cycles=20)
    evo = EvolutionConfig(population_size=10)
    sizes = [cfg.obs_dim, 16, 2]

    def d_rewards(reward, infos):
        return difference_rewards(cfg, np.stack([i["positions"] for i in infos]))

    for credit in (None, d_rewards):
        ccea = CCEA(BatchedRoverCore(cfg, n_envs=20), sizes, evo, seed=0, difference_rewards=credit)
        before = ccea.populations.copy()
        rewards = ccea.generation()
        assert rewards.shape == (20,) and ccea.episodes_per_generation == 20
        assert not np.array_equal(before, ccea.populations) and ccea.champions().shape == (
            8,
            ccea.populations.shape[-1],
        )


# Rovers that observe a POI alone from farther away: random teams score, so rewards vary.
EASY = {"coupling": 1, "obs_radius": 5.0}


def test_a_team_on_several_envs_acts_as_the_same_team_copied_to_each():
    from options_rl.zoo.training.ccea_training import make_ccea

    cfg = RoverConfig(**EASY)
    run = make_ccea(cfg, "ccea", 3, evolution=EvolutionConfig(population_size=10))
    teams = run.populations.transpose(1, 0, 2)[:5]  # [5 teams, N, n_params]
    env = BatchedRoverCore(cfg, n_envs=20)
    shared, _ = run.rollout(teams, seed=7, env=env)
    copied, _ = run.rollout(np.repeat(teams, 4, axis=0), seed=7, env=env)
    np.testing.assert_array_equal(shared, copied)
    assert shared.std() > 0  # the teams score differently: the comparison can fail
    with pytest.raises(ValueError, match="3 teams cannot share 20 envs equally"):
        run.rollout(teams[:3], seed=7, env=env)
