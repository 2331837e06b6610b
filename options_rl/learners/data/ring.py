"""Ring-buffer helpers shared by the replay buffers: rows of stacked buffers in one take, and
checkpoint state (the filled rows, the write position) with shape checks on restore."""

from __future__ import annotations

from typing import Any

import numpy as np


def stacked_rows(storage: dict[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
    """G stacked buffers' rows at their slots indices [G, M], from storage {name: [G, capacity,
    ...]} (views are fine), one flat take per array: {name: [G, M, ...]}."""
    g, m = indices.shape
    capacity = next(iter(storage.values())).shape[1]
    rows = (indices + capacity * np.arange(g)[:, None]).ravel()
    return {
        key: array.reshape((g * capacity,) + array.shape[2:]).take(rows, axis=0).reshape((g, m) + array.shape[2:])
        for key, array in storage.items()
    }


def ring_state(buffer: Any, keys: tuple[str, ...], n: int) -> dict[str, np.ndarray]:
    """The first n rows of each named array of a ring buffer, plus its write position and fill."""
    return {**{key: getattr(buffer, key)[:n] for key in keys}, "pos_full": np.array([buffer.pos, int(buffer.full)])}


def ring_restore(buffer: Any, keys: tuple[str, ...], state: dict[str, np.ndarray], capacity: int, what: str) -> None:
    """Inverse of ring_state; every array's shape is checked before anything is written."""
    if "pos_full" not in state:
        raise ValueError(f"{what} checkpoint: 'pos_full' is missing")
    pos, full = int(state["pos_full"][0]), bool(state["pos_full"][1])
    if not 0 <= pos < max(capacity, 1) + (0 if full else 1):
        raise ValueError(f"{what} checkpoint: position {pos} is outside a buffer of {capacity}")
    n = capacity if full else pos
    for key in keys:
        if key not in state:
            raise ValueError(f"{what} checkpoint: array {key!r} is missing")
        expected = (n,) + getattr(buffer, key).shape[1:]
        if state[key].shape != expected:
            raise ValueError(f"{what} checkpoint: {key} has shape {state[key].shape}, expected {expected}")
    for key in keys:
        getattr(buffer, key)[:n] = state[key]
    buffer.pos, buffer.full = pos, full
