"""Selector files: the model zip (SB3's save_util layout) and the checkpoint, a consistent unit.

A checkpoint is two files with a unique tag, `checkpoint-<episodes>-<tag>.zip` (networks,
optimiser, counters, RNG state) and `checkpoint-<episodes>-<tag>-buffers.npz` (replay,
compressed), then `checkpoint.json`, written last, naming both with their sha256. The files a
pointer names are never overwritten, and older ones are deleted only after the new pointer is
in place, so a kill at any moment leaves the previous complete checkpoint loadable.
"""

from __future__ import annotations

import io
import json
import math
import uuid
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.save_util import load_from_zip_file, save_to_zip_file

from options_rl.common_io import (
    atomic_write_bytes,
    atomic_write_text,
    file_digest,
    load_npz_with_meta,
    save_npz_with_meta,
)
from options_rl.learners.files.formats import MODEL_FORMAT, MODEL_VERSION

CHECKPOINT_POINTER = "checkpoint.json"
CHECKPOINT_FORMAT = "options-rl/selector-checkpoint"


def write_zip(path: str | Path, data: dict[str, Any], params: dict[str, Any]) -> Path:
    """SB3's zip (JSON `data` + torch state dicts), written atomically."""
    buffer = io.BytesIO()
    save_to_zip_file(buffer, data=data, params=params)
    return atomic_write_bytes(path, buffer.getvalue())


def read_json_data(path: str | Path) -> dict[str, Any]:
    """The zip's JSON `data` entry, refusing SB3's cloudpickled (':serialized:') items."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, OSError) as err:
        raise ValueError(f"{path} is not a readable selector model ({type(err).__name__}: {err})") from err
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the data entry is not a JSON object")
    pickled = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    if pickled:
        raise ValueError(f"{path}: entries {pickled} hold pickled code; refusing to load them")
    return data


def _non_finite(params: Any, prefix: str = "") -> list[str]:
    """Names of the tensors in a nested state dict that hold NaN or infinite values."""
    bad = []
    if isinstance(params, torch.Tensor):
        if params.is_floating_point() and not bool(torch.isfinite(params).all()):
            bad.append(prefix)
    elif isinstance(params, dict):
        for key, value in params.items():
            bad += _non_finite(value, f"{prefix}/{key}" if prefix else str(key))
    elif isinstance(params, (list, tuple)):
        for k, value in enumerate(params):
            bad += _non_finite(value, f"{prefix}/{k}")
    elif isinstance(params, float) and not math.isfinite(params):
        bad.append(prefix)
    return bad


def read_model(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(data, params) of a saved model or checkpoint zip, tensors loaded with weights_only;
    refuses another format or version and non-finite weights."""
    data = read_json_data(path)
    if data.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: format {data.get('format')!r} is not {MODEL_FORMAT!r}")
    if data.get("version") != MODEL_VERSION:
        raise ValueError(f"{path}: version {data.get('version')!r} is not supported")
    try:
        _, params, _ = load_from_zip_file(path, load_data=False, device="cpu")
    except Exception as err:  # torch's weights_only unpickler raises many types; name the file
        raise ValueError(f"{path}: its tensors cannot be read safely ({type(err).__name__}: {err})") from err
    bad = _non_finite(params)
    if bad:
        raise ValueError(f"{path}: non-finite values (NaN or inf) in {bad[:5]}; refusing a diverged model")
    return data, params


def save_checkpoint_unit(
    folder: str | Path, episodes_done: int, data: dict[str, Any], params: dict[str, Any], arrays: dict[str, np.ndarray]
) -> dict[str, Any]:
    """Write a new checkpoint next to the previous one, point to it, then drop the old files.
    Returns the pointer (with each file's size in bytes under "bytes")."""
    folder = Path(folder)
    stem = f"checkpoint-{int(episodes_done):09d}-{uuid.uuid4().hex[:8]}"
    model_path = write_zip(folder / f"{stem}.zip", data, params)
    buffers_path = save_npz_with_meta(
        folder / f"{stem}-buffers.npz", {"episodes_done": int(episodes_done)}, arrays, compress=True
    )
    digests = {model_path.name: file_digest(model_path), buffers_path.name: file_digest(buffers_path)}
    pointer = {
        "format": CHECKPOINT_FORMAT,
        "episodes_done": int(episodes_done),
        "model": model_path.name,
        "buffers": buffers_path.name,
        "sha256": digests,
        "bytes": {model_path.name: model_path.stat().st_size, buffers_path.name: buffers_path.stat().st_size},
    }
    atomic_write_text(folder / CHECKPOINT_POINTER, json.dumps(pointer, indent=1))
    for old in folder.glob("checkpoint-*"):
        if old.name not in digests:
            old.unlink(missing_ok=True)
    return pointer


def has_checkpoint(folder: str | Path) -> bool:
    return (Path(folder) / CHECKPOINT_POINTER).is_file()


def read_pointer(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / CHECKPOINT_POINTER
    if not path.is_file():
        raise FileNotFoundError(f"{folder} holds no checkpoint ({CHECKPOINT_POINTER} is missing)")
    try:
        pointer = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable checkpoint pointer ({err})") from err
    if not isinstance(pointer, dict) or pointer.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a selector checkpoint pointer")
    return pointer


def check_pointer_names(folder: Path, pointer: dict[str, Any]) -> None:
    """A pointer names plain files inside its own folder, each with its sha256; refuses others."""
    digests = pointer.get("sha256")
    if not isinstance(digests, dict):
        raise ValueError(f"{folder / CHECKPOINT_POINTER}: no sha256 of the checkpoint's files")
    for key in ("model", "buffers"):
        name = pointer.get(key)
        if not isinstance(name, str) or name not in digests:
            raise ValueError(f"{folder / CHECKPOINT_POINTER}: its {key} file {name!r} has no sha256 in the pointer")
    for name in digests:
        if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name or "\\" in name:
            raise ValueError(
                f"{folder / CHECKPOINT_POINTER}: names {name!r}, not a plain file name inside the run folder; refusing it"
            )


def load_checkpoint_unit(folder: str | Path) -> tuple[dict[str, Any], dict[str, Any], dict[str, np.ndarray]]:
    """(data, params, buffer arrays) of the checkpoint that `checkpoint.json` names, checksums verified."""
    folder = Path(folder)
    pointer = read_pointer(folder)
    check_pointer_names(folder, pointer)
    for name, digest in pointer["sha256"].items():
        path = folder / name
        if not path.is_file():
            raise ValueError(f"{folder}: checkpoint file {name} is missing")
        if file_digest(path) != digest:
            raise ValueError(f"{folder}: checkpoint file {name} does not match its checksum (corrupt)")
    data, params = read_model(folder / pointer["model"])
    meta, arrays = load_npz_with_meta(folder / pointer["buffers"], "selector checkpoint buffers")
    if meta["episodes_done"] != data["episodes_done"] or data["episodes_done"] != pointer["episodes_done"]:
        raise ValueError(
            f"{folder}: buffers ({meta['episodes_done']} episodes) and networks "
            f"({data['episodes_done']}) come from different checkpoints"
        )
    return data, params, arrays


def read_checkpoint_metadata(folder: str | Path) -> dict[str, Any]:
    """The caller's metadata saved with the folder's current checkpoint, without loading it."""
    data = read_json_data(checkpoint_model_path(folder))
    return dict(data.get("metadata", {}))


def checkpoint_model_path(folder: str | Path) -> Path:
    """The networks' zip of the folder's current checkpoint."""
    pointer = read_pointer(folder)
    check_pointer_names(Path(folder), pointer)
    return Path(folder) / pointer["model"]
