"""Scripted controllers on simple_spread's observation of one agent:
[own velocity (2), own position (2), landmark positions relative to it (2 N), other agents
relative (2 (N - 1)), communication (2 (N - 1))]; Discrete(5) actions: 0 none, 1 left,
2 right, 3 down, 4 up."""

from __future__ import annotations

from typing import Any

import numpy as np

NONE, LEFT, RIGHT, DOWN, UP = range(5)
STOPPING = 0.4  # distance a velocity v still carries the agent: v * dt / damping = v * 0.1 / 0.25
DEADBAND = 0.05


def landmark_offset(obs: np.ndarray, k: int) -> np.ndarray:
    """[..., 2]: landmark k's position relative to the agent."""
    return np.asarray(obs)[..., 4 + 2 * k : 6 + 2 * k]


def thrust_towards(offset: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """[...] Discrete actions that steer towards `offset` [..., 2], braking for the current velocity."""
    aim = offset - STOPPING * velocity
    horizontal = np.abs(aim[..., 0]) >= np.abs(aim[..., 1])
    action = np.where(horizontal, np.where(aim[..., 0] > 0, RIGHT, LEFT), np.where(aim[..., 1] > 0, UP, DOWN))
    return np.where(np.abs(aim).max(axis=-1) < DEADBAND, NONE, action).astype(np.int64)


class ToLandmark:
    """Policy: drive to landmark k (batched over [..., D] observations); saveable by name."""

    batched = True

    def __init__(self, k: int) -> None:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"ToLandmark: k={k!r} must be a landmark index >= 0")
        self.k = int(k)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.shape[-1] < 6 + 2 * self.k:
            raise ValueError(f"ToLandmark({self.k}): an observation of {obs.shape[-1]} values has no landmark {self.k}")
        return thrust_towards(landmark_offset(obs, self.k), obs[..., 0:2])

    def to_spec(self) -> dict[str, Any]:
        return {"type": "scripted", "path": f"{__name__}:ToLandmark", "kwargs": {"k": self.k}}


class AtLandmark:
    """Predicate: the agent is within `radius` of landmark k (a termination for ToLandmark)."""

    batched = True

    def __init__(self, k: int, radius: float = 0.1) -> None:
        self.k, self.radius = int(k), float(radius)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.linalg.norm(landmark_offset(obs, self.k), axis=-1) < self.radius

    def to_spec(self) -> dict[str, Any]:
        return {"type": "scripted", "path": f"{__name__}:AtLandmark", "kwargs": {"k": self.k, "radius": self.radius}}
