"""StepRecorder: a pass-through for the batched protocol that keeps every primitive step."""

from __future__ import annotations

from typing import Any

import numpy as np


class StepRecorder:
    """Wraps a batched env; `steps` holds (obs, reward, info) of each primitive step since the
    last `drain()`. Used to log or plot what happens inside options."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.steps: list[tuple[np.ndarray, np.ndarray, dict[str, Any]]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, **kwargs: Any) -> np.ndarray:
        self.steps.clear()
        return self.env.reset(**kwargs)

    def step(self, actions: np.ndarray, **kwargs: Any):
        """The env's step (kwargs, such as `active`, passed on), recorded."""
        obs, reward, terminated, truncated, info = self.env.step(actions, **kwargs)
        self.steps.append((obs, reward, info))
        return obs, reward, terminated, truncated, info

    def drain(self) -> list[tuple[np.ndarray, np.ndarray, dict[str, Any]]]:
        out, self.steps = self.steps, []
        return out
