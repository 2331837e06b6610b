"""Baselines of any env and skill library, written as run folders the report reads beside the
learned methods.

    options-rl baselines --skills LIB [--env ID] [--env-kwargs K:V ...] [--task T] -f logs
        [--algo selector_coordinated | --hyperparams YML] [--budget 256] [--n-validation 200]

Random option choice, each option for everyone, the best fixed assignment of options to agents
(exhaustive where the K^N assignments fit --budget, else a coordinate search; chosen on the
validation starts) and the domain's scripted teams, each played on the held-out test starts
in the semi-MDP of the preset's decision settings, as its selectors are tested. Writes
logs/baselines/<env>_<n>/<baseline>/ (config.yml, test.npz, summary.json) and baselines.md;
`options-rl report logs/selector logs/baselines` puts them beside the learned methods and
normalises every score between random choice (0) and the best baseline (1).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from options_rl.common_io import atomic_write_text
from options_rl.zoo.console import command_summary
from options_rl.zoo.domains.registry import DEFAULT_ENV_ID, EnvSpec, resolve_skills
from options_rl.zoo.runs.arguments import add_env_arguments, resolve_env_kwargs
from options_rl.zoo.runs.evaluation_log import EvaluationLog
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.folders import next_run_dir, write_run_metadata
from options_rl.zoo.runs.hyperparams import load_hyperparams
from options_rl.zoo.runs.seeds import positive_int
from options_rl.zoo.training.baselines import BaselineResult, compute_baselines
from options_rl.zoo.training.selector_settings import (
    EVALUATION_SEED_BASE,
    TEST_STARTS_SEED,
    SelectorRunHyperparams,
    make_runner,
)

PROG = "options-rl baselines"


def parse_arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=PROG, description=command_summary(__doc__))
    add_env_arguments(parser)
    parser.add_argument("--skills", required=True, help="the option library (.npz)")
    parser.add_argument("-f", "--log-folder", default="logs", help="where logs/baselines/<env>_<n>/ goes")
    parser.add_argument("--algo", default="selector_coordinated", help="the preset whose decision settings to use")
    parser.add_argument("--hyperparams", type=Path, default=None, help="a hyperparameter yml instead of --algo's")
    parser.add_argument("--budget", type=positive_int, default=256, help="the most assignments to evaluate")
    parser.add_argument("--n-validation", type=positive_int, default=200, help="validation episodes per assignment")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> Path:
    args = parse_arguments(argv)
    env_id = args.env or DEFAULT_ENV_ID
    hp_dict = load_hyperparams(args.algo, env_id, args.hyperparams)
    env_kwargs = {**(hp_dict.get("env_kwargs") or {}), **resolve_env_kwargs(args)}
    hp = SelectorRunHyperparams.from_dict({**hp_dict, "env_kwargs": env_kwargs})
    spec = EnvSpec(env_id, hp.env_kwargs)
    library = spec.load_library(args.skills)  # refuse a bad env or library before any folder exists
    start = time.perf_counter()

    def make_runners(n: int) -> list[Any]:
        sizes = [min(1000, n - lo) for lo in range(0, n, 1000)]
        return [
            make_runner(spec, library, hp.decision_mode, size, hp.decision_period, hp.selector.gamma, hp.horizon)
            for size in sizes
        ]

    results = compute_baselines(
        spec,
        library,
        make_runners,
        hp.n_test_episodes,
        args.n_validation,
        args.budget,
        (TEST_STARTS_SEED, EVALUATION_SEED_BASE),
    )
    folder = next_run_dir(args.log_folder, "baselines", spec.file_name())
    base = {"env_id": env_id, "env_kwargs": hp.env_kwargs, "task": args.task, "skills": resolve_skills(args.skills)}
    for result in results:
        write_baseline_run(folder / result.name, result, {**base, "hyperparams": hp.to_dict()})
    text = baselines_markdown(results, env_id)
    atomic_write_text(folder / "baselines.md", text)
    print(text)
    print(f"wrote {len(results)} baselines into {folder} ({time.perf_counter() - start:.0f} s)")
    return folder


def write_baseline_run(run_dir: Path, result: BaselineResult, meta: dict[str, Any]) -> None:
    """A run folder the report reads: config.yml (baseline: true), test.npz (one test, at 0
    episodes, standing for every budget) and summary.json."""
    run_dir.mkdir(parents=True, exist_ok=False)
    config = {**meta, "seed": 0, "method": result.name, "baseline": True, "description": result.description}
    if result.assignment is not None:
        config["assignment"] = result.assignment
    write_run_metadata(run_dir, config)
    EvaluationLog(run_dir / "test.npz", extra={"starts_seed": np.array(TEST_STARTS_SEED)}).add(0, result.test_returns)
    summary = {"baseline": True, "test_mean": float(result.test_returns.mean()), "seconds": None}
    if result.validation_mean is not None:
        summary["validation_mean"] = result.validation_mean
    atomic_write_text(run_dir / "summary.json", json.dumps(summary, indent=1))


def baselines_markdown(results: list[BaselineResult], env_id: str) -> str:
    """The table of the baselines' test returns (mean and standard deviation over the starts)."""
    lines = [
        f"Baselines of {env_id}: team return per episode on {len(results[0].test_returns):,} held-out test starts.",
        "",
        "| baseline | what | test return (mean +- std over starts) |",
        "|---|---|---:|",
    ]
    for r in results:
        lines.append(f"| {r.name} | {r.description} | {r.test_returns.mean():.3f} +- {r.test_returns.std():.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    run_cli(PROG, main, sys.argv[1:])
