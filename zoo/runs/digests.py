"""A run bound to its inputs: the sha256 of each skill library file and of a user's env module.

`config.yml` and every checkpoint record them when the run starts; resuming, watching or
explaining the run refuses files that are not the ones it was trained with, naming the file and
both digests (a library swapped for another of the same option names would otherwise train on,
or be watched, without a word).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from options_rl.common_io import file_digest
from options_rl.zoo.domains.registry import parse_skills
from options_rl.zoo.runs.trust import resolve_env_factory

DIGESTS_KEY = "inputs_sha256"


def input_digests(skills: Any, env_id: str) -> dict[str, str]:
    """{absolute file path: sha256} of a run's inputs: every library of `skills` (one path, or
    "group=path,..."), and for a 'module:factory' env outside options_rl the source file of the
    module that defines the factory."""
    per_group = parse_skills(skills)
    paths = [Path(skills)] if per_group is None else [Path(p) for p in per_group.values()]
    out = {str(p.resolve()): file_digest(p) for p in paths}
    if ":" in env_id:
        factory = resolve_env_factory(env_id)  # the gate first: only a registered factory's module is read
        module = sys.modules.get(getattr(factory, "__module__", ""))
        source = getattr(module, "__file__", None)
        if source is not None and not env_id.startswith("options_rl"):
            out[str(Path(source).resolve())] = file_digest(source)
    return out


def check_input_digests(recorded: Any, current: dict[str, str], where: str) -> None:
    """Refuse inputs whose digests differ from those `where` (a file) recorded; a record from
    before runs recorded digests (None) is accepted as it is."""
    if recorded is None:
        return
    if not isinstance(recorded, dict):
        raise ValueError(f"{where}: {DIGESTS_KEY} is not a mapping of files to sha256 digests")
    for path, digest in recorded.items():
        if path not in current:
            raise ValueError(f"{where} records an input {path} that this run no longer reads")
        if current[path] != digest:
            raise ValueError(
                f"{path} has changed since {where} was written: sha256 {current[path]} now, {digest} then; "
                "restore the file the run was trained with, or start a new run with this one"
            )
