"""Wiring of the CCEA baselines to the multi-rover domain (direct policies on the sparse reward)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from envs.multi_rover import BatchedRoverCore, RoverConfig
from envs.multi_rover.skills import difference_rewards
from options_rl.common_io import atomic_write_text
from options_rl.evolution import EvolutionConfig
from options_rl.evolution.ccea import CCEA, CCEABatch
from zoo.evaluation_log import EvaluationLog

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


def evaluate_teams(config: RoverConfig, runs: list[CCEA], n_episodes: int, seeds: list[int]) -> list[np.ndarray]:
    """Global reward [n_episodes] of each run's team of champions on fresh episodes (run s's
    reset from seeds[s]), all played in one env of len(runs) x n_episodes."""
    teams = np.concatenate([np.repeat(run.champions()[None], n_episodes, axis=0) for run in runs])
    env = BatchedRoverCore(config, n_envs=n_episodes * len(runs))
    reward, _ = runs[0].rollout(teams, seed=seeds[0] if len(runs) == 1 else list(seeds), env=env)
    return [reward[s * n_episodes : (s + 1) * n_episodes] for s in range(len(runs))]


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
    """One seed's run (run_ccea_batch of one seed)."""
    return run_ccea_batch(
        config,
        credit,
        [seed],
        n_episodes,
        n_eval_episodes,
        eval_every,
        evolution,
        None if run_dir is None else [run_dir],
        n_test_episodes,
        test_every,
    )[0]


def run_ccea_batch(
    config: RoverConfig,
    credit: str,
    seeds: list[int],
    n_episodes: int,
    n_eval_episodes: int = 200,
    eval_every: int = 500,
    evolution: EvolutionConfig | None = None,
    run_dirs: list[Path] | None = None,
    n_test_episodes: int = 1000,
    test_every: int = 1000,
) -> list[dict[str, Any]]:
    """Train every seed's CCEA until n_episodes episodes were played, the seeds together
    (CCEABatch: each evolves exactly as alone); returns each seed's per-episode rewards and
    evaluations. Each team of champions is evaluated on its run's validation starts (as a
    selector run's) and tested on the held-out test starts; with `run_dirs`, each seed's
    evaluations.npz, test.npz, progress.csv (one row per generation) and summary.json (its
    share of the wall seconds) are written there as for a selector run."""
    from zoo.selector_settings import EVALUATION_SEED_BASE, TEST_STARTS_SEED
    from zoo.selector_training import write_summary

    runs = [make_ccea(config, credit, seed, evolution=evolution) for seed in seeds]
    batch = CCEABatch(runs, BatchedRoverCore(config, n_envs=len(runs) * runs[0].env.n_envs))
    folders = [None] * len(seeds) if run_dirs is None else [Path(d) for d in run_dirs]
    validation = [EvaluationLog(None if f is None else f / "evaluations.npz") for f in folders]
    starts = {"starts_seed": np.array(TEST_STARTS_SEED)}
    test = [EvaluationLog(None if f is None else f / "test.npz", extra=starts) for f in folders]
    start = time.perf_counter()
    rewards: list[list[np.ndarray]] = [[] for _ in seeds]
    rows = [["episode,train/reward_mean"] for _ in seeds]
    played = 0
    per = runs[0].episodes_per_generation
    while played < n_episodes:
        played += per
        for own, row, reward in zip(rewards, rows, batch.generation()):
            own.append(reward)
            row.append(f"{played},{float(reward.mean()):.6f}")
        last = played >= n_episodes
        if played % eval_every < per or last:
            returns = evaluate_teams(config, runs, n_eval_episodes, [EVALUATION_SEED_BASE + s for s in seeds])
            for log, r in zip(validation, returns):
                log.add(played, r)
        if played % test_every < per or last:
            for log, r in zip(test, evaluate_teams(config, runs, n_test_episodes, [TEST_STARTS_SEED] * len(seeds))):
                log.add(played, r)
    seconds = (time.perf_counter() - start) / len(seeds)  # each seed's share of the wall time
    for folder, row in zip(folders, rows):
        if folder is not None:
            atomic_write_text(folder / "progress.csv", "\n".join(row) + "\n")
            write_summary(folder, seconds, per, played)
    return [
        {
            "method": credit,
            "seed": seed,
            "rewards": np.concatenate(own)[:n_episodes],
            "evaluations": val.means(),
            "tests": tst.means(),
            "test_mean": tst.last_mean,
            "seconds": seconds,
            "episodes_per_batch": per,
            "run_dir": str(folder) if folder is not None else None,
            "finished": True,
            "interrupted": None,
        }
        for seed, own, val, tst, folder in zip(seeds, rewards, validation, test, folders)
    ]


def ccea_job(
    credit: str,
    seed: int,
    n_episodes: int,
    init_sigma: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    run_dir: str | None = None,
) -> dict[str, Any]:
    """A job for zoo.jobs: one CCEA run on a rover task (env_kwargs: RoverConfig overrides;
    init_sigma: the initial weight scale, default EvolutionConfig's, the one tuned for the skills)."""
    runs = None if run_dir is None else [run_dir]
    return ccea_batch_job(credit, [seed], n_episodes, init_sigma, env_kwargs, runs)["seed_results"][0]


def ccea_batch_job(
    credit: str,
    seeds: list[int],
    n_episodes: int,
    init_sigma: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    run_dirs: list[str] | None = None,
) -> dict[str, Any]:
    """A job for zoo.jobs: the seeds' CCEA runs trained together (`--vectorize`); the result
    holds each seed's result under "seed_results" (zoo.jobs.expand_results flattens them)."""
    evolution = EvolutionConfig() if init_sigma is None else EvolutionConfig(init_sigma=init_sigma)
    config = RoverConfig.from_dict(env_kwargs or {})
    folders = None if run_dirs is None else [Path(d) for d in run_dirs]
    results = run_ccea_batch(config, credit, list(seeds), n_episodes, evolution=evolution, run_dirs=folders)
    return {"seed_results": results, "seeds": list(seeds), "method": credit, "interrupted": None, "finished": True}
