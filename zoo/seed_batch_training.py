"""Several seeds' selector runs trained as one computation (`--vectorize`): each seed keeps its
own run folder, exactly as a separate run writes it (config.yml, progress.csv, evaluations,
tests, model, checkpoints), and gives the same results (options_rl.learners.seed_batch).

The seeds' folders are locked together; SIGINT and SIGTERM checkpoint every seed at the end of
the current batch and stop. A resumed batch continues each seed from its own checkpoint;
seeds whose checkpoints are at different episodes (a kill between two seeds' checkpoints)
continue in groups of equal episodes. A seed's wall seconds are its share (1 / S) of the
batch's.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from pathlib import Path
from typing import Any

from options_rl.common_io import remove_stale_temp_files
from options_rl.learners import NonFiniteTrainingError
from options_rl.learners.persistence import has_checkpoint
from options_rl.learners.seed_batch import SeedBatch
from zoo.env_registry import DEFAULT_ENV_ID
from zoo.jobs import Job, one_core
from zoo.run_dirs import RunLock, write_run_metadata
from zoo.selector_training import SelectorRun, SelectorRunHyperparams, make_runner


def train_seed_batch(
    runs: list[SelectorRun], progress: bool = True, resume: bool = False, stop_at: int | None = None
) -> list[dict[str, Any]]:
    """Train the runs (one config, different seeds) together; each run's result as
    SelectorRun.train returns it. With `resume`, each run with a checkpoint continues from it."""
    if len({r.seed for r in runs}) != len(runs):
        raise ValueError(f"--vectorize: seeds {[r.seed for r in runs]} repeat")
    handlers = _install_signal_handlers(runs)
    try:
        with contextlib.ExitStack() as locks:
            for run in runs:
                locks.enter_context(RunLock(run.run_dir))
                remove_stale_temp_files(run.run_dir)
            with one_core():
                return _train_locked(runs, progress, resume, stop_at)
    finally:
        for signum, previous in handlers.items():
            signal.signal(signum, previous)


def _train_locked(runs: list[SelectorRun], progress: bool, resume: bool, stop_at: int | None) -> list[dict[str, Any]]:
    start = time.perf_counter()
    sessions = []
    try:
        for run in runs:
            run.time_share = 1.0 / len(runs)
            sessions.append(run.begin(progress, resume and has_checkpoint(run.run_dir), stop_at))
        for run, session in zip(runs, sessions):  # one clock for the batch
            run.segment_start = session.start = start
        groups: dict[int, list[int]] = {}
        for k, run in enumerate(runs):
            groups.setdefault(run.model.episodes_done, []).append(k)
        for members in groups.values():
            if any(runs[k].stop_requested for k in members):
                break
            _train_group([runs[k] for k in members], [sessions[k] for k in members])
    finally:
        for session in sessions:
            session.close()
    return [run.finish(session) for run, session in zip(runs, sessions)]


def _train_group(runs: list[SelectorRun], sessions: list[Any]) -> None:
    first = runs[0]
    hp = first.hp
    runner = make_runner(
        first.spec,
        first.library,
        hp.decision_mode,
        hp.selector.n_parallel_episodes * len(runs),
        hp.decision_period,
        hp.selector.gamma,
    )
    batch = SeedBatch([r.model for r in runs], runner)
    try:
        batch.learn(hp.n_episodes, callbacks=[s.callback for s in sessions], loggers=[s.logger for s in sessions])
    except NonFiniteTrainingError as err:
        culprit = next((r for r in runs if f"seed {r.seed}:" in str(err)), first)
        raise culprit.diverged(err) from err


def _install_signal_handlers(runs: list[SelectorRun]) -> dict[int, Any]:
    """SIGINT and SIGTERM ask every seed for a checkpoint and a stop at the end of the batch."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def request_stop(signum: int, frame: Any) -> None:
        for run in runs:
            run.stop_signal = signum

    return {signum: signal.signal(signum, request_stop) for signum in (signal.SIGINT, signal.SIGTERM)}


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
        meta = {"env_id": env_id, "seed": seed, "skills": skills, "method": method, "hyperparams": hp.to_dict()}
        meta["vectorized_with"] = list(seeds)
        write_run_metadata(run_dir, meta if task is None else {**meta, "task": task})
    return Job(
        "zoo.seed_batch_training:train_seed_batch_job",
        {
            "run_dirs": [str(d) for d in run_dirs],
            "library": skills,
            "hyperparams": hp.to_dict(),
            "seeds": list(seeds),
            "method": method,
            "env_id": env_id,
            "tensorboard_log": None if tensorboard_log is None else str(tensorboard_log),
            "device": device,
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
    """A job for zoo.jobs: the seeds' runs trained together; the result holds each seed's
    result under "seed_results" (zoo.jobs.expand_results flattens them)."""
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
    """Whether SeedBatch trains this config's seeds together (not with shared parameters or leniency)."""
    return hp.selector.parameter_sharing == "none" and not hp.selector.lenient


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
    from zoo.selector_training import selector_job

    dirs = {seed: Path(method_dir) / f"seed_{seed}" for seed in seeds}
    for d in dirs.values():
        d.mkdir(parents=True)
    if vectorize and not batchable(hp):
        print(
            f"--vectorize: {method} shares parameters or is lenient, which is not batched over seeds: one job per seed"
        )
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
