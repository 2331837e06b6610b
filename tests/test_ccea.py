"""CCEA team formation, difference rewards on hand-placed states, and a run on the rover core."""

import numpy as np
import pytest

from envs.multi_rover import BatchedRoverCore, RoverConfig
from envs.multi_rover.skills import difference_rewards, sequence_progress
from options_rl.evolution import EvolutionConfig
from options_rl.evolution.ccea import CCEA, CCEABatch, form_teams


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


# Rovers that observe a POI alone from far away: random teams score, so fitness is not all ties.
EASY = {"coupling": 1, "obs_radius": 5.0}


def test_ccea_runs_evolved_as_one_batch_equal_the_runs_alone():
    from zoo.ccea_training import make_ccea

    cfg = RoverConfig(**EASY)
    evo = EvolutionConfig(population_size=10)
    for credit in ("ccea", "ccea_d"):
        seeds = [4, 9, 13]
        alone = [make_ccea(cfg, credit, s, evolution=evo) for s in seeds]
        rewards_alone = [[run.generation() for _ in range(3)] for run in alone]
        together = [make_ccea(cfg, credit, s, evolution=evo) for s in seeds]
        batch = CCEABatch(together, BatchedRoverCore(cfg, n_envs=10 * len(seeds)))
        rewards_batch = [batch.generation() for _ in range(3)]
        for s, (a, b) in enumerate(zip(alone, together)):
            np.testing.assert_array_equal(a.populations, b.populations)
            assert a.rng.bit_generator.state == b.rng.bit_generator.state
            for g in range(3):
                np.testing.assert_array_equal(rewards_alone[s][g], rewards_batch[g][s])
        assert not np.array_equal(alone[0].populations, alone[1].populations)
        assert all(r.std() > 0 for run in rewards_alone for r in run)


def test_a_ccea_batch_refuses_runs_of_other_settings_by_name():
    from zoo.ccea_training import make_ccea

    cfg = RoverConfig()
    runs = [make_ccea(cfg, "ccea", 0), make_ccea(cfg, "ccea_d", 1)]
    with pytest.raises(ValueError, match="same network, evolution config, envs and credit"):
        CCEABatch(runs, BatchedRoverCore(cfg, n_envs=100))
    with pytest.raises(ValueError, match="env has 60 envs; 2 runs of 50 envs need 100"):
        CCEABatch(runs[:1] * 2, BatchedRoverCore(cfg, n_envs=60))


def test_the_batched_ccea_job_writes_each_seed_as_a_separate_run(tmp_path):
    from zoo.ccea_training import ccea_batch_job, ccea_job

    for s in (2, 3):
        (tmp_path / f"alone_{s}").mkdir()
        (tmp_path / f"batch_{s}").mkdir()
        ccea_job("ccea_d", s, 200, env_kwargs=EASY, run_dir=str(tmp_path / f"alone_{s}"))
    dirs = [str(tmp_path / f"batch_{s}") for s in (2, 3)]
    result = ccea_batch_job("ccea_d", [2, 3], 200, env_kwargs=EASY, run_dirs=dirs)
    assert [r["seed"] for r in result["seed_results"]] == [2, 3]
    for s in (2, 3):
        for name in ("evaluations.npz", "test.npz"):
            a, b = np.load(tmp_path / f"alone_{s}" / name), np.load(tmp_path / f"batch_{s}" / name)
            assert a.files == b.files
            for key in a.files:
                np.testing.assert_array_equal(a[key], b[key])
            assert a["results"].std() > 0  # the teams score: the comparison can fail
        assert (tmp_path / f"alone_{s}" / "progress.csv").read_text() == (
            tmp_path / f"batch_{s}" / "progress.csv"
        ).read_text()


def test_vectorized_experiments_train_the_ccea_seeds_in_one_job_per_worker(tmp_path):
    from argparse import Namespace

    from zoo.experiment import ccea_jobs
    from zoo.task_suite import get_task

    args = Namespace(vectorize=True, workers=2, ccea_init_sigma=None)
    jobs = ccea_jobs(tmp_path / "ccea", "ccea", [0, 1, 2], 100, args, get_task("default"))
    assert [j.target for j in jobs] == ["zoo.ccea_training:ccea_batch_job"] * 2
    assert [j.kwargs["seeds"] for j in jobs] == [[0, 1], [2]]
    assert jobs[1].kwargs["run_dirs"] == [str(tmp_path / "ccea" / "seed_2")]
    assert all((tmp_path / "ccea" / f"seed_{s}" / "config.yml").is_file() for s in range(3))
    args.vectorize = False
    per_seed = ccea_jobs(tmp_path / "ccea_d", "ccea_d", [0, 1, 2], 100, args, get_task("default"))
    assert [(j.target, j.kwargs["seed"]) for j in per_seed] == [("zoo.ccea_training:ccea_job", s) for s in range(3)]
