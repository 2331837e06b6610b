"""Each finished job's result as JSON, arrays kept with their dtype (what `--resume` reads back
instead of running the job again)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from options_rl.common_io import atomic_write_text, read_json


def to_json(value: Any) -> Any:
    """value with numpy arrays as {"__array__": list, "dtype": name} and numpy scalars as Python's."""
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    return value


def from_json(value: Any) -> Any:
    """Inverse of to_json."""
    if isinstance(value, dict):
        if set(value) == {"__array__", "dtype"}:
            return np.asarray(value["__array__"], dtype=value["dtype"])
        return {k: from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_json(v) for v in value]
    return value


def save_result(path: Path, result: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(to_json(result)))


def load_result(path: Path) -> dict[str, Any]:
    result = from_json(read_json(path, "job result file"))
    if not isinstance(result, dict):
        raise ValueError(f"{path}: a job result file that is not a mapping")
    for r in [result, *result.get("seed_results", [])]:
        if "evaluations" in r:  # JSON keys are strings; evaluation budgets are episode counts
            r["evaluations"] = {int(k): v for k, v in r["evaluations"].items()}
    return result
