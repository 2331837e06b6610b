"""Checks for config values that name the field and the value: numbers (numpy scalars too,
never bools), finite, in range; integers with sane upper bounds."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np


class UsageError(ValueError):
    """A value the user gave is refused (the message names it); the zoo prints it as one line."""


class UserCodeError(RuntimeError):
    """An exception raised inside the user's own code (an env factory, a scripted option or
    predicate), re-raised naming what called it; its __cause__ keeps the original traceback."""


class EnvOutputError(ValueError):
    """The env returned something a learner cannot use (a NaN or infinite reward or observation);
    the message names the env copy, the agent and the step of the episode where it appeared."""


def fail(label: str, value: Any, why: str) -> None:
    raise UsageError(f"{label}={value!r}: {why}")


def is_integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_int(label: str, value: Any, low: int, high: int | None = None, why_high: str = "") -> int:
    """An integer (Python or numpy) in [low, high]; returns it as int."""
    if not is_integer(value):
        fail(label, value, f"must be an integer, not {type(value).__name__}")
    if value < low:
        fail(label, value, f"must be >= {low}")
    if high is not None and value > high:
        fail(label, value, f"must be <= {high}{why_high}")
    return int(value)


def check_real(
    label: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number (Python or numpy) in the interval; returns it as float."""
    interval = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if not is_real(value):
        fail(label, value, f"must be a number in {interval}, not {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        fail(label, value, f"must be a finite number in {interval}")
    if v < low or v > high or (low_open and v == low) or (high_open and v == high):
        fail(label, value, f"must be in {interval}")
    return v


def check_bool(label: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        fail(label, value, "must be true or false")
    return bool(value)


def check_choice(label: str, value: Any, choices: Sequence[Any]) -> Any:
    if not isinstance(value, str) or value not in choices:
        fail(label, value, f"must be one of {tuple(choices)}")
    return value


def check_int_list(label: str, value: Any, low: int, high: int, min_len: int = 1) -> tuple[int, ...]:
    """A list of integers in [low, high] (at least `min_len` of them), as a tuple."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        fail(label, value, f"must be a list of integers in [{low}, {high}]")
    if len(value) < min_len:
        fail(label, value, f"must hold at least {min_len} integer(s)")
    return tuple(check_int(f"{label}[{i}]", v, low, high) for i, v in enumerate(value))


def bytes_text(n_bytes: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n_bytes < 1024 or unit == "TB":
            return f"{n_bytes:.1f} {unit}"
        n_bytes /= 1024
    return f"{n_bytes:.1f} TB"
