"""The thesis experiment (Figure 3), reproduced: skills, selectors and CCEA baselines over seeds.

    options-rl experiment thesis -f logs [--seeds 0-14 | --n-seeds 15] [--episodes 15000] [--skills LIB] [--methods ...]
    options-rl experiment quick -f logs        # the README's main job: a few minutes

writes logs/experiments/<name>_<n>/: results.csv (method, seed, episode, training reward),
summary.md and report/ (test-set tables with rliable IQM and CIs, figures, CSV, marl-eval JSON),
fig3_reward_curves.png, the skills (or a link to the reused library), one folder per run,
and, from the selector run with the best final reward, a rerun recording, a path plot and
decision boundaries.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from options_rl.common_io import atomic_write_text
from options_rl.envs.multi_rover import ENV_ID, RoverConfig
from options_rl.zoo.console import command_summary
from options_rl.zoo.plot import plot_reward_curves, read_results
from options_rl.zoo.runs.arguments import add_run_arguments, add_vectorize_argument, check_device
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.folders import next_run_dir, write_run_metadata
from options_rl.zoo.runs.hyperparams import load_hyperparams
from options_rl.zoo.runs.seeds import add_seed_arguments, positive_int, resolve_seeds
from options_rl.zoo.runs.trust import add_trust_argument
from options_rl.zoo.sweeps.backends import add_runner_arguments, run_sweep
from options_rl.zoo.sweeps.jobs import Job
from options_rl.zoo.sweeps.runner import expand_results
from options_rl.zoo.sweeps.sweep_files import write_sweep

if TYPE_CHECKING:
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

PRESETS: dict[str, dict[str, Any]] = {
    # The thesis' Figure 3: its selector against CCEA (and difference-reward CCEA), 15 seeds x 15k episodes.
    "thesis": {"seeds": 15, "episodes": 15000, "skill_generations": None, "methods": "selector,ccea,ccea_d"},
    # The README's main job: a few minutes, with the coordinated selector beside the thesis' one.
    "quick": {
        "seeds": 3,
        "episodes": 5000,
        "skill_generations": 400,
        "methods": "selector,selector_coordinated,ccea,ccea_d",
    },
}
# method -> the hyperparameter yml of a selector method (CCEA methods have none); any variant
# of zoo/hyperparams/ablation.yml is a method too (its overrides on selector.yml)
METHODS: dict[str, str | None] = {
    "selector": "selector",
    "selector_coordinated": "selector_coordinated",
    "ccea": None,
    "ccea_d": None,
}


def method_hyperparams(method: str, variants: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameter mapping of a selector method: its yml, or an ablation variant's overrides."""
    from options_rl.zoo.ablation import merge

    name = METHODS.get(method)
    if name is not None:
        return load_hyperparams(name, ENV_ID)
    return merge(load_hyperparams("selector", ENV_ID), variants[method] or {})


def method_run_hyperparams(
    method: str, variants: dict[str, Any], task_env_kwargs: dict[str, Any], n_episodes: int
) -> SelectorRunHyperparams:
    """A selector method's run settings on a task: the task's env kwargs over the method's own
    (a task is a layout; a method may add what its agents observe, such as `time_feature`), as
    `train selector --task` and `train skills --task` merge them."""
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

    hp_dict = method_hyperparams(method, variants)
    hp_dict["n_episodes"] = n_episodes
    hp_dict["env_kwargs"] = {**(hp_dict.get("env_kwargs") or {}), **task_env_kwargs}
    return SelectorRunHyperparams.from_dict(hp_dict)


def write_results_csv(path: Path, results: list[dict[str, Any]]) -> None:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["method", "seed", "episode", "reward"])
    for r in results:
        for episode, reward in enumerate(r["rewards"], start=1):
            writer.writerow([r["method"], r["seed"], episode, f"{reward:.4f}"])
    atomic_write_text(path, out.getvalue())


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="options-rl experiment", description=command_summary(__doc__))
    parser.add_argument("name", choices=sorted(PRESETS), help="thesis: the full protocol; quick: a short default")
    parser.add_argument("-f", "--log-folder", default="logs")
    add_seed_arguments(parser, default="0..the preset's count - 1")
    parser.add_argument(
        "--episodes", type=positive_int, default=None, help="episode budget per run (default: the preset's)"
    )
    parser.add_argument("--skills", type=Path, default=None, help="reuse this OptionLibrary instead of training skills")
    parser.add_argument(
        "--methods",
        default=None,
        help="comma-separated from selector, selector_coordinated, ccea, ccea_d (default: the preset's)",
    )
    parser.add_argument("--task", default="default", help="a rover task of zoo/hyperparams/tasks.yml")
    add_runner_arguments(parser)
    add_run_arguments(parser)
    add_vectorize_argument(parser)
    parser.add_argument(
        "--ccea-init-sigma",
        type=float,
        default=None,
        help="CCEA's initial weight scale (default: EvolutionConfig's, as for the skills)",
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="EXPERIMENT_FOLDER",
        help="continue this experiment: finished runs are kept, partial ones resume",
    )
    add_trust_argument(parser)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    resume_command = f"options-rl experiment {args.name}"
    run_dir, report, meta = run_sweep(args, build_experiment, "experiment runs", resume_command)
    finish_experiment(run_dir, expand_results(report.results), meta, start)
    return run_dir


def build_experiment(args: argparse.Namespace) -> tuple[Path, list[Job], dict[str, Any]]:
    """Validate everything, claim the folder, train the skills if none are given, and list the jobs."""
    from options_rl.zoo.domains.registry import EnvSpec
    from options_rl.zoo.task_suite import get_task
    from options_rl.zoo.training.selector_jobs import selector_jobs

    preset = PRESETS[args.name]
    seeds = resolve_seeds(args, list(range(preset["seeds"])))
    episodes = args.episodes or preset["episodes"]
    methods = (args.methods or preset["methods"]).split(",")
    variants = load_hyperparams("ablation", ENV_ID)
    unknown = [m for m in methods if m not in METHODS and m not in variants]
    if unknown:
        raise ValueError(f"--methods: unknown {unknown} (known: {list(METHODS)} and the variants {list(variants)})")
    task = get_task(args.task)
    device = check_device(args.device)
    selector_hp = {}
    for method in methods:
        if METHODS.get(method, "variant") is not None:
            selector_hp[method] = method_run_hyperparams(method, variants, task.env_kwargs, episodes)
    if args.skills is not None:  # refuse a bad library before any folder exists
        for hp in selector_hp.values():
            EnvSpec(ENV_ID, hp.env_kwargs).load_library(args.skills)
    run_dir = next_run_dir(
        args.log_folder, "experiments", args.name if task.name == "default" else f"{args.name}_{task.name}"
    )
    write_run_metadata(
        run_dir,
        {
            "env_id": ENV_ID,
            "preset": args.name,
            "task": task.name,
            "seeds": seeds,
            "episodes": episodes,
            "methods": methods,
            "skills": str(args.skills) if args.skills else "trained here",
        },
    )
    library = args.skills if args.skills is not None else train_experiment_skills(run_dir, preset, task, args.workers)
    skills = str(Path(library).resolve())
    jobs: list[Job] = []
    for method in methods:
        if method in selector_hp:
            jobs += selector_jobs(
                run_dir / method,
                skills,
                selector_hp[method],
                seeds,
                method,
                args.vectorize,
                args.workers,
                env_id=ENV_ID,
                task=task.name,
                tensorboard_log=args.tensorboard_log,
                device=device,
            )
            continue
        jobs += ccea_jobs(run_dir / method, method, seeds, episodes, args, task)
    meta = {"preset": args.name, "methods": methods, "episodes": episodes, "task": task.name}
    write_sweep(run_dir, jobs, meta)
    return run_dir, jobs, meta


def train_experiment_skills(run_dir: Path, preset: dict[str, Any], task: Any, workers: int) -> Path:
    """Algorithm 1's skills for the task (the preset's generations), saved with their fitness
    curves under run_dir/skills; returns the library's path."""
    from options_rl.zoo.plot import plot_fitness, write_fitness_csv
    from options_rl.zoo.training.skill_training import SkillHyperparams, train_skills

    hp_dict = load_hyperparams("skills", ENV_ID)
    if preset["skill_generations"] is not None:  # a fixed count, as `train skills --generations`
        SkillHyperparams.fix_generations(hp_dict, preset["skill_generations"])
    hp_dict["env_kwargs"] = {**(hp_dict.get("env_kwargs") or {}), **task.env_kwargs}
    skill_hp = SkillHyperparams.from_dict(hp_dict)
    lib, skill_results = train_skills(RoverConfig.from_dict(skill_hp.env_kwargs), skill_hp, seed=0, workers=workers)
    (run_dir / "skills").mkdir()
    library = lib.save(run_dir / "skills" / "skills.npz")
    write_fitness_csv(run_dir / "skills" / "fitness.csv", skill_results)
    plot_fitness(run_dir / "skills" / "fitness.png", skill_results)
    return Path(library)


def ccea_jobs(
    method_dir: Path, method: str, seeds: list[int], episodes: int, args: argparse.Namespace, task: Any
) -> list[Job]:
    """One CCEA job per seed, each in method_dir/seed_<s> with its config.yml. (CCEA is not
    batched over seeds: measured with `options-rl bench ccea`, a batch of seeds is no faster per seed.)"""
    jobs = []
    for seed in seeds:
        seed_dir = method_dir / f"seed_{seed}"
        seed_dir.mkdir(parents=True)
        write_run_metadata(
            seed_dir,
            {
                "env_id": ENV_ID,
                "seed": seed,
                "method": method,
                "task": task.name,
                "env_kwargs": task.env_kwargs,
                "n_episodes": episodes,
                "init_sigma": args.ccea_init_sigma,
            },
        )
        kwargs = {"credit": method, "seed": seed, "n_episodes": episodes, "init_sigma": args.ccea_init_sigma}
        kwargs.update(env_kwargs=task.env_kwargs, run_dir=str(seed_dir))
        jobs.append(Job("options_rl.zoo.training.ccea_training:ccea_job", kwargs, label=f"{method} seed {seed}"))
    return jobs


def finish_experiment(run_dir: Path, results: list[dict[str, Any]], meta: dict[str, Any], start: float) -> None:
    """results.csv, the report (tables and figures on the test starts), Figure 3 and the
    showcase of the best selector run (best on its validation starts)."""
    from options_rl.zoo.report import build_report
    from options_rl.zoo.runs.records import collect

    episodes = meta["episodes"]
    write_results_csv(run_dir / "results.csv", results)
    budgets = [5000, episodes] if episodes > 5000 else [episodes]
    table, _ = build_report(collect([run_dir]), run_dir / "report", budgets)
    atomic_write_text(run_dir / "summary.md", table)
    figure = plot_reward_curves(
        read_results(run_dir / "results.csv"),
        run_dir / "fig3_reward_curves.png",
        window=max(10, min(200, episodes // 20)),
    )
    artefacts = []
    selectors = [r for r in results if r["method"].startswith("selector")]
    if selectors:
        from options_rl.zoo.reporting.showcase import showcase

        best = max(selectors, key=lambda r: r["final_greedy"])  # the team worth watching
        artefacts = showcase(Path(best["run_dir"]), run_dir)
    print(table)
    print(f"experiment done in {time.perf_counter() - start:.0f} s")
    print(f"  figure:  {figure}")
    print(f"  tables:  {run_dir / 'summary.md'} (figures and CSV in {run_dir / 'report'})")
    print(f"  results: {run_dir / 'results.csv'}")
    for path in artefacts:
        print(f"  {path.suffix[1:]:<7s}  {path}")


if __name__ == "__main__":
    run_cli("options-rl experiment", main, sys.argv[1:])
