"""The sweep's job list (`sweep.json`), so that `--resume FOLDER` can run what is missing (each
finished job's result file: result_files.py)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from options_rl.common_io import atomic_write_text
from options_rl.zoo.sweeps.jobs import Job
from options_rl.zoo.sweeps.result_files import from_json, to_json


def write_sweep(folder: Path, jobs: list[Job], meta: dict[str, Any]) -> None:
    """The sweep's jobs, so that `--resume FOLDER` can run what is missing."""
    atomic_write_text(
        Path(folder) / "sweep.json", json.dumps({"meta": to_json(meta), "jobs": [asdict(j) for j in jobs]}, indent=1)
    )


def read_sweep(folder: Path) -> tuple[list[Job], dict[str, Any]]:
    path = Path(folder) / "sweep.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {folder}: not a sweep folder (no sweep.json)")
    data = json.loads(path.read_text())
    return [Job(**j) for j in data["jobs"]], from_json(data["meta"])
