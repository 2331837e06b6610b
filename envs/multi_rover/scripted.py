"""Scripted controllers that use the true state: for checks of the domain and skill bounds."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from options_rl.envs.multi_rover.config import RoverConfig


def nearest_poi_of_type(config: RoverConfig, positions: np.ndarray, target_types: np.ndarray) -> np.ndarray:
    """Position [..., 2] of the nearest POI of target_types[...] for each rover at positions [..., 2]."""
    poi_pos = np.asarray(config.poi_positions)
    poi_type = np.asarray(config.poi_types)
    dist = np.linalg.norm(positions[..., None, :] - poi_pos, axis=-1)  # [..., P]
    dist = np.where(poi_type == target_types[..., None], dist, np.inf)
    return poi_pos[np.argmin(dist, axis=-1)]


def drive_to(
    config: RoverConfig,
    positions: np.ndarray,
    headings: np.ndarray,
    targets: np.ndarray,
    stop_within: float | None = None,
) -> np.ndarray:
    """Actions [..., 2] that steer each rover to targets [..., 2] and stop it once within `stop_within`."""
    stop_within = 0.5 * config.obs_radius if stop_within is None else stop_within
    delta = targets - positions
    distance = np.linalg.norm(delta, axis=-1)
    bearing = np.arctan2(delta[..., 1], delta[..., 0]) - headings
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    turn = np.clip(bearing / config.max_turn, -1.0, 1.0)
    speed = np.clip(np.cos(bearing), 0.0, 1.0) * np.clip(distance / config.max_speed, 0.0, 1.0)
    speed = np.where(distance <= stop_within, 0.0, speed)
    return np.stack([speed, turn], axis=-1)


def drive_episode(config: RoverConfig, core: Any, schedule: Callable[[RoverConfig, np.ndarray], np.ndarray]) -> tuple:
    """Step a reset BatchedRoverCore for `max_cycles` steps, every rover driving (`drive_to`) to
    the nearest POI of the type schedule(config, progress [B]) -> [B, N] names; returns the last
    step's (reward [B], info)."""
    reward, info = np.zeros(core.n_envs), {}
    for _ in range(config.max_cycles):
        targets = nearest_poi_of_type(config, core.positions, schedule(config, core.progress))
        _, reward, *_, info = core.step(drive_to(config, core.positions, core.headings, targets))
    return reward, info


def split_groups(config: RoverConfig) -> np.ndarray:
    """Group index per rover [N] for the split team: n_rovers // coupling groups (at least one),
    sizes as equal as possible, consecutive rovers together (8 rovers, coupling 3: 4 + 4)."""
    n_groups = max(1, config.n_rovers // config.coupling)
    return np.arange(config.n_rovers) * n_groups // config.n_rovers


def split_schedule_types(config: RoverConfig, progress: np.ndarray) -> np.ndarray:
    """Target type per rover [B, N] for the split team: sequence step j belongs to group
    j mod G, and each group heads for the type of its first step not yet observed, so that the
    group of the next step waits there while the others go ahead to theirs (the default: group
    A does type 0 then 2, group B waits at type 1 until type 0 is observed, then type 3).
    A group with no step left stays at its last type."""
    groups = split_groups(config)
    n_groups = int(groups.max()) + 1
    sequence = np.asarray(config.sequence)
    steps = np.arange(len(sequence))
    progress = np.asarray(progress)
    out = np.empty((len(progress), config.n_rovers), dtype=np.int64)
    for g in range(n_groups):
        mine = steps[steps % n_groups == g]
        if len(mine) == 0:  # more groups than steps: this group idles with the first
            mine = steps[:1]
        # the first of the group's steps at or after the progress, else its last one
        pending = np.searchsorted(mine, progress)
        out[:, groups == g] = sequence[mine[np.minimum(pending, len(mine) - 1)]][:, None]
    return out


def together_schedule_types(config: RoverConfig, progress: np.ndarray) -> np.ndarray:
    """Target type per rover [B, N]: every rover heads for the next type needed."""
    seq = np.asarray(config.sequence + (config.sequence[-1],))
    return np.repeat(seq[np.minimum(progress, len(config.sequence))][:, None], config.n_rovers, axis=1)
