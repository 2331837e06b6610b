"""The zoo's one job runner: every multi-run command (train --seeds, ablation, experiment,
optimize, the particle study) hands it jobs, each one run writing its own folder, and gets
the results back as they finish.

Backends: "local" (spawned processes on this machine) and "ray" (tasks on a Ray cluster,
`ray_address="auto"` or "HOST:PORT"; none starts a local Ray instance). A job whose worker
dies (a killed process, a lost node) is run again, from its checkpoint where the job is
resumable, up to `max_retries` times; the runner reports which jobs were retried. SIGINT or
SIGTERM stops the sweep: running jobs are told to write a checkpoint and return, no new job
starts, and the jobs not run come back marked `started: False`.
"""

from __future__ import annotations

import importlib
import json
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from options_rl.common_io import atomic_write_text
from zoo.progress import progress_bar

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Job:
    """One run: `target` names a function as "module:function", called with `kwargs` (plain
    data, so the job can cross a process or machine boundary); `label` names it in progress
    and reports; `resources` are Ray's per-task resources (num_cpus, num_gpus); a
    `resumable` job's target accepts `resume=True` and continues from its checkpoint."""

    target: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    resources: dict[str, float] = field(default_factory=lambda: {"num_cpus": 1})
    resumable: bool = False

    def with_resume(self) -> Job:
        return Job(self.target, {**self.kwargs, "resume": True}, self.label, self.resources, self.resumable)


class JobFailed(RuntimeError):
    """A job failed: its own error (not retried), or its worker died more than max_retries times."""


def resolve(target: str) -> Callable[..., Any]:
    module, _, name = target.partition(":")
    if not module or not name:
        raise ValueError(f"job target {target!r}: expected 'module:function'")
    return getattr(importlib.import_module(module), name)


def run_job(job: Job) -> dict[str, Any]:
    return resolve(job.target)(**job.kwargs)


def _worker(job: Job) -> dict[str, Any]:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the runner passes stops on; a job that checkpoints listens
    return run_job(job)


# ---------------------------------------------------------------------- results on disk
def _to_json(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__array__", "dtype"}:
            return np.asarray(value["__array__"], dtype=value["dtype"])
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


def save_result(path: Path, result: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(_to_json(result)))


def load_result(path: Path) -> dict[str, Any]:
    result = _from_json(json.loads(Path(path).read_text()))
    if "evaluations" in result:  # JSON keys are strings; evaluation budgets are episode counts
        result["evaluations"] = {int(k): v for k, v in result["evaluations"].items()}
    return result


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
                ray.init(address=self.ray_address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ValueError(f"--ray-address {self.ray_address!r}: cannot join the Ray cluster ({err})") from None

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    # ------------------------------------------------------------------ local processes
    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            self._executor = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))
        return self._executor

    def _run_local(self, jobs: list[Job], todo: list[int], finished: Callable, retried: dict[str, int]) -> None:
        queue = [(k, jobs[k]) for k in todo]
        running: dict[Future, tuple[int, Job]] = {}
        while queue or running:
            while queue and len(running) < self.workers and not self._stop:
                k, job = queue.pop(0)
                running[self._pool().submit(_worker, job)] = (k, job)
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
                # A worker died: the pool is gone, and with it every job it was running.
                broken += list(running.values())
                running.clear()
                self._executor = None
                for k, job in broken:
                    queue.insert(0, (k, self._retry(job, retried)))

    def _retry(self, job: Job, retried: dict[str, int]) -> Job:
        retried[job.label] = retried.get(job.label, 0) + 1
        if retried[job.label] > self.max_retries:
            raise JobFailed(
                f"job {job.label!r}: its worker died {retried[job.label]} times (max_retries={self.max_retries})"
            )
        return job.with_resume() if job.resumable else job

    def _kill_signal_to_workers(self, signum: int) -> None:
        executor = self._executor
        processes = getattr(executor, "_processes", None) or {}
        for process in list(processes.values()):
            if process.pid is not None and process.is_alive():
                os.kill(process.pid, signal.SIGINT)  # jobs that cannot checkpoint ignore it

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
                self._kill_signal_to_workers(signum)


def _ray_task(job: Job) -> dict[str, Any]:
    return run_job(job)


def run_jobs(
    jobs: list[Job],
    workers: int = 2,
    desc: str = "runs",
    progress: bool = True,
    *,
    backend: str = "local",
    ray_address: str | None = None,
    max_retries: int = 2,
    results_dir: Path | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs with a JobRunner and return their results in the jobs' order."""
    runner = JobRunner(backend, workers, max_retries=max_retries, ray_address=ray_address, progress=progress, desc=desc)
    try:
        report = runner.run(jobs, results_dir)
    finally:
        runner.close()
    if report.retried:
        print(f"{desc}: retried after a worker died: {report.retried}")
    return report.results


def write_sweep(folder: Path, jobs: list[Job], meta: dict[str, Any]) -> None:
    """The sweep's jobs, so that `--resume FOLDER` can run what is missing."""
    atomic_write_text(
        Path(folder) / "sweep.json", json.dumps({"meta": _to_json(meta), "jobs": [asdict(j) for j in jobs]}, indent=1)
    )


def read_sweep(folder: Path) -> tuple[list[Job], dict[str, Any]]:
    path = Path(folder) / "sweep.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {folder}: not a sweep folder (no sweep.json)")
    data = json.loads(path.read_text())
    return [Job(**j) for j in data["jobs"]], _from_json(data["meta"])


def add_runner_arguments(parser: Any) -> None:
    """--workers, --backend local|ray, --ray-address, --max-retries: how a command runs its jobs."""
    from zoo.seeds import positive_int

    parser.add_argument("--workers", type=positive_int, default=2, help="jobs at a time (local backend; Ray CPUs)")
    parser.add_argument(
        "--backend", choices=BACKENDS, default="local", help="local processes, or Ray (pip install -e '.[ray]')"
    )
    parser.add_argument(
        "--ray-address", default=None, help="a Ray cluster: 'auto' or HOST:PORT (default: start a local Ray instance)"
    )
    parser.add_argument(
        "--max-retries", type=int, default=2, help="runs of a job whose worker died, from its checkpoint"
    )
    parser.add_argument("--job-cpus", type=float, default=1.0, help="CPUs each job asks of Ray")
    parser.add_argument("--job-gpus", type=float, default=0.0, help="GPUs each job asks of Ray (e.g. 0.25)")


def runner_from_args(args: Any, desc: str) -> JobRunner:
    """The runner the command line asks for, already joined to its Ray cluster where it uses one."""
    resources = {"num_cpus": args.job_cpus, **({"num_gpus": args.job_gpus} if args.job_gpus else {})}
    runner = JobRunner(
        args.backend,
        args.workers,
        max_retries=args.max_retries,
        ray_address=args.ray_address,
        desc=desc,
        resources=resources,
    )
    runner.connect()
    return runner


def run_sweep(
    args: Any, build: Callable[[Any], tuple[Path, list[Job], dict[str, Any]]], desc: str, resume_command: str
) -> tuple[Path, SweepReport, dict[str, Any]]:
    """A sweep command's body: build the sweep (or read it back with `--resume FOLDER`), run
    its jobs, print the retried ones, and stop with exit 130 and the resume command when
    interrupted."""
    from zoo.cli import EXIT_SIGINT, RunInterrupted

    runner = runner_from_args(args, desc)  # a wrong Ray address fails before any folder exists
    if args.resume is not None:
        folder = Path(args.resume)
        jobs, meta = read_sweep(folder)
    else:
        folder, jobs, meta = build(args)
    report = runner.run(jobs, results_dir=folder / "results")
    if report.retried:
        print(f"retried after a worker died: {report.retried}")
    if report.interrupted:
        stopped = sum(1 for r in report.results if r.get("interrupted"))
        raise RunInterrupted(
            f"interrupted: {stopped} of {len(jobs)} runs did not finish; continue with: "
            f"{resume_command} --resume {folder}",
            EXIT_SIGINT,
        )
    return folder, report, meta
