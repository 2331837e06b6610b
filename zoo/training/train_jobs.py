"""How `options-rl train selector` runs its jobs: several seeds as a sweep (its sweep.json first, so
that `--resume SWEEP` finishes it after any stop), `--resume` of a run or a sweep, the results one
line per seed, and the resume hint when a signal stopped them."""

from __future__ import annotations

import argparse
import copy
import signal
import sys
from pathlib import Path
from typing import Any

import yaml

from options_rl.common_io import atomic_write_text
from options_rl.zoo.domains.registry import DEFAULT_ENV_ID, EnvSpec
from options_rl.zoo.runs.arguments import check_device
from options_rl.zoo.runs.exits import EXIT_SIGINT, EXIT_SIGTERM, RunInterrupted
from options_rl.zoo.runs.folders import RunLock, command_line, next_run_dir
from options_rl.zoo.runs.hyperparams import apply_overrides, load_hyperparams
from options_rl.zoo.sweeps.backends import runner_from_args
from options_rl.zoo.sweeps.runner import expand_results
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


def resume_selector_command(args: argparse.Namespace) -> list[Path]:
    from options_rl.zoo.runs.loading import read_run_config
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams, changed_settings
    from options_rl.zoo.training.selector_training import SelectorRun

    run_dir = Path(args.resume)
    if (run_dir / "sweep.json").is_file():
        return resume_sweep_command(args, run_dir)
    config_path = run_dir / "config.yml"
    saved = read_run_config(run_dir)
    hp_dict = dict(saved["hyperparams"])
    env_id = saved.get("env_id", DEFAULT_ENV_ID)
    if args.env is not None and args.env != env_id:
        raise ValueError(f"--resume {run_dir}: the run is on {env_id!r}, not on --env {args.env!r}")
    if args.env_kwargs:
        raise ValueError(f"--resume {run_dir}: a run continues with its own env_kwargs; --env-kwargs is refused")
    if args.hyperparams is not None or args.set:
        wanted = (
            apply_overrides(load_hyperparams("selector", env_id, args.hyperparams), args.set)
            if args.hyperparams is not None
            else apply_overrides(copy.deepcopy(hp_dict), args.set)
        )
        wanted_hp = SelectorRunHyperparams.from_dict(wanted).to_dict()
        changed = changed_settings(SelectorRunHyperparams.from_dict(hp_dict).to_dict(), wanted_hp)
        if changed:
            raise ValueError(
                f"--resume {run_dir}: a run continues with its own settings; refusing the changes "
                f"{changed} (start a new run instead)"
            )
    overrides = list(saved.get("overrides", []))
    if args.n_episodes is not None and args.n_episodes != hp_dict["n_episodes"]:
        if args.n_episodes < hp_dict["n_episodes"]:
            raise ValueError(
                f"--n-episodes {args.n_episodes} is shorter than the run's {hp_dict['n_episodes']}: "
                "a resumed run can only be made longer"
            )
        overrides.append({"n_episodes": args.n_episodes, "command": command_line(sys.argv)})
        hp_dict["n_episodes"] = args.n_episodes
    if args.env_workers is not None:  # how the copies are stepped, not what they compute: any count resumes
        hp_dict["env_workers"] = args.env_workers
    hp = SelectorRunHyperparams.from_dict(hp_dict)
    run = SelectorRun(
        run_dir, Path(saved["skills"]), hp, saved["seed"], env_id, args.tensorboard_log, check_device(args.device)
    )
    if overrides != saved.get("overrides", []):
        with RunLock(run_dir):  # record the longer budget only if nobody else is training here
            atomic_write_text(
                config_path,
                yaml.safe_dump({**saved, "hyperparams": hp.to_dict(), "overrides": overrides}, sort_keys=False),
            )
    result = run.train(progress=not args.no_progress, resume=True)
    if result["interrupted"]:
        raise interrupted_message(result)
    print(f"seed {result['seed']}: {result['episodes']} episodes, greedy {result['final_greedy']:.3f}")
    return [run_dir]
