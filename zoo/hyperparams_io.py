"""Reading zoo hyperparameter yaml: one top-level key per env id, zoo-only keys split off."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml


def load_hyperparams(name: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The mapping under `env_id` in zoo/hyperparams/<name>.yml (or in `path`)."""
    if path is None:
        text = resources.files("zoo").joinpath("hyperparams", f"{name}.yml").read_text()
        source = f"zoo/hyperparams/{name}.yml"
    else:
        text, source = Path(path).read_text(), str(path)
    data = yaml.safe_load(text)
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(f"{source}: no entry for env id {env_id!r} (found: {list(data or {})})")
    return dict(data[env_id])
