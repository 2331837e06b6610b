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
import sys
from pathlib import Path

import numpy as np

from envs.multi_rover import ENV_ID
from options_rl.common_io import atomic_write_text
from zoo.cli import run_cli
from zoo.env_registry import EnvSpec
from zoo.hyperparams_io import load_hyperparams
from zoo.run_dirs import next_run_dir, write_run_metadata
from zoo.seeds import add_seed_arguments, positive_int, resolve_seeds
from zoo.selector_training import SelectorRunHyperparams, selector_job
from zoo.sweep_files import write_sweep
from zoo.sweeps import add_runner_arguments, run_sweep
from zoo.tables import markdown_table, summary_rows, write_csv_rows


def merge(base: dict, overrides: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        out[key] = merge(out.get(key, {}), value) if isinstance(value, dict) and key != "env_kwargs" else value
    return out


def table(results: list[dict], variants: list[str], episodes: int) -> tuple[str, list[dict]]:
    rows = summary_rows(results, variants, episodes, key="variant")
    return markdown_table(rows, episodes, key="variant"), rows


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
                results.append(
                    {
                        "method": variant,
                        "seed": int(seed_dir.name[5:]),
                        "evaluations": evals,
                        "seconds": seconds[variant],
                    }
                )
    return results, variants, episodes


def main(argv: list[str] | None = None) -> Path | None:
    parser = argparse.ArgumentParser(prog="python -m zoo.ablation", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--report",
        type=Path,
        nargs="+",
        default=None,
        help="print one table from finished ablation folders instead of training",
    )
    parser.add_argument("--skills", type=Path, default=None)
    add_seed_arguments(parser, default="0-4")
    parser.add_argument("--variants", default=None, help="comma-separated names from ablation.yml (default: all)")
    parser.add_argument("--episodes", type=positive_int, default=None)
    add_runner_arguments(parser)
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="ABLATION_FOLDER",
        help="continue this ablation: finished runs are kept, partial ones resume",
    )
    args = parser.parse_args(argv)
    if args.report is not None:
        results, variants, episodes = collect_runs(args.report)
        print(table(results, variants, episodes)[0])
        return None
    out, report, meta = run_sweep(args, build_ablation, "ablation runs", "python -m zoo.ablation")
    text, rows = table(report.results, meta["variants"], meta["episodes"])
    atomic_write_text(out / "ablation.md", text)
    write_csv_rows(out / "ablation.csv", rows)
    print(text)
    print(f"wrote {out / 'ablation.md'}")
    return out


def build_ablation(args: argparse.Namespace) -> tuple[Path, list, dict]:
    """Validate every variant, claim the folder and list the jobs (one per variant and seed)."""
    if args.skills is None:
        raise ValueError("--skills LIBRARY is required (or --report FOLDERS)")
    seeds = resolve_seeds(args, list(range(5)))
    base = load_hyperparams("selector", ENV_ID)
    all_variants = load_hyperparams("ablation", ENV_ID)
    variants = args.variants.split(",") if args.variants else list(all_variants)
    unknown = [v for v in variants if v not in all_variants]
    if unknown:
        raise ValueError(f"--variants: unknown {unknown} (known: {list(all_variants)})")
    hps = {}
    for variant in variants:  # every variant validated before any folder exists
        hp_dict = merge(base, all_variants[variant] or {})
        if args.episodes is not None:
            hp_dict["n_episodes"] = args.episodes
        hps[variant] = SelectorRunHyperparams.from_dict(hp_dict)
        EnvSpec(ENV_ID, hps[variant].env_kwargs).load_library(args.skills)
    out = next_run_dir(args.log_folder, "ablation", ENV_ID)
    skills = str(args.skills.resolve())
    write_run_metadata(out, {"skills": skills, "seeds": seeds, "variants": variants})
    jobs = []
    for variant, hp in hps.items():
        for seed in seeds:
            run_dir = out / variant / f"seed_{seed}"
            run_dir.mkdir(parents=True)
            jobs.append(selector_job(run_dir, skills, hp, seed, method=variant, env_id=ENV_ID))
    meta = {"variants": variants, "episodes": max(hp.n_episodes for hp in hps.values())}
    write_sweep(out, jobs, meta)
    return out, jobs, meta


if __name__ == "__main__":
    run_cli("python -m zoo.ablation", main, sys.argv[1:])
