"""The zoo's one job runner: every multi-run command (train --seeds, ablation, experiment)
hands it a list of jobs, each one run writing its own folder, and gets the results back."""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from zoo.progress import progress_bar


@dataclass(frozen=True)
class Job:
    """One run: `target` names a function as "module:function", called with `kwargs`
    (plain data, so the job can cross a process boundary); `label` names it in progress."""

    target: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    label: str = ""


def resolve(target: str) -> Callable[..., Any]:
    module, _, name = target.partition(":")
    if not module or not name:
        raise ValueError(f"job target {target!r}: expected 'module:function'")
    return getattr(importlib.import_module(module), name)


def run_job(job: Job) -> dict[str, Any]:
    return resolve(job.target)(**job.kwargs)


def _worker(job: Job) -> dict[str, Any]:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C means
    return run_job(job)


def run_jobs(jobs: list[Job], workers: int = 2, desc: str = "runs", progress: bool = True) -> list[dict[str, Any]]:
    """Run the jobs, `workers` at a time in spawned processes (in this process for one worker or
    one job), and return their results in the jobs' order; a bar counts finished jobs.

    SIGINT or SIGTERM stops the sweep: the signal is passed to the running jobs, which write a
    checkpoint and return (interrupted), and no further job starts; the jobs not run are
    returned as {"job": label, "interrupted": signum, "started": False}.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r}: must be an integer >= 1")
    if not jobs:
        return []
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    with progress_bar(total=len(jobs), desc=desc, unit="run", disable=not progress) as bar:
        if workers == 1 or len(jobs) == 1:
            for k, job in enumerate(jobs):
                results[k] = run_job(job)
                bar.update(1)
                if results[k].get("interrupted"):
                    break
        else:
            _run_in_pool(jobs, min(workers, len(jobs)), results, bar)
    stopped = next((r["interrupted"] for r in results if r is not None and r.get("interrupted")), None)
    return [
        r if r is not None else {"job": jobs[k].label, "interrupted": stopped, "started": False}
        for k, r in enumerate(results)
    ]


def _run_in_pool(jobs: list[Job], workers: int, results: list[dict[str, Any] | None], bar: Any) -> None:
    stop: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        if not stop:
            stop.append(signum)
            for process in pool._pool:  # pass the stop on: each running job checkpoints, then returns
                if process.pid is not None and process.is_alive():
                    os.kill(process.pid, signal.SIGINT)  # SIGINT: jobs that cannot checkpoint ignore it

    pool = mp.get_context("spawn").Pool(workers)
    previous = (
        {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    try:
        queue = list(enumerate(jobs))
        running: dict[int, Any] = {}
        while queue or running:
            while queue and len(running) < workers and not stop:
                k, job = queue.pop(0)
                running[k] = pool.apply_async(_worker, (job,))
            if not running:
                break
            done = [k for k, r in running.items() if r.ready()]
            for k in done:
                results[k] = running.pop(k).get()
                bar.update(1)
                bar.set_postfix(last=jobs[k].label)
            if not done:
                time.sleep(0.05)
        pool.close()
        pool.join()
    finally:
        pool.terminate()
        for s, handler in previous.items():
            signal.signal(s, handler)
