"""Training entry point, in rl-baselines3-zoo's manner.

    python -m zoo.train skills -f logs --seed 0 [--hyperparams FILE] [--generations N]
        -> logs/skills/MultiRover-v0_<n>/: skills.npz (the OptionLibrary), fitness.csv,
           fitness.png, config.yml, command.txt
    python -m zoo.train selector --skills LIB -f logs --seed 0 | --seeds 0-14 [--n-episodes N]
                                 [--hyperparams FILE] [--set selector.hysteretic_weight=0.2 ...]
    python -m zoo.train selector --resume logs/selector/MultiRover-v0_<n>
        -> one logs/selector/MultiRover-v0_<n>/ per seed: progress.csv, evaluations.npz,
           model.zip, checkpoint.zip + checkpoint_buffers.npz, config.yml, command.txt
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from envs.multi_rover import ENV_ID, RoverConfig
from zoo.hyperparams_io import load_hyperparams
from zoo.run_dirs import next_run_dir, write_run_metadata


def write_fitness_csv(path: Path, results: list[dict]) -> None:
    rows = [{"kind": r["kind"], **row} for r in results for row in r["history"]]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot_fitness(path: Path, results: list[dict]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.5), dpi=100)
    FigureCanvasAgg(fig)
    ax_fit, ax_val = fig.subplots(1, 2)
    for r in results:
        gens = [row["generation"] for row in r["history"]]
        ax_fit.plot(gens, [row["best_fitness"] for row in r["history"]], label=f"type {r['kind']}", linewidth=0.8)
        val = [(row["generation"], row["validation_reach"]) for row in r["history"] if row["validation_reach"] == row["validation_reach"]]
        ax_val.plot(*zip(*val), marker=".", label=f"type {r['kind']}")
    ax_fit.set(xlabel="generation", ylabel="best fitness (eq. 8, per step)", title="training fitness")
    ax_val.set(xlabel="generation", ylabel="reach rate at T", title="validation of the elite", ylim=(0, 1))
    ax_val.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def train_skills_command(args: argparse.Namespace) -> Path:
    from zoo.skill_training import SkillHyperparams, train_skills

    hp_dict = load_hyperparams("skills", ENV_ID, args.hyperparams)
    if args.generations is not None:
        hp_dict["generations"] = args.generations
    hp = SkillHyperparams.from_dict(hp_dict)
    config = RoverConfig.from_dict(hp.env_kwargs)
    library, results = train_skills(config, hp, seed=args.seed, workers=args.workers, progress=not args.no_progress)
    run_dir = next_run_dir(args.log_folder, "skills", ENV_ID)
    write_run_metadata(run_dir, {"env_id": ENV_ID, "seed": args.seed, "env": config.to_dict(), "hyperparams": hp.to_dict()})
    library.save(run_dir / "skills.npz")
    write_fitness_csv(run_dir / "fitness.csv", results)
    plot_fitness(run_dir / "fitness.png", results)
    reach = ", ".join(f"{r['validation_reach']:.3f}" for r in results)
    secs = max(r["seconds"] for r in results)
    print(f"skills: validation reach per type [{reach}], slowest skill {secs:.1f} s; wrote {run_dir / 'skills.npz'}")
    return run_dir


def parse_seeds(text: str) -> list[int]:
    """'3' -> [3]; '0-14' -> [0..14]; '0,2,5' -> [0, 2, 5]."""
    seeds: list[int] = []
    for part in text.split(","):
        if "-" in part:
            low, high = part.split("-")
            seeds.extend(range(int(low), int(high) + 1))
        else:
            seeds.append(int(part))
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: give distinct seeds such as 0-14 or 0,2,5")
    return seeds


def apply_overrides(hp: dict, assignments: list[str]) -> dict:
    """--set a.b=value (value parsed as yaml) into the nested hyperparameter mapping."""
    import yaml

    for assignment in assignments:
        if "=" not in assignment:
            raise ValueError(f"--set {assignment!r}: expected key=value")
        key, value = assignment.split("=", 1)
        node = hp
        *parents, leaf = key.split(".")
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = yaml.safe_load(value)
    return hp


def train_selector_command(args: argparse.Namespace) -> list[Path]:
    import yaml

    from zoo.selector_training import SelectorRun, SelectorRunHyperparams, train_many

    if args.resume is not None:
        run_dir = Path(args.resume)
        saved = yaml.safe_load((run_dir / "config.yml").read_text())
        hp = SelectorRunHyperparams.from_dict(saved["hyperparams"])
        run = SelectorRun(run_dir, Path(saved["skills"]), hp, saved["seed"])
        result = run.train(progress=not args.no_progress, resume=True)
        print(f"seed {result['seed']}: {result['episodes']} episodes, greedy {result['final_greedy']:.3f}")
        return [run_dir]
    if args.skills is None:
        raise SystemExit("python -m zoo.train selector: --skills LIBRARY is required (or --resume RUN_DIR)")
    hp_dict = apply_overrides(load_hyperparams("selector", ENV_ID, args.hyperparams), args.set)
    if args.n_episodes is not None:
        hp_dict["n_episodes"] = args.n_episodes
    hp = SelectorRunHyperparams.from_dict(hp_dict)
    seeds = args.seeds if args.seeds is not None else [args.seed]
    run_dirs = []
    for seed in seeds:
        run_dir = next_run_dir(args.log_folder, "selector", ENV_ID)
        write_run_metadata(run_dir, {"env_id": ENV_ID, "seed": seed, "skills": str(Path(args.skills).resolve()),
                                     "hyperparams": hp.to_dict()})
        run_dirs.append(run_dir)
    if len(seeds) == 1:
        results = [SelectorRun(run_dirs[0], Path(args.skills), hp, seeds[0]).train(progress=not args.no_progress)]
    else:
        results = train_many(run_dirs, Path(args.skills), hp, seeds, workers=args.workers,
                             progress=not args.no_progress)
    for r in results:
        print(f"seed {r['seed']}: {r['episodes']} episodes in {r['seconds']:.1f} s, greedy reward "
              f"{r['final_greedy']:.3f} -> {r['run_dir']}")
    return run_dirs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m zoo.train", description="Train skills or selectors.")
    sub = parser.add_subparsers(dest="what", required=True)
    skills = sub.add_parser("skills", help="evolve one skill per POI type (thesis Algorithm 1)")
    skills.add_argument("-f", "--log-folder", default="logs")
    skills.add_argument("--seed", type=int, default=0)
    skills.add_argument("--hyperparams", type=Path, default=None, help="yaml file (default zoo/hyperparams/skills.yml)")
    skills.add_argument("--generations", type=int, default=None, help="override the yaml's generations")
    skills.add_argument("--workers", type=int, default=2, help="processes (the 4 skills are independent)")
    skills.add_argument("--no-progress", action="store_true")
    skills.set_defaults(run=train_skills_command)

    selector = sub.add_parser("selector", help="train per-rover option selectors (thesis Algorithm 2)")
    selector.add_argument("--skills", default=None, help="the OptionLibrary (.npz) of the skills to choose from")
    selector.add_argument("-f", "--log-folder", default="logs")
    selector.add_argument("--seed", type=int, default=0)
    selector.add_argument("--seeds", type=parse_seeds, default=None, help="many seeds in parallel, e.g. 0-14")
    selector.add_argument("--workers", type=int, default=2)
    selector.add_argument("--n-episodes", type=int, default=None, help="override the yaml's n_episodes")
    selector.add_argument("--hyperparams", type=Path, default=None, help="yaml file (default zoo/hyperparams/selector.yml)")
    selector.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                          help="override a hyperparameter, e.g. selector.replay=prioritized")
    selector.add_argument("--resume", default=None, help="continue the run in this folder from its checkpoint")
    selector.add_argument("--no-progress", action="store_true")
    selector.set_defaults(run=train_selector_command)
    return parser


def main(argv: list[str] | None = None):
    """Parse and run; returns what the subcommand returns (run folders)."""
    args = build_parser().parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
