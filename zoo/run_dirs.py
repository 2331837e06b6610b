"""Run folders in rl-baselines3-zoo's layout: logs/<what>/<env>_<n>/ with config.yml and command.txt."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path
from typing import Any

import yaml


def next_run_dir(log_root: str | Path, what: str, env_id: str) -> Path:
    """Create and return logs/<what>/<env_id>_<n>/ with n one more than the largest present."""
    parent = Path(log_root) / what
    parent.mkdir(parents=True, exist_ok=True)
    pattern = re.compile(rf"^{re.escape(env_id)}_(\d+)$")
    taken = [int(m.group(1)) for p in parent.iterdir() if (m := pattern.match(p.name))]
    run_dir = parent / f"{env_id}_{max(taken, default=0) + 1}"
    run_dir.mkdir()
    return run_dir


def write_run_metadata(run_dir: Path, config: dict[str, Any], argv: list[str] | None = None) -> None:
    """Write config.yml (what the run used) and command.txt (how to run it again)."""
    argv = sys.argv if argv is None else argv
    (run_dir / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    (run_dir / "command.txt").write_text(" ".join(shlex.quote(a) for a in ["python", "-m", *_module_argv(argv)]) + "\n")


def _module_argv(argv: list[str]) -> list[str]:
    """Turn sys.argv of `python -m zoo.x ...` (argv[0] is the file path) back into `zoo.x ...`."""
    if not argv:
        return []
    first = Path(argv[0])
    if first.suffix == ".py" and first.parent.name == "zoo":
        return [f"zoo.{first.stem}", *argv[1:]]
    return list(argv)
