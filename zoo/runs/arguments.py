"""The command-line flags the training commands share (options-rl train, options-rl ablation,
options-rl experiment): the env and its kwargs or task, TensorBoard and the device, --vectorize."""

from __future__ import annotations

import argparse
from typing import Any

from options_rl.zoo.domains.registry import DEFAULT_ENV_ID, parse_env_kwargs
from options_rl.zoo.runs.trust import TrustedEnv, add_trust_argument


def add_env_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env",
        default=None,
        action=TrustedEnv,
        help=f"a PettingZoo registry id or a 'module:factory' path (default {DEFAULT_ENV_ID}); a path given here is trusted",
    )
    add_trust_argument(parser)
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY:VALUE",
        help="keyword arguments of the env, e.g. N:3 max_cycles:25 (values read as yaml)",
    )
    parser.add_argument(
        "--task",
        default=None,
        help="a rover task of zoo/hyperparams/tasks.yml (its env kwargs, under any --env-kwargs)",
    )


def resolve_env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """--env-kwargs over the --task's env kwargs (tasks are rover layouts)."""
    kwargs = parse_env_kwargs(args.env_kwargs)
    if args.task is None:
        return kwargs
    if (args.env or DEFAULT_ENV_ID) != DEFAULT_ENV_ID:
        raise ValueError(f"--task {args.task!r}: tasks are layouts of {DEFAULT_ENV_ID}, not of --env {args.env!r}")
    from options_rl.zoo.task_suite import get_task

    return {**get_task(args.task).env_kwargs, **kwargs}


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """What a selector run takes beside its hyperparameters: TensorBoard logging and the device."""
    parser.add_argument(
        "--tensorboard-log",
        "-tb",
        default=None,
        help="also log to TensorBoard here (one subfolder per run; one point per batch of episodes)",
    )
    parser.add_argument(
        "--device",
        default="cpu",
        help="where the learners' networks and batches live: cpu (default), cuda, cuda:N or auto",
    )


def add_vectorize_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--vectorize",
        action="store_true",
        help="train the seeds of a selector config as one computation, one group of seeds per worker "
        "(same run folders and results as separate runs, less time per seed)",
    )


def check_device(device: str) -> str:
    """Refuse a device this machine lacks before any run folder exists."""
    from options_rl.learners.devices import resolve_device

    resolve_device(device)
    return device
