"""Training entry point, in rl-baselines3-zoo's manner.

    python -m zoo.train skills -f logs --seed 0 [--hyperparams FILE] [--generations N]

writes logs/skills/MultiRover-v0_<n>/: skills.npz (the OptionLibrary), fitness.csv,
fitness.png, config.yml, command.txt.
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
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
