"""Selector ablations over seeds: a table of greedy reward at 5k and at the end.

    python -m zoo.ablation --skills LIB --seeds 0-14 [--variants thesis,qmix_term] [--episodes 15000] -f logs
    python -m zoo.ablation --report logs/ablation/MultiRover-v0_1 logs/ablation/MultiRover-v0_2 ...

Variants are the entries of zoo/hyperparams/ablation.yml (overrides on selector.yml). Writes
logs/ablation/MultiRover-v0_<n>/: one run folder per variant and seed, ablation.md and
ablation.csv (mean +- std over seeds, seeds >= 0.9, wall seconds per seed).
"""

from __future__ import annotations

import argparse
import copy
import csv
from pathlib import Path

import numpy as np

from envs.multi_rover import ENV_ID
from zoo.experiment import run_jobs
from zoo.hyperparams_io import load_hyperparams
from zoo.run_dirs import next_run_dir, write_run_metadata
from zoo.selector_training import SelectorRunHyperparams
from zoo.train import parse_seeds

SOLVED = 0.9


def merge(base: dict, overrides: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        out[key] = merge(out.get(key, {}), value) if isinstance(value, dict) and key != "env_kwargs" else value
    return out


def table(results: list[dict], variants: list[str], episodes: int) -> tuple[str, list[dict]]:
    rows, lines = [], [f"| variant | seeds | at 5k | at {episodes:,} | solved at {episodes:,} | wall s / seed |",
                       "|---|---:|---:|---:|---:|---:|"]
    for variant in variants:
        runs = [r for r in results if r["method"] == variant]
        if not runs:
            continue

        def at(budget: int) -> np.ndarray:
            return np.array([r["evaluations"][max(e for e in r["evaluations"] if e <= budget)] for r in runs])

        early, final = at(min(5000, episodes)), at(episodes)
        row = {"variant": variant, "seeds": len(runs), "at5k_mean": early.mean(), "at5k_std": early.std(),
               "final_mean": final.mean(), "final_std": final.std(), "solved": int((final >= SOLVED).sum()),
               "seconds_per_seed": float(np.mean([r["seconds"] for r in runs]))}
        rows.append(row)
        lines.append(f"| {variant} | {len(runs)} | {early.mean():.3f} +- {early.std():.3f} | "
                     f"{final.mean():.3f} +- {final.std():.3f} | {row['solved']}/{len(runs)} | "
                     f"{row['seconds_per_seed']:.1f} |")
    return "\n".join(lines) + "\n", rows


def collect_runs(folders: list[Path]) -> tuple[list[dict], list[str], int]:
    """Re-read finished ablation folders: every variant/seed_*/evaluations.npz, and the wall
    seconds per seed from each folder's ablation.csv. Seeds of a variant may span folders."""
    results, variants, episodes = [], [], 0
    for folder in folders:
        seconds = {}
        with open(folder / "ablation.csv", newline="") as f:
            for row in csv.DictReader(f):
                seconds[row["variant"]] = float(row["seconds_per_seed"])
        for variant in seconds:
            if variant not in variants:
                variants.append(variant)
            for seed_dir in sorted((folder / variant).glob("seed_*")):
                with np.load(seed_dir / "evaluations.npz", allow_pickle=False) as ev:
                    evals = {int(e): float(r.mean()) for e, r in zip(ev["timesteps"], ev["results"])}
                episodes = max(episodes, max(evals))
                results.append({"method": variant, "seed": int(seed_dir.name[5:]), "evaluations": evals,
                                "seconds": seconds[variant]})
    return results, variants, episodes


def main(argv: list[str] | None = None) -> Path | None:
    parser = argparse.ArgumentParser(prog="python -m zoo.ablation", description=__doc__.split("\n")[0])
    parser.add_argument("--report", type=Path, nargs="+", default=None,
                        help="print one table from finished ablation folders instead of training")
    parser.add_argument("--skills", type=Path, default=None)
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    parser.add_argument("--variants", default=None, help="comma-separated names from ablation.yml (default: all)")
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("-f", "--log-folder", default="logs")
    args = parser.parse_args(argv)
    if args.report is not None:
        results, variants, episodes = collect_runs(args.report)
        print(table(results, variants, episodes)[0])
        return None
    if args.skills is None:
        raise SystemExit("python -m zoo.ablation: --skills LIBRARY is required (or --report FOLDERS)")
    base = load_hyperparams("selector", ENV_ID)
    all_variants = load_hyperparams("ablation", ENV_ID)
    variants = args.variants.split(",") if args.variants else list(all_variants)
    unknown = [v for v in variants if v not in all_variants]
    if unknown:
        raise SystemExit(f"unknown variants {unknown} (known: {list(all_variants)})")
    out = next_run_dir(args.log_folder, "ablation", ENV_ID)
    write_run_metadata(out, {"skills": str(args.skills.resolve()), "seeds": args.seeds, "variants": variants})
    jobs = []
    episodes = None
    for variant in variants:
        hp_dict = merge(base, all_variants[variant] or {})
        if args.episodes is not None:
            hp_dict["n_episodes"] = args.episodes
        hp = SelectorRunHyperparams.from_dict(hp_dict)
        episodes = hp.n_episodes
        for seed in args.seeds:
            run_dir = out / variant / f"seed_{seed}"
            run_dir.mkdir(parents=True)
            write_run_metadata(run_dir, {"env_id": ENV_ID, "seed": seed, "skills": str(args.skills.resolve()),
                                         "hyperparams": hp.to_dict()})
            jobs.append(("selector", (str(run_dir), str(args.skills), hp.to_dict(), seed, variant)))
    results = run_jobs(jobs, args.workers)
    text, rows = table(results, variants, episodes)
    (out / "ablation.md").write_text(text)
    with open(out / "ablation.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(text)
    print(f"wrote {out / 'ablation.md'}")
    return out


if __name__ == "__main__":
    main()
