"""How `options-rl train selector` runs its jobs: several seeds as a sweep (its sweep.json first, so
that `--resume SWEEP` finishes it after any stop), the results one line per seed, and the
resume hint when a signal stopped them."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from options_rl.zoo.domains.registry import EnvSpec
from options_rl.zoo.runs.exits import EXIT_SIGINT, EXIT_SIGTERM, RunInterrupted
from options_rl.zoo.runs.folders import next_run_dir
from options_rl.zoo.sweeps.backends import runner_from_args
from options_rl.zoo.sweeps.jobs import expand_results
from options_rl.zoo.sweeps.sweep_files import read_sweep, write_sweep


def interrupted_message(result: dict[str, Any]) -> RunInterrupted:
    signum = result["interrupted"]
    name = signal.Signals(signum).name
    return RunInterrupted(
        f"{name}: seed {result['seed']} stopped at {result['episodes']} episodes, checkpoint saved; "
        f"continue with: options-rl train selector --resume {result['run_dir']}",
        EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM,
    )


def run_sweep_jobs(args: argparse.Namespace, runner: Any, jobs: list, spec: EnvSpec) -> list[dict[str, Any]]:
    """Several seeds' jobs as a sweep: its sweep.json first (in logs/sweeps/selector_<env>_<n>/),
    so that `--resume` on that folder finishes the sweep after any stop, the parent's death
    included, starting the seeds that never began and continuing the others."""
    folder = next_run_dir(args.log_folder, "sweeps", f"selector_{spec.file_name()}")
    write_sweep(folder, jobs, {"command": "options-rl train selector"})
    return run_jobs(runner, jobs, not args.no_progress, folder)


def run_jobs(runner: Any, jobs: list, progress: bool, sweep: Path | None = None) -> list[dict[str, Any]]:
    """The jobs on the command's runner; one result per seed (vectorised jobs expanded). With a
    `sweep` folder, finished jobs' results are kept there and an interruption names the sweep."""
    assert runner is not None
    runner.progress = progress
    report = runner.run(jobs, results_dir=None if sweep is None else sweep / "results")
    if report.retried:
        print(f"retried after a worker died: {report.retried}")
    results = expand_results(report.results)
    if sweep is not None and report.interrupted:
        signum = next(r["interrupted"] for r in results if r.get("interrupted"))
        for r in results:
            if r.get("interrupted") and r.get("started", True):
                print(interrupted_message(r), file=sys.stderr)
        raise RunInterrupted(
            f"interrupted: the sweep continues with: options-rl train selector --resume {sweep}",
            EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM,
        )
    return results


def resume_sweep_command(args: argparse.Namespace, folder: Path) -> list[Path]:
    """--resume SWEEP: the sweep's jobs that have no result yet, each continuing from its
    checkpoint where it has one and starting afresh where it never began."""
    jobs, _ = read_sweep(folder)
    jobs = [job.with_kwargs(resume=True) for job in jobs]
    results = run_jobs(runner_from_args(args, "selector seeds"), jobs, not args.no_progress, folder)
    report_results(results)
    return [Path(d) for job in jobs for d in job.kwargs.get("run_dirs", [job.kwargs.get("run_dir")])]


def report_results(results: list[dict[str, Any]]) -> None:
    """One line per finished seed; an interruption ends the command with the resume hint."""
    for r in results:
        if r.get("started", True) and not r["interrupted"]:
            print(
                f"seed {r['seed']}: {r['episodes']} episodes in {r['seconds']:.1f} s, greedy reward "
                f"{r['final_greedy']:.3f} -> {r['run_dir']}"
            )
            if not r.get("finished", True):  # a --stop-at run
                print(
                    f"seed {r['seed']}: stopped as asked; finish it with: options-rl train selector --resume {r['run_dir']}"
                )
    stopped = [r for r in results if r["interrupted"]]
    if stopped:
        started = [r for r in stopped if r.get("started", True)]
        for r in started[:-1]:
            print(interrupted_message(r), file=sys.stderr)
        if started:
            raise interrupted_message(started[-1])
        raise RunInterrupted("interrupted before the runs started", EXIT_SIGINT)
