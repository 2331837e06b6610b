"""Sweep files: each finished job's result as JSON (arrays kept with their dtype) and the
sweep's job list (`sweep.json`), so that `--resume FOLDER` can run what is missing."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from options_rl.common_io import atomic_write_text

if TYPE_CHECKING:
    from zoo.jobs import Job


def _to_json(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__array__", "dtype"}:
            return np.asarray(value["__array__"], dtype=value["dtype"])
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


def save_result(path: Path, result: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(_to_json(result)))


def load_result(path: Path) -> dict[str, Any]:
    result = _from_json(json.loads(Path(path).read_text()))
    for r in [result, *result.get("seed_results", [])]:
        if "evaluations" in r:  # JSON keys are strings; evaluation budgets are episode counts
            r["evaluations"] = {int(k): v for k, v in r["evaluations"].items()}
    return result


def write_sweep(folder: Path, jobs: list[Job], meta: dict[str, Any]) -> None:
    """The sweep's jobs, so that `--resume FOLDER` can run what is missing."""
    atomic_write_text(
        Path(folder) / "sweep.json", json.dumps({"meta": _to_json(meta), "jobs": [asdict(j) for j in jobs]}, indent=1)
    )


def read_sweep(folder: Path) -> tuple[list[Job], dict[str, Any]]:
    path = Path(folder) / "sweep.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {folder}: not a sweep folder (no sweep.json)")
    from zoo.jobs import Job  # the job runner writes results through this module

    data = json.loads(path.read_text())
    return [Job(**j) for j in data["jobs"]], _from_json(data["meta"])
