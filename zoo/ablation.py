"""Selector ablations over seeds: tables of the greedy test return at 5k and at the end.

    options-rl ablation --skills LIB --seeds 0-14 [--variants thesis,qmix_term] [--episodes 15000] -f logs
    options-rl ablation --report logs/ablation/MultiRover-v0_1 logs/ablation/MultiRover-v0_2 ...

Variants are the entries of zoo/hyperparams/ablation.yml (overrides on selector.yml). Writes
logs/ablation/MultiRover-v0_<n>/: one run folder per variant and seed, ablation.md and
report/ (options_rl.zoo.report: IQM with 95% CIs on the held-out test starts, seeds >= 0.9, P(variant >
thesis), wall seconds per seed, figures, CSV and marl-eval JSON).
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

from options_rl.common_io import atomic_write_text
from options_rl.envs.multi_rover import ENV_ID
from options_rl.zoo.console import command_summary
from options_rl.zoo.domains.registry import EnvSpec
from options_rl.zoo.runs.arguments import add_run_arguments, add_vectorize_argument, check_device
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.folders import next_run_dir, write_run_metadata
from options_rl.zoo.runs.hyperparams import load_hyperparams
from options_rl.zoo.runs.seeds import add_seed_arguments, positive_int, resolve_seeds
from options_rl.zoo.sweeps.backends import add_runner_arguments, run_sweep
from options_rl.zoo.sweeps.sweep_files import write_sweep
from options_rl.zoo.training.selector_jobs import selector_jobs
from options_rl.zoo.training.selector_settings import SelectorRunHyperparams


def merge(base: dict, overrides: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        out[key] = merge(out.get(key, {}), value) if isinstance(value, dict) and key != "env_kwargs" else value
    return out


def main(argv: list[str] | None = None) -> Path | None:
    parser = argparse.ArgumentParser(prog="options-rl ablation", description=command_summary(__doc__))
    parser.add_argument(
        "--report",
        type=Path,
        nargs="+",
        default=None,
        help="print the tables of finished ablation folders instead of training (options-rl report)",
    )
    parser.add_argument("--skills", type=Path, default=None)
    add_seed_arguments(parser, default="0-4")
    parser.add_argument("--variants", default=None, help="comma-separated names from ablation.yml (default: all)")
    parser.add_argument("--episodes", type=positive_int, default=None)
    add_runner_arguments(parser)
    add_run_arguments(parser)
    add_vectorize_argument(parser)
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
        from options_rl.zoo.report import main as report_main

        report_main([str(f) for f in args.report])
        return None
    out, _, meta = run_sweep(args, build_ablation, "ablation runs", "options-rl ablation")
    text = ablation_report(out, meta["episodes"], meta["variants"])
    print(text)
    print(f"wrote {out / 'ablation.md'} (figures and CSV in {out / 'report'})")
    return out


def ablation_report(out: Path, episodes: int, variants: list[str]) -> str:
    """The ablation's tables on the held-out test starts (options-rl report); P(variant > reference) with
    the thesis variant as the reference where it ran, else the first variant."""
    from options_rl.zoo.report import build_report
    from options_rl.zoo.runs.records import collect

    budgets = [5000, episodes] if episodes > 5000 else [episodes]
    reference = "thesis" if "thesis" in variants else variants[0]
    text, _ = build_report(collect([out]), out / "report", budgets, reference=reference)
    atomic_write_text(out / "ablation.md", text)
    return text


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
    device = check_device(args.device)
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
        jobs += selector_jobs(
            out / variant,
            skills,
            hp,
            seeds,
            variant,
            args.vectorize,
            args.workers,
            env_id=ENV_ID,
            tensorboard_log=args.tensorboard_log,
            device=device,
        )
    meta = {"variants": variants, "episodes": max(hp.n_episodes for hp in hps.values())}
    write_sweep(out, jobs, meta)
    return out, jobs, meta


if __name__ == "__main__":
    run_cli("options-rl ablation", main, sys.argv[1:])
