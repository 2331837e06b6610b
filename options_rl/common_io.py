"""Safe file helpers: atomic writes, and npz + JSON containers that load without unpickling."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

META_KEY = "__meta__"


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` via a temp file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def array_digest(array: np.ndarray) -> str:
    a = np.ascontiguousarray(array)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def save_npz_with_meta(path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """One .npz file: the arrays plus JSON metadata (with a digest of each array)."""
    if META_KEY in arrays:
        raise ValueError(f"array name {META_KEY!r} is reserved")
    meta = dict(meta, digests={k: array_digest(v) for k, v in arrays.items()})
    buffer = io.BytesIO()
    np.savez(buffer, **{META_KEY: np.array(json.dumps(meta))}, **arrays)
    return atomic_write_bytes(path, buffer.getvalue())


def load_npz_with_meta(path: str | Path, what: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a file written by save_npz_with_meta; never unpickles. ValueError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            contents = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise ValueError(f"{what} file {path} is corrupt or truncated ({type(err).__name__}: {err})") from err
    if META_KEY not in contents:
        raise ValueError(f"{what} file {path} has no metadata entry {META_KEY!r}: not a {what} file")
    try:
        meta = json.loads(str(contents.pop(META_KEY)))
    except json.JSONDecodeError as err:
        raise ValueError(f"{what} file {path}: metadata is not valid JSON ({err})") from err
    digests = meta.get("digests", {})
    missing = sorted(set(digests) - set(contents))
    if missing:
        raise ValueError(f"{what} file {path}: arrays {missing} are missing")
    for name, digest in digests.items():
        if array_digest(contents[name]) != digest:
            raise ValueError(f"{what} file {path}: array {name!r} does not match its checksum (corrupt)")
    return meta, contents
