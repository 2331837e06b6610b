"""The zoo's one job runner: every multi-run command (train --seeds, ablation, experiment,
optimize, the particle study) hands it jobs (jobs.py), each one run writing its own folder, and
gets the results back as they finish.

Backends: "local" (spawned processes on this machine) and "ray" (tasks on a Ray cluster,
`ray_address="auto"` or "HOST:PORT"; none starts a local Ray instance). A job whose worker
dies (a killed process, a lost node) is run again, from its checkpoint where the job is
resumable, up to `max_retries` times; the runner reports which jobs were retried. SIGINT or
SIGTERM stops the sweep: running jobs are told to write a checkpoint and return, no new job
starts, and the jobs not run come back marked `started: False`.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import resource_tracker
from pathlib import Path
from typing import Any

from options_rl.zoo.runs.progress import progress_bar
from options_rl.zoo.runs.stop_signals import stop_signals_blocked
from options_rl.zoo.sweeps.jobs import (
    BACKENDS,
    Job,
    JobFailed,
    die_with_parent,
    pool_worker,
    run_job,
    trust_runtime_env,
)
from options_rl.zoo.sweeps.result_files import load_result, save_result


# ---------------------------------------------------------------------- the runner
@dataclass
class SweepReport:
    """What a sweep did: results in the jobs' order, and how often each job was retried."""

    results: list[dict[str, Any]]
    retried: dict[str, int]
    seconds: float

    @property
    def interrupted(self) -> bool:
        return any(r.get("interrupted") for r in self.results)


def expand_results(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One result per seed: a vectorised job's "seed_results" in place of its own result (an
    unstarted job's placeholder stays as it is)."""
    return [r for result in results for r in result.get("seed_results", [result])]


class JobRunner:
    """Runs jobs on a backend, `workers` at a time (local) or as the cluster allows (Ray)."""

    def __init__(
        self,
        backend: str = "local",
        workers: int = 2,
        *,
        max_retries: int = 2,
        ray_address: str | None = None,
        progress: bool = True,
        desc: str = "runs",
        resources: dict[str, float] | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r}: must be one of {BACKENDS}")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers={workers!r}: must be an integer >= 1")
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries={max_retries!r}: must be an integer >= 0")
        self.backend, self.workers, self.max_retries = backend, workers, max_retries
        self.ray_address, self.progress, self.desc = ray_address, progress, desc
        self.resources = resources  # Ray resources of every job (None: each job's own)
        self._stop: list[int] = []
        self._executor: ProcessPoolExecutor | None = None
        self.reuse_pool = False  # keep the local processes between run() calls (a search runs many)

    # ------------------------------------------------------------------ public
    def run(self, jobs: list[Job], results_dir: Path | None = None) -> SweepReport:
        """Run the jobs; with `results_dir`, each finished job's result is saved there (as
        <index>.json) and jobs whose result is already there are not run again."""
        start = time.perf_counter()
        results: list[dict[str, Any] | None] = [None] * len(jobs)
        todo = []
        for k in range(len(jobs)):
            path = None if results_dir is None else Path(results_dir) / f"{k}.json"
            if path is not None and path.is_file():
                results[k] = load_result(path)
            else:
                todo.append(k)
        retried: dict[str, int] = {}
        if todo:
            with progress_bar(
                total=len(jobs), initial=len(jobs) - len(todo), desc=self.desc, unit="run", disable=not self.progress
            ) as bar:

                def finished(k: int, result: dict[str, Any]) -> None:
                    results[k] = result
                    if results_dir is not None and not result.get("interrupted") and result.get("finished", True):
                        save_result(Path(results_dir) / f"{k}.json", result)
                    bar.update(1)
                    bar.set_postfix(last=jobs[k].label)

                with self._signals():
                    try:
                        if self.backend == "ray":
                            self._run_ray(jobs, todo, finished, retried)
                        elif self.workers == 1 or len(todo) == 1:
                            for k in todo:
                                if self._stop:
                                    break
                                finished(k, run_job(jobs[k]))
                                if results[k].get("interrupted"):  # type: ignore[union-attr]
                                    break
                        else:
                            self._run_local(jobs, todo, finished, retried)
                    finally:
                        if not self.reuse_pool:
                            self.close()
        if self._stop:  # a job that never began saw the runner's SIGINT relay: the sweep's own stop is its
            results = [
                {**r, "interrupted": self._stop[0]}
                if r is not None and r.get("interrupted") and not r.get("started", True)
                else r
                for r in results
            ]
        stopped = next(
            (r["interrupted"] for r in results if r is not None and r.get("interrupted")),
            self._stop[0] if self._stop else None,
        )
        out = [
            r if r is not None else {"job": jobs[k].label, "interrupted": stopped, "started": False}
            for k, r in enumerate(results)
        ]
        return SweepReport(out, retried, time.perf_counter() - start)

    def connect(self) -> None:
        """For Ray: join the cluster at `ray_address` (or start a local instance) now, so that a
        wrong address is refused before any run folder exists."""
        if self.backend != "ray":
            return
        try:
            import ray
        except ImportError:
            raise ValueError("--backend ray needs Ray: pip install -e '.[ray]'") from None
        if ray.is_initialized():
            return
        try:
            if self.ray_address is not None:
                ray.init(
                    address=self.ray_address,
                    include_dashboard=False,
                    log_to_driver=False,
                    runtime_env=trust_runtime_env(),
                )
            else:
                ray.init(
                    num_cpus=self.workers, include_dashboard=False, log_to_driver=False, runtime_env=trust_runtime_env()
                )
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ValueError(f"--ray-address {self.ray_address!r}: cannot join the Ray cluster ({err})") from None

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    # ------------------------------------------------------------------ local processes
    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            # The spawn context starts multiprocessing's resource tracker with the first worker,
            # and CPython's ensure_running then unblocks SIGINT and SIGTERM in the calling thread:
            # inside the block around submit, that first worker booted with the stops unblocked
            # (a stop in its first second was a KeyboardInterrupt mid-import). Started here,
            # outside the block, the tracker leaves that block in place.
            resource_tracker.ensure_running()
            self._executor = ProcessPoolExecutor(
                self.workers, mp_context=mp.get_context("spawn"), initializer=die_with_parent, initargs=(os.getpid(),)
            )
        return self._executor

    def _run_local(self, jobs: list[Job], todo: list[int], finished: Callable, retried: dict[str, int]) -> None:
        queue = [(k, jobs[k]) for k in todo]
        running: dict[Future, tuple[int, Job]] = {}
        while queue or running:
            while queue and len(running) < self.workers and not self._stop:
                k, job = queue.pop(0)
                pool = self._pool()  # (outside the block: see _pool)
                with stop_signals_blocked():  # a worker started here boots with the stops blocked
                    running[pool.submit(pool_worker, job)] = (k, job)
            if not running:
                break
            done, _ = wait(list(running), timeout=0.2, return_when=FIRST_COMPLETED)
            broken = []
            for future in done:
                k, job = running.pop(future)
                try:
                    finished(k, future.result())
                except BrokenProcessPool:
                    broken.append((k, job))
            if broken:
                # A worker died: the pool is gone, and with it every job it was running. During a
                # stop that is no crash to retry: the jobs end as stopped (their checkpoints resume).
                broken += list(running.values())
                running.clear()
                self._executor = None
                for k, job in broken:
                    if self._stop:
                        finished(k, {"job": job.label, "interrupted": self._stop[0], "started": False})
                    else:
                        queue.insert(0, (k, self._retry(job, retried)))

    def _retry(self, job: Job, retried: dict[str, int]) -> Job:
        retried[job.label] = retried.get(job.label, 0) + 1
        if retried[job.label] > self.max_retries:
            raise JobFailed(
                f"job {job.label!r}: its worker died {retried[job.label]} times (max_retries={self.max_retries})"
            )
        return job.with_kwargs(resume=True) if job.resumable else job

    def _interrupt_workers(self) -> None:
        """SIGINT to every local worker: a job that checkpoints stops after one; others ignore it."""
        executor = self._executor
        processes = getattr(executor, "_processes", None) or {}
        for process in list(processes.values()):
            if process.pid is not None and process.is_alive():
                os.kill(process.pid, signal.SIGINT)

    # ------------------------------------------------------------------ Ray
    def _run_ray(self, jobs: list[Job], todo: list[int], finished: Callable, retried: dict[str, int]) -> None:
        import ray

        self.connect()
        remote = ray.remote(max_retries=0)(_ray_task)
        queue = [(k, jobs[k]) for k in todo]
        running: dict[Any, tuple[int, Job]] = {}
        while queue or running:
            while queue and not self._stop and len(running) < max(self.workers, 1) * 4:
                k, job = queue.pop(0)
                running[remote.options(**(self.resources or job.resources)).remote(job)] = (k, job)
            if not running:
                break
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
            if self._stop:
                for ref in running:
                    ray.cancel(ref, force=False)  # a KeyboardInterrupt in the task: it checkpoints and returns
            for ref in ready:
                k, job = running.pop(ref)
                try:
                    finished(k, ray.get(ref))
                except (
                    ray.exceptions.WorkerCrashedError,
                    ray.exceptions.NodeDiedError,
                    ray.exceptions.ActorDiedError,
                ) as err:
                    del err
                    queue.insert(0, (k, self._retry(job, retried)))
                except ray.exceptions.TaskCancelledError:
                    finished(
                        k,
                        {
                            "job": job.label,
                            "interrupted": self._stop[0] if self._stop else signal.SIGINT,
                            "started": True,
                        },
                    )
                except ray.exceptions.RayTaskError as err:
                    raise JobFailed(f"job {job.label!r} failed: {err.cause!r}") from err.cause

    # ------------------------------------------------------------------ signals
    def _signals(self):
        runner = self

        class _Handlers:
            def __enter__(self_inner):
                runner._stop.clear()
                self_inner.previous = {}
                if threading.current_thread() is threading.main_thread():
                    for s in (signal.SIGINT, signal.SIGTERM):
                        self_inner.previous[s] = signal.signal(s, runner._on_signal)

            def __exit__(self_inner, *exc):
                for s, handler in self_inner.previous.items():
                    signal.signal(s, handler)

        return _Handlers()

    def _on_signal(self, signum: int, frame: Any) -> None:
        if not self._stop:
            self._stop.append(signum)
            if self.backend == "local":
                self._interrupt_workers()


def _ray_task(job: Job) -> dict[str, Any]:
    return run_job(job)
