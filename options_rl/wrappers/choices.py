"""One rule for an option choice in every wrapper: an integer (Python or numpy, never a bool,
a float or a string) that indexes an option."""

from __future__ import annotations

from typing import Any

import numpy as np


def option_index(value: Any, n_options: int, who: str) -> int:
    """`value` as an option index in [0, n_options); ValueError naming `who` and the value otherwise."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(
            f"{who} chose {value!r} ({type(value).__name__}): an option choice must be an integer "
            f"index in [0, {n_options})"
        )
    if not 0 <= value < n_options:
        raise ValueError(f"{who} chose {int(value)}: must be an option index in [0, {n_options})")
    return int(value)
