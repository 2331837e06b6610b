"""The jobs of selector runs for options_rl.zoo.sweeps.jobs: one seed per job, or (`--vectorize`) one group of
seeds per job trained as one computation. Each job's function takes plain arguments, so that
it crosses processes and machines; its run folders get config.yml and command.txt first."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from options_rl.learners.files.persistence import has_checkpoint
from options_rl.learners.seed_batch import not_batched_reason
from options_rl.zoo.domains.registry import DEFAULT_ENV_ID
from options_rl.zoo.runs.digests import DIGESTS_KEY, input_digests
from options_rl.zoo.runs.folders import write_run_metadata
from options_rl.zoo.sweeps.jobs import Job
from options_rl.zoo.training.seed_batch_training import train_seed_batch
from options_rl.zoo.training.selector_settings import SelectorRunHyperparams
from options_rl.zoo.training.selector_training import SelectorRun


def write_selector_metadata(
    run_dir: Path,
    skills: str,
    hp: SelectorRunHyperparams,
    seed: int,
    method: str,
    env_id: str,
    task: str | None,
    **extra: Any,
) -> None:
    """A selector run folder's config.yml (with the method's and the task's names, for the
    report) and command.txt."""
    meta = {
        "env_id": env_id,
        "seed": seed,
        "skills": skills,
        DIGESTS_KEY: input_digests(skills, env_id),
        "method": method,
        "hyperparams": hp.to_dict(),
        **extra,
    }
    write_run_metadata(run_dir, meta if task is None else {**meta, "task": task})


def _shared_kwargs(
    skills: str, hp: SelectorRunHyperparams, method: str, env_id: str, tensorboard_log: str | None, device: str
) -> dict[str, Any]:
    """The job arguments a per-seed and a vectorised selector job share (plain values)."""
    return {
        "library": skills,
        "hyperparams": hp.to_dict(),
        "method": method,
        "env_id": env_id,
        "tensorboard_log": None if tensorboard_log is None else str(tensorboard_log),
        "device": device,
    }


def selector_job(
    run_dir: Path,
    skills: str,
    hp: SelectorRunHyperparams,
    seed: int,
    method: str = "selector",
    env_id: str = DEFAULT_ENV_ID,
    task: str | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> Job:
    """Write the run folder's config.yml (with the method's and the task's names, for the report)
    and command.txt, and return the (resumable) job that trains it."""
    write_selector_metadata(run_dir, skills, hp, seed, method, env_id, task)
    return Job(
        "options_rl.zoo.training.selector_jobs:train_selector_job",
        {"run_dir": str(run_dir), "seed": seed, **_shared_kwargs(skills, hp, method, env_id, tensorboard_log, device)},
        label=f"{method} seed {seed}",
        resumable=True,
    )


def train_selector_job(
    run_dir: str,
    library: str,
    hyperparams: dict[str, Any],
    seed: int,
    method: str = "selector",
    resume: bool = False,
    env_id: str = DEFAULT_ENV_ID,
    stop_at: int | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """A job for options_rl.zoo.sweeps.jobs: one seed's run in `run_dir` (plain arguments, so it crosses processes).
    With `resume`, it continues from the folder's checkpoint where there is one (a retried or
    resumed job), else starts afresh; with `stop_at`, it checkpoints and stops there (a stage
    of a pruned search) and continues to hp.n_episodes on a later resume."""
    run = SelectorRun(
        Path(run_dir),
        Path(library),
        SelectorRunHyperparams.from_dict(hyperparams),
        seed,
        env_id,
        tensorboard_log,
        device,
    )
    result = run.train(progress=False, resume=resume and has_checkpoint(run_dir), stop_at=stop_at)
    return {**result, "method": method}


def seed_batch_job(
    run_dirs: list[Path],
    skills: str,
    hp: SelectorRunHyperparams,
    seeds: list[int],
    method: str = "selector",
    env_id: str = DEFAULT_ENV_ID,
    task: str | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> Job:
    """Write each seed's config.yml and command.txt (as selector_job does) and return the one
    (resumable) job that trains the seeds together."""
    if len(run_dirs) != len(seeds):
        raise ValueError(f"seed_batch_job: {len(run_dirs)} run folders for {len(seeds)} seeds")
    for run_dir, seed in zip(run_dirs, seeds):
        write_selector_metadata(run_dir, skills, hp, seed, method, env_id, task, vectorized_with=list(seeds))
    return Job(
        "options_rl.zoo.training.selector_jobs:train_seed_batch_job",
        {
            "run_dirs": [str(d) for d in run_dirs],
            "seeds": list(seeds),
            **_shared_kwargs(skills, hp, method, env_id, tensorboard_log, device),
        },
        label=f"{method} seeds {seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else f"{method} seed {seeds[0]}",
        resumable=True,
    )


def train_seed_batch_job(
    run_dirs: list[str],
    library: str,
    hyperparams: dict[str, Any],
    seeds: list[int],
    method: str = "selector",
    resume: bool = False,
    env_id: str = DEFAULT_ENV_ID,
    stop_at: int | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """A job for options_rl.zoo.sweeps.jobs: the seeds' runs trained together; the result holds each seed's
    result under "seed_results" (options_rl.zoo.sweeps.runner.expand_results flattens them)."""
    hp = SelectorRunHyperparams.from_dict(hyperparams)
    runs = [
        SelectorRun(Path(d), Path(library), hp, seed, env_id, tensorboard_log, device)
        for d, seed in zip(run_dirs, seeds)
    ]
    results = [{**r, "method": method} for r in train_seed_batch(runs, progress=False, resume=resume, stop_at=stop_at)]
    return {
        "seed_results": results,
        "seeds": list(seeds),
        "method": method,
        "interrupted": next((r["interrupted"] for r in results if r["interrupted"]), None),
        "finished": all(r["finished"] for r in results),
    }


def batchable(hp: SelectorRunHyperparams) -> bool:
    """Whether SeedBatch trains this config's seeds together (seed_batch.not_batched_reason)."""
    return not_batched_reason(hp.selector) is None


def selector_jobs(
    method_dir: Path,
    skills: str,
    hp: SelectorRunHyperparams,
    seeds: list[int],
    method: str,
    vectorize: bool = False,
    workers: int = 1,
    **job_kwargs: Any,
) -> list[Job]:
    """The jobs of one method's seeds, each in method_dir/seed_<s>: with `vectorize` (and a
    config SeedBatch can batch), one job per group of seeds (one group per worker), else one
    job per seed. job_kwargs: env_id, task, tensorboard_log, device."""
    dirs = {seed: Path(method_dir) / f"seed_{seed}" for seed in seeds}
    for d in dirs.values():
        d.mkdir(parents=True)
    if vectorize and not batchable(hp):
        print(f"--vectorize: {method}: {not_batched_reason(hp.selector)}: one job per seed")
    if vectorize and batchable(hp):
        return [
            seed_batch_job([dirs[s] for s in group], skills, hp, group, method=method, **job_kwargs)
            for group in seed_groups(seeds, workers)
        ]
    return [selector_job(dirs[s], skills, hp, s, method=method, **job_kwargs) for s in seeds]


def seed_groups(seeds: list[int], n_groups: int) -> list[list[int]]:
    """The seeds split into at most n_groups consecutive groups of near-equal size (one per worker)."""
    n = max(1, min(n_groups, len(seeds)))
    size, extra = divmod(len(seeds), n)
    out, start = [], 0
    for g in range(n):
        end = start + size + (1 if g < extra else 0)
        out.append(seeds[start:end])
        start = end
    return out
