"""The thesis experiment (Figure 3), reproduced: skills, selectors and CCEA baselines over seeds.

    python -m zoo.experiment thesis -f logs [--seeds 15] [--episodes 15000] [--skills LIB] [--methods ...]
    python -m zoo.experiment quick -f logs        # the README's main job: a few minutes

writes logs/experiments/<name>_<n>/: results.csv (method, seed, episode, training reward),
summary.md and summary.csv (greedy reward at 5k and at the end, mean +- std, seeds solved),
fig3_reward_curves.png, the skills (or a link to the reused library), one folder per run,
and, from the selector run with the best final reward, a rerun recording, a path plot and
decision boundaries.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np

from envs.multi_rover import ENV_ID, RoverConfig
from zoo.hyperparams_io import load_hyperparams
from zoo.plot import plot_reward_curves, read_results
from zoo.run_dirs import next_run_dir, write_run_metadata
from zoo.progress import progress_bar

PRESETS = {
    # The thesis' Figure 3: its selector against CCEA (and difference-reward CCEA), 15 seeds x 15k episodes.
    "thesis": {"seeds": 15, "episodes": 15000, "skill_generations": None, "methods": "selector,ccea,ccea_d"},
    # The README's main job: a few minutes, with the coordinated selector beside the thesis' one.
    "quick": {"seeds": 3, "episodes": 5000, "skill_generations": 400,
              "methods": "selector,selector_coordinated,ccea,ccea_d"},
}
SOLVED = 0.9


def _job(args: tuple) -> dict[str, Any]:
    kind, payload = args
    if kind == "selector":
        from zoo.selector_training import SelectorRun, SelectorRunHyperparams

        run_dir, library, hp_dict, seed, method = payload
        run = SelectorRun(Path(run_dir), Path(library), SelectorRunHyperparams.from_dict(hp_dict), seed)
        return {**run.train(progress=False), "method": method}
    from zoo.ccea_training import run_ccea

    method, seed, episodes = payload
    return run_ccea(RoverConfig(), method, seed, episodes)


def run_jobs(jobs: list[tuple], workers: int) -> list[dict[str, Any]]:
    results = []
    with mp.get_context("spawn").Pool(workers) as pool, \
            progress_bar(total=len(jobs), desc="experiment runs", unit="run") as bar:
        for result in pool.imap_unordered(_job, jobs):
            results.append(result)
            bar.update(1)
            bar.set_postfix(last=f"{result['method']} seed {result['seed']}")
    return sorted(results, key=lambda r: (r["method"], r["seed"]))


def write_results_csv(path: Path, results: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "seed", "episode", "reward"])
        for r in results:
            for episode, reward in enumerate(r["rewards"], start=1):
                writer.writerow([r["method"], r["seed"], episode, f"{reward:.4f}"])


def summarise(results: list[dict[str, Any]], episodes: int) -> list[dict[str, Any]]:
    rows = []
    for method in dict.fromkeys(r["method"] for r in results):
        runs = [r for r in results if r["method"] == method]

        def at(budget: int) -> np.ndarray:
            return np.array([r["evaluations"][max(e for e in r["evaluations"] if e <= budget)] for r in runs])

        final = at(episodes)
        row = {"method": method, "seeds": len(runs), "final_mean": final.mean(), "final_std": final.std(),
               "solved": int((final >= SOLVED).sum()), "seconds_per_seed": np.mean([r["seconds"] for r in runs])}
        if episodes > 5000:
            early = at(5000)
            row.update(at5k_mean=early.mean(), at5k_std=early.std())
        rows.append(row)
    return rows


def write_summary(run_dir: Path, rows: list[dict[str, Any]], episodes: int) -> str:
    from zoo.plot import LABELS

    lines = [f"Greedy evaluation (200 episodes per seed), {ENV_ID}; solved = seeds >= {SOLVED}.", "",
             f"| method | seeds | at 5k | at {episodes} | solved | wall s / seed |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        early = f"{r['at5k_mean']:.3f} +- {r['at5k_std']:.3f}" if "at5k_mean" in r else "-"
        lines.append(f"| {LABELS.get(r['method'], r['method'])} | {r['seeds']} | {early} | "
                     f"{r['final_mean']:.3f} +- {r['final_std']:.3f} | {r['solved']}/{r['seeds']} | "
                     f"{r['seconds_per_seed']:.1f} |")
    text = "\n".join(lines) + "\n"
    (run_dir / "summary.md").write_text(text)
    with open(run_dir / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=sorted({k for r in rows for k in r}))
        writer.writeheader()
        writer.writerows(rows)
    return text


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m zoo.experiment", description=__doc__.split("\n")[0])
    parser.add_argument("name", choices=sorted(PRESETS), help="thesis: the full protocol; quick: a short default")
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per method (default: the preset's)")
    parser.add_argument("--episodes", type=int, default=None, help="episode budget per run (default: the preset's)")
    parser.add_argument("--skills", type=Path, default=None, help="reuse this OptionLibrary instead of training skills")
    parser.add_argument("--methods", default=None, help="comma-separated from selector, selector_coordinated, ccea, "
                                                        "ccea_d (default: the preset's)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    preset = PRESETS[args.name]
    n_seeds = args.seeds or preset["seeds"]
    episodes = args.episodes or preset["episodes"]
    methods = (args.methods or preset["methods"]).split(",")
    start = time.perf_counter()
    run_dir = next_run_dir(args.log_folder, "experiments", args.name)
    write_run_metadata(run_dir, {"env_id": ENV_ID, "preset": args.name, "seeds": n_seeds, "episodes": episodes,
                                 "methods": methods, "skills": str(args.skills) if args.skills else "trained here"})

    library = args.skills
    if library is None:
        from zoo.skill_training import SkillHyperparams, train_skills
        from zoo.train import plot_fitness, write_fitness_csv

        hp_dict = load_hyperparams("skills", ENV_ID)
        if preset["skill_generations"] is not None:
            hp_dict["generations"] = preset["skill_generations"]
        hp = SkillHyperparams.from_dict(hp_dict)
        lib, skill_results = train_skills(RoverConfig.from_dict(hp.env_kwargs), hp, seed=0, workers=args.workers)
        (run_dir / "skills").mkdir()
        library = lib.save(run_dir / "skills" / "skills.npz")
        write_fitness_csv(run_dir / "skills" / "fitness.csv", skill_results)
        plot_fitness(run_dir / "skills" / "fitness.png", skill_results)

    from zoo.selector_training import SelectorRunHyperparams

    jobs: list[tuple] = []
    for method in methods:
        for seed in range(n_seeds):
            if method.startswith("selector"):
                yml = "selector" if method == "selector" else "selector_coordinated"
                hp_dict = load_hyperparams(yml, ENV_ID)
                hp_dict["n_episodes"] = episodes
                hp = SelectorRunHyperparams.from_dict(hp_dict)
                seed_dir = run_dir / method / f"seed_{seed}"
                seed_dir.mkdir(parents=True)
                write_run_metadata(seed_dir, {"env_id": ENV_ID, "seed": seed, "skills": str(Path(library).resolve()),
                                              "hyperparams": hp.to_dict()})
                jobs.append(("selector", (str(seed_dir), str(library), hp.to_dict(), seed, method)))
            elif method in ("ccea", "ccea_d"):
                jobs.append(("ccea", (method, seed, episodes)))
            else:
                raise SystemExit(f"unknown method {method!r} (known: selector, selector_coordinated, ccea, ccea_d)")
    results = run_jobs(jobs, args.workers)
    write_results_csv(run_dir / "results.csv", results)
    rows = summarise(results, episodes)
    table = write_summary(run_dir, rows, episodes)
    figure = plot_reward_curves(read_results(run_dir / "results.csv"), run_dir / "fig3_reward_curves.png",
                                window=max(10, min(200, episodes // 20)))
    artefacts = []
    selectors = [r for r in results if r["method"].startswith("selector")]
    if selectors:
        from zoo.showcase import showcase

        best = max(selectors, key=lambda r: r["final_greedy"])  # the team worth watching
        artefacts = showcase(Path(best["run_dir"]), run_dir)
    print(table)
    print(f"experiment done in {time.perf_counter() - start:.0f} s")
    print(f"  figure:  {figure}")
    print(f"  table:   {run_dir / 'summary.md'}")
    print(f"  results: {run_dir / 'results.csv'}")
    for path in artefacts:
        print(f"  {path.suffix[1:]:<7s}  {path}")
    return run_dir


if __name__ == "__main__":
    main()
