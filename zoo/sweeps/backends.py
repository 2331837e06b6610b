"""How the sweep commands take their job runner from the command line (`--workers`,
`--backend local|ray`, `--ray-address`, `--max-retries`, per-job Ray resources), and the
body they share: build the sweep or read it back with `--resume`, run it, report retries."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from options_rl.zoo.sweeps.jobs import BACKENDS, Job
from options_rl.zoo.sweeps.runner import JobRunner, SweepReport
from options_rl.zoo.sweeps.sweep_files import read_sweep


def add_runner_arguments(parser: Any) -> None:
    """--workers, --backend local|ray, --ray-address, --max-retries: how a command runs its jobs."""
    from options_rl.zoo.runs.seeds import positive_int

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
    from options_rl.zoo.runs.exits import EXIT_SIGINT, RunInterrupted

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
