"""The sweep's job list (`sweep.json`), so that `--resume FOLDER` can run what is missing (each
finished job's result file: result_files.py). Run folders are stored relative to the sweep
folder, so that a sweep resumes from any working directory and after the folder has moved."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

from options_rl.common_io import atomic_write_text, read_json
from options_rl.zoo.runs.trust import resolve_env_factory
from options_rl.zoo.sweeps.jobs import Job
from options_rl.zoo.sweeps.result_files import from_json, to_json

PATH_KEYS = ("run_dir", "run_dirs")  # job kwargs that hold run folders
RELATIVE_TO_SWEEP = "sweep folder"  # meta["paths_relative_to"] of files that store them so


def _relative(path: str, folder: Path) -> str:
    """`path` relative to the sweep folder (with '..' where it lies beside it), so that the whole
    log folder can move."""
    return os.path.relpath(Path(path).resolve(), folder.resolve())


def write_sweep(folder: Path, jobs: list[Job], meta: dict[str, Any]) -> None:
    """The sweep's jobs, so that `--resume FOLDER` can run what is missing."""
    folder = Path(folder)
    described = []
    for job in jobs:
        entry = asdict(job)
        for key in PATH_KEYS:
            value = entry["kwargs"].get(key)
            if isinstance(value, str):
                entry["kwargs"][key] = _relative(value, folder)
            elif isinstance(value, list):
                entry["kwargs"][key] = [_relative(str(v), folder) for v in value]
        described.append(entry)
    data = {"meta": to_json({**meta, "paths_relative_to": RELATIVE_TO_SWEEP}), "jobs": described}
    atomic_write_text(folder / "sweep.json", json.dumps(data, indent=1))


def read_sweep(folder: Path) -> tuple[list[Job], dict[str, Any]]:
    """The sweep's jobs (run folders as absolute paths) and its meta; every job's target and env
    factory checked against the registry before any job runs; errors name the file."""
    folder = Path(folder)
    path = folder / "sweep.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {folder}: not a sweep folder (no sweep.json)")
    data = read_json(path, "sweep file")
    if not isinstance(data, dict) or not isinstance(data.get("jobs"), list) or not isinstance(data.get("meta"), dict):
        raise ValueError(f"{path}: expected a mapping with a list of jobs and a meta mapping")
    meta = from_json(data["meta"])
    relative = meta.pop("paths_relative_to", None) == RELATIVE_TO_SWEEP
    jobs = []
    for i, entry in enumerate(data["jobs"]):
        if not isinstance(entry, dict) or not isinstance(entry.get("kwargs", {}), dict):
            raise ValueError(f"{path}: job {i} is not a mapping with a kwargs mapping")
        kwargs = dict(entry.get("kwargs", {}))
        if relative:  # (files written before stored them as given: relative to where the sweep started)
            for key in PATH_KEYS:
                if isinstance(kwargs.get(key), str):
                    kwargs[key] = os.path.normpath(folder.resolve() / kwargs[key])
                elif isinstance(kwargs.get(key), list):
                    kwargs[key] = [os.path.normpath(folder.resolve() / str(v)) for v in kwargs[key]]
        try:
            job = Job(**{**entry, "kwargs": kwargs})
        except (TypeError, ValueError) as err:
            raise ValueError(f"{path}: job {i}: {err}") from None
        env_id = kwargs.get("env_id")
        if isinstance(env_id, str) and ":" in env_id:
            try:
                resolve_env_factory(env_id)
            except ValueError as err:
                raise type(err)(f"{path}: job {i}: {err}") from None
        jobs.append(job)
    return jobs, meta
