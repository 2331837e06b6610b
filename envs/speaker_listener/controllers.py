"""Scripted options of the two roles. The speaker's observation is the goal landmark's colour
[3] (0.15 everywhere but 0.65 in the landmark's own channel); the listener's is [own velocity
(2), the three landmarks relative to it (6), the word heard (3)], with Discrete(5) moves (0
none, 1 left, 2 right, 3 down, 4 up, as simple_spread's)."""

from __future__ import annotations

from typing import Any

import numpy as np

from options_rl.envs.particle_spread.controllers import thrust_towards

N_WORDS = N_LANDMARKS = 3
HEARD = slice(8, 11)  # the listener's word entries


def _index(k: Any, what: str, n: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < n:
        raise ValueError(f"{what}={k!r} must be an integer in [0, {n})")
    return int(k)


def landmark_offset(obs: np.ndarray, k: int) -> np.ndarray:
    """[..., 2]: landmark k's position relative to the listener."""
    return np.asarray(obs)[..., 2 + 2 * k : 4 + 2 * k]


class Say:
    """Speaker policy: say word w at every step (batched; saved by name)."""

    batched = True

    def __init__(self, word: int) -> None:
        self.word = _index(word, "Say: word", N_WORDS)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.full(np.shape(obs)[:-1], self.word, dtype=np.int64)

    def to_spec(self) -> dict[str, Any]:
        return {"type": "scripted", "path": f"{__name__}:Say", "kwargs": {"word": self.word}}


class GoTo:
    """Listener policy: drive to landmark k, braking for the current velocity (batched)."""

    batched = True

    def __init__(self, k: int) -> None:
        self.k = _index(k, "GoTo: k", N_LANDMARKS)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.shape[-1] != 11:
            raise ValueError(f"GoTo({self.k}): expected the listener's 11 observation values, got {obs.shape[-1]}")
        return thrust_towards(landmark_offset(obs, self.k), obs[..., 0:2])

    def to_spec(self) -> dict[str, Any]:
        return {"type": "scripted", "path": f"{__name__}:GoTo", "kwargs": {"k": self.k}}


def goal_of(speaker_obs: np.ndarray) -> np.ndarray:
    """[...] the goal landmark's index from the speaker's colour observation [..., 3]."""
    return np.asarray(speaker_obs).argmax(axis=-1)


def word_heard(listener_obs: np.ndarray) -> np.ndarray:
    """[...] the word the listener heard (-1 where it heard none yet)."""
    heard = np.asarray(listener_obs)[..., HEARD]
    return np.where(heard.max(axis=-1) > 0.5, heard.argmax(axis=-1), -1)
