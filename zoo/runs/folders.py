"""Run folders in rl-baselines3-zoo's layout: logs/<what>/<env>_<n>/ with config.yml and
command.txt; claimed atomically, and locked while a process writes to them."""

from __future__ import annotations

import fcntl
import os
import re
import shlex
import sys
from pathlib import Path
from typing import Any

import yaml

from options_rl.common_io import atomic_write_text

LOCK_NAME = ".lock"


def next_run_dir(log_root: str | Path, what: str, env_id: str) -> Path:
    """Create and return logs/<what>/<env_id>_<n>/, n one more than the largest present; two
    processes starting together get different folders (mkdir is the atomic claim)."""
    parent = Path(log_root) / what
    parent.mkdir(parents=True, exist_ok=True)
    pattern = re.compile(rf"^{re.escape(env_id)}_(\d+)$")
    n = max((int(m.group(1)) for p in parent.iterdir() if (m := pattern.match(p.name))), default=0) + 1
    while True:
        run_dir = parent / f"{env_id}_{n}"
        try:
            run_dir.mkdir()
            return run_dir
        except FileExistsError:
            n += 1


class RunLock:
    """An exclusive advisory lock on a run folder (flock on <run>/.lock), held while writing."""

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        path = self.run_dir / LOCK_NAME
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "another process"
                os.close(fd)
                raise ValueError(f"run folder {self.run_dir} is in use by {holder}; wait for it to end") from None
            try:  # the holder before us removes the file as it lets go: then lock the new one
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()}".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Let go, removing the lock file first (so a finished run folder keeps no .lock)."""
        if self._fd is not None:
            try:
                (self.run_dir / LOCK_NAME).unlink(missing_ok=True)
            except OSError:  # a folder made read-only meanwhile: the error that stopped the run is the one to see
                pass
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def write_run_metadata(run_dir: Path, config: dict[str, Any], argv: list[str] | None = None) -> None:
    """Write config.yml (what the run used), command.txt (how to run it again) and
    provenance.json (the commit, machine and library versions: runs/provenance.py)."""
    from options_rl.zoo.runs.provenance import write_provenance

    argv = sys.argv if argv is None else argv
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(config, sort_keys=False))
    atomic_write_text(run_dir / "command.txt", command_line(argv) + "\n")
    write_provenance(run_dir)


def command_line(argv: list[str]) -> str:
    """The command that `argv` (sys.argv of a zoo command) runs, as `options-rl CMD ...`."""
    return " ".join(shlex.quote(a) for a in _command_argv(argv))


def _command_argv(argv: list[str]) -> list[str]:
    """sys.argv of `options-rl train ...` or `python -m options_rl.zoo.train ...` (argv[0] the file path) as
    ["options-rl", "train", ...]; any other argv as ["python", "-m", *argv]."""
    if not argv:
        return []
    first = Path(argv[0])
    if first.suffix == ".py" and first.parent.name == "zoo":
        return ["options-rl", first.stem.replace("_", "-"), *argv[1:]]
    return ["python", "-m", *argv]
