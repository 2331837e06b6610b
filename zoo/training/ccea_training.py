"""Wiring of the CCEA baselines to the multi-rover domain (direct policies on the sparse reward)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from options_rl.common_io import atomic_write_text
from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.envs.multi_rover.skills import difference_rewards
from options_rl.evolution import EvolutionConfig
from options_rl.evolution.ccea import CCEA
from options_rl.zoo.runs.evaluation_log import EvaluationLog

METHODS = {"ccea": "CCEA (G)", "ccea_d": "CCEA (D)"}


def make_ccea(
    config: RoverConfig, credit: str, seed: int, hidden: int = 16, evolution: EvolutionConfig | None = None
) -> CCEA:
    evo = evolution or EvolutionConfig()
    sizes = [config.obs_dim, hidden, 2]

    def d_rewards(reward: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        return difference_rewards(config, np.stack([i["positions"] for i in infos]))

    return CCEA(
        BatchedRoverCore(config, n_envs=evo.population_size),
        sizes,
        evo,
        seed=seed,
        difference_rewards=d_rewards if credit == "ccea_d" else None,
    )


def evaluate_team(config: RoverConfig, ccea: CCEA, n_episodes: int, seed: int) -> np.ndarray:
    """Global reward of the team of champions over n_episodes fresh episodes."""
    reward, _ = ccea.rollout(ccea.champions()[None], seed=seed, env=BatchedRoverCore(config, n_envs=n_episodes))
    return reward


def run_ccea(
    config: RoverConfig,
    credit: str,
    seed: int,
    n_episodes: int,
    n_eval_episodes: int = 200,
    eval_every: int = 500,
    evolution: EvolutionConfig | None = None,
    run_dir: Path | None = None,
    n_test_episodes: int = 1000,
    test_every: int = 1000,
) -> dict[str, Any]:
    """Train until n_episodes episodes were played; returns per-episode rewards and evaluations.
    The team of champions is evaluated on the run's validation starts (as a selector run's) and
    tested on the held-out test starts; with `run_dir`, evaluations.npz, test.npz and
    progress.csv (one row per generation) are written there as for a selector run."""
    from options_rl.zoo.training.selector_settings import EVALUATION_SEED_BASE, TEST_STARTS_SEED
    from options_rl.zoo.training.selector_training import write_summary

    ccea = make_ccea(config, credit, seed, evolution=evolution)
    folder = None if run_dir is None else Path(run_dir)
    validation = EvaluationLog(None if folder is None else folder / "evaluations.npz")
    test = EvaluationLog(
        None if folder is None else folder / "test.npz", extra={"starts_seed": np.array(TEST_STARTS_SEED)}
    )
    start = time.perf_counter()
    rewards: list[np.ndarray] = []
    rows = ["episode,train/reward_mean"]
    played = 0
    per = ccea.episodes_per_generation
    while played < n_episodes:
        rewards.append(ccea.generation())
        played += per
        rows.append(f"{played},{float(rewards[-1].mean()):.6f}")
        last = played >= n_episodes
        if played % eval_every < per or last:
            validation.add(played, evaluate_team(config, ccea, n_eval_episodes, EVALUATION_SEED_BASE + seed))
        if played % test_every < per or last:
            test.add(played, evaluate_team(config, ccea, n_test_episodes, TEST_STARTS_SEED))
    seconds = time.perf_counter() - start
    if folder is not None:
        atomic_write_text(folder / "progress.csv", "\n".join(rows) + "\n")
        write_summary(folder, seconds, per, played)
    return {
        "method": credit,
        "seed": seed,
        "rewards": np.concatenate(rewards)[:n_episodes],
        "evaluations": validation.means(),
        "tests": test.means(),
        "test_mean": test.last_mean,
        "seconds": seconds,
        "episodes_per_batch": per,
        "run_dir": str(run_dir) if run_dir is not None else None,
        "finished": True,
        "interrupted": None,
    }


def ccea_job(
    credit: str,
    seed: int,
    n_episodes: int,
    init_sigma: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    run_dir: str | None = None,
) -> dict[str, Any]:
    """A job for options_rl.zoo.sweeps.jobs: one CCEA run on a rover task (env_kwargs: RoverConfig overrides;
    init_sigma: the initial weight scale, default EvolutionConfig's, the one tuned for the skills)."""
    evolution = EvolutionConfig() if init_sigma is None else EvolutionConfig(init_sigma=init_sigma)
    config = RoverConfig.from_dict(env_kwargs or {})
    return run_ccea(config, credit, seed, n_episodes, evolution=evolution, run_dir=Path(run_dir) if run_dir else None)
