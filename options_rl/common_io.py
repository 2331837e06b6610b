"""Safe file helpers: atomic writes, and npz + JSON containers that load without unpickling."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import threading
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

META_KEY = "__meta__"
TEMP_SUFFIX = ".tmp"
_umask_lock = threading.Lock()


def _file_mode() -> int:
    """The mode `open()` would give a new file: 0o666 less the process umask."""
    with _umask_lock:
        umask = os.umask(0)
        os.umask(umask)
    return 0o666 & ~umask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` via a temp file in the same folder and an atomic rename; the file
    gets the permissions the umask gives (as `open()` would), not mkstemp's private 0600."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    except OSError as err:  # name the file that could not be written, not the temp file
        raise type(err)(err.errno, err.strerror, str(path)) from err
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def remove_stale_temp_files(folder: str | Path) -> list[Path]:
    """Delete the temp files that an atomic write killed half-way left in `folder`; returns them.
    Call it only while holding the folder (no other writer can be mid-write)."""
    stale = [p for p in Path(folder).glob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def file_digest(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_json(path: str | Path, what: str = "JSON file") -> Any:
    """The JSON value in `path`; ValueError naming the file where it is not valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: a {what} that is not valid JSON ({err})") from None


def read_npz(path: str | Path, what: str = "npz file") -> dict[str, np.ndarray]:
    """The arrays of an .npz file (never unpickled); ValueError naming the file where it is not a
    readable npz (truncated, not a zip, an array that does not parse)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {key: npz[key] for key in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise ValueError(f"{path}: a {what} that cannot be read ({type(err).__name__}: {err})") from None


def save_figure(fig: Any, path: str | Path, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (rendered in memory, then written and renamed)."""
    path = Path(path)
    buffer = io.BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", **savefig_kwargs)
    return atomic_write_bytes(path, buffer.getvalue())


def array_digest(array: np.ndarray) -> str:
    a = np.ascontiguousarray(array)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def meta_digest(meta: dict[str, Any]) -> str:
    """sha256 of the metadata's canonical JSON (without its own digest entry)."""
    body = {k: v for k, v in meta.items() if k != "meta_digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def save_npz_with_meta(
    path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray], compress: bool = False
) -> Path:
    """One .npz file: the arrays plus JSON metadata (with a digest of each array, and of the
    metadata itself); `compress` deflates the arrays."""
    if META_KEY in arrays:
        raise ValueError(f"array name {META_KEY!r} is reserved")
    meta = dict(meta, digests={k: array_digest(v) for k, v in arrays.items()})
    meta["meta_digest"] = meta_digest(meta)
    buffer = io.BytesIO()
    entries = {META_KEY: np.array(json.dumps(meta)), **arrays}
    # An .npz is a zip of .npy files; written here so that compression can use deflate level 1
    # (np.savez_compressed's level 6 costs 3x the time for a 7% smaller file).
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buffer, "w", compression=method, compresslevel=1 if compress else None) as archive:
        for name, value in entries.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return atomic_write_bytes(path, buffer.getvalue())


def load_npz_with_meta(path: str | Path, what: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a file written by save_npz_with_meta; never unpickles. ValueError names what is wrong."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{what} file {path} is a directory; give the file inside it")
    if not path.is_file():
        raise FileNotFoundError(f"{what} file {path} does not exist")
    with open(path, "rb") as f:
        if f.read(2) != b"PK":
            raise ValueError(f"{what} file {path} is not an .npz archive (no zip header)")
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
    if not isinstance(meta, dict):
        raise ValueError(f"{what} file {path}: metadata is not a JSON object")
    if "meta_digest" not in meta:
        raise ValueError(f"{what} file {path}: metadata has no checksum (written by an older version; write it again)")
    if meta["meta_digest"] != meta_digest(meta):
        raise ValueError(f"{what} file {path}: metadata does not match its checksum (corrupt or edited)")
    digests = meta.get("digests", {})
    missing = sorted(set(digests) - set(contents))
    if missing:
        raise ValueError(f"{what} file {path}: arrays {missing} are missing")
    for name, digest in digests.items():
        if array_digest(contents[name]) != digest:
            raise ValueError(f"{what} file {path}: array {name!r} does not match its checksum (corrupt)")
    return meta, contents
