"""A plain-numpy reference of the multi-rover maths, written independently of the numba kernels."""

from __future__ import annotations

import numpy as np

from options_rl.envs.multi_rover.config import RoverConfig


def reference_move(config: RoverConfig, pos: np.ndarray, heading: np.ndarray, actions: np.ndarray):
    heading = heading + actions[..., 1] * config.max_turn
    heading = np.arctan2(np.sin(heading), np.cos(heading))
    step = actions[..., 0] * config.max_speed
    pos = pos + step[..., None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    bound = np.array([config.world_width / 2, config.world_height / 2])
    return np.clip(pos, -bound, bound), heading


def reference_observations(
    config: RoverConfig, pos: np.ndarray, heading: np.ndarray, progress: np.ndarray, t: int
) -> np.ndarray:
    """[B, N, D] observations via angles (arctan2) rather than the kernel's sign tests."""
    B, N = heading.shape
    K = config.n_poi_types
    poi = np.asarray(config.poi_positions)
    poi_type = np.asarray(config.poi_types)
    objects = np.concatenate([np.broadcast_to(poi, (B, len(poi), 2)), pos], axis=1)  # [B, P+N, 2]
    kinds = np.concatenate([poi_type, np.full(N, K)])
    rel = objects[:, None, :, :] - pos[:, :, None, :]  # [B, N, P+N, 2]
    angle = np.arctan2(rel[..., 1], rel[..., 0]) - heading[..., None]
    angle = np.mod(angle, 2 * np.pi)  # 0 = straight ahead, counter-clockwise = left
    # quadrant: front-left [0, pi/2], rear-left (pi/2, pi], rear-right (pi, 3pi/2), front-right [3pi/2, 2pi)
    quadrant = np.select([angle <= np.pi / 2, angle <= np.pi, angle < 3 * np.pi / 2], [1, 2, 3], default=0)
    dist = np.maximum(np.linalg.norm(rel, axis=-1), 1.0)
    self_mask = np.zeros((N, len(poi) + N), dtype=bool)
    self_mask[np.arange(N), len(poi) + np.arange(N)] = True
    obs = np.zeros((B, N, config.obs_dim))
    for slot_kind in range(K + 1):
        for q in range(4):
            member = (kinds == slot_kind) & (quadrant == q) & ~self_mask
            if config.sensor_model == "closest":
                value = np.where(member, 1.0 / dist, 0.0).max(axis=-1)
            else:
                value = np.where(member, 1.0 / dist**2, 0.0).sum(axis=-1)
            obs[:, :, 4 * slot_kind + q] = value
    base = 4 * (K + 1)
    for b in range(B):
        if progress[b] < len(config.sequence):
            obs[b, :, base + config.sequence[progress[b]]] = 1.0
    if config.time_feature:
        obs[:, :, base + K] = (config.max_cycles - t) / config.max_cycles
    return obs
