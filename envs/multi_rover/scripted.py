"""Scripted controllers that use the true state: for checks of the domain and skill bounds."""

from __future__ import annotations

import numpy as np

from envs.multi_rover.config import RoverConfig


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


def split_schedule_types(config: RoverConfig, progress: np.ndarray) -> np.ndarray:
    """Target type per rover [B, N] for the 4 + 4 split: group A does type 0 then 2, group B 1 then 3.

    Each group reacts to the sequence: A heads for type 0 until it is observed, then type 2;
    B waits at type 1 until it is observed, then heads for type 3.
    """
    n = config.n_rovers
    group_a = np.arange(n) < n // 2
    a_type = np.where(progress >= 1, 2, 0)[:, None]
    b_type = np.where(progress >= 2, 3, 1)[:, None]
    return np.where(group_a[None, :], a_type, b_type)


def together_schedule_types(config: RoverConfig, progress: np.ndarray) -> np.ndarray:
    """Target type per rover [B, N]: every rover heads for the next type needed."""
    seq = np.asarray(config.sequence + (config.sequence[-1],))
    return np.repeat(seq[np.minimum(progress, len(config.sequence))][:, None], config.n_rovers, axis=1)
