"""One meaning of --seeds everywhere: a range or list of seed values; a count is --n-seeds."""

from __future__ import annotations

import argparse


def parse_seeds(text: str) -> list[int]:
    """'3' -> [3]; '0-14' -> [0..14]; '0,2,5' -> [0, 2, 5]; '0-4,10' -> [0..4, 10]."""
    seeds: list[int] = []
    try:
        for part in str(text).split(","):
            if "-" in part.strip()[1:]:
                low, high = part.strip().split("-", 1)
                if int(high) < int(low):
                    raise ValueError
                seeds.extend(range(int(low), int(high) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: give seed values such as 0-14 or 0,2,5") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: give distinct seeds >= 0 such as 0-14 or 0,2,5")
    return seeds


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def add_seed_arguments(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """--seeds RANGE|LIST, or --n-seeds N meaning seeds 0..N-1 (mutually exclusive)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--seeds",
        type=parse_seeds,
        default=None,
        help=f"seed values, e.g. 0-14 or 0,2,5{f' (default: {default})' if default else ''}",
    )
    group.add_argument("--n-seeds", type=positive_int, default=None, help="seeds 0..N-1")


def resolve_seeds(args: argparse.Namespace, default: list[int]) -> list[int]:
    if args.seeds is not None:
        return list(args.seeds)
    if args.n_seeds is not None:
        return list(range(args.n_seeds))
    return list(default)
