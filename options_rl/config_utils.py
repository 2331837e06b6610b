"""Building frozen dataclass configs from plain mappings (yaml), with errors that name the key."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar, cast

T = TypeVar("T")


def dataclass_from_dict(cls: type[T], data: dict[str, Any], label: str | None = None) -> T:
    """cls(**data); ValueError naming any key that is not one of cls's fields."""
    label = label or cls.__name__
    if not isinstance(data, dict):
        raise ValueError(f"{label}: expected a mapping, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(cast(Any, cls))}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{label}: unknown keys {unknown} (known: {sorted(known)})")
    return cls(**data)
