"""The domain's knowledge about its skills: the per-type reward (thesis eq. 8), training starts,
and the sensor test for "arrived at a POI of this type"."""

from __future__ import annotations

import numpy as np

from options_rl.envs.multi_rover import kernels, scripted
from options_rl.envs.multi_rover.config import N_QUADRANTS, RoverConfig


def within_radius_of_type(config: RoverConfig, positions: np.ndarray, kind: int) -> np.ndarray:
    """[..., N] bool: each rover (positions [..., N, 2]) is within obs_radius of some POI of
    type `kind` (the numba kernel)."""
    poi = np.asarray(config.poi_positions, dtype=np.float64)[np.asarray(config.poi_types) == kind]
    flat = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, positions.shape[-2], 2)
    out = np.empty(flat.shape[:2], dtype=bool)
    kernels.within_radius(flat, np.ascontiguousarray(poi), float(config.obs_radius) ** 2, out)
    return out.reshape(positions.shape[:-1])


def within_each_poi(config: RoverConfig, positions: np.ndarray) -> np.ndarray:
    """[..., N, P] bool: each rover (positions [..., N, 2]) within obs_radius of each POI."""
    poi = np.asarray(config.poi_positions, dtype=np.float64)
    return ((positions[..., None, :] - poi) ** 2).sum(-1) <= config.obs_radius**2


def type_reward(config: RoverConfig, positions: np.ndarray, kind: int) -> np.ndarray:
    """Thesis eq. 8, normalised: the fraction [B] of rovers within the radius of a POI of `kind`."""
    return within_radius_of_type(config, positions, kind).mean(axis=-1)


def nearest_poi_of_kind(config: RoverConfig, positions: np.ndarray, kind: int) -> np.ndarray:
    """Position [..., N, 2] of the POI of type `kind` nearest each rover at positions [..., N, 2]
    (the first of equally near ones; `scripted.nearest_poi_of_type` with one type for all)."""
    if kind not in config.poi_types:
        raise ValueError(f"nearest_poi_of_kind: the layout has no POI of type {kind}")
    return scripted.nearest_poi_of_type(config, positions, np.full(positions.shape[:-1], kind))


def nearest_poi_reward(config: RoverConfig, positions: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The fraction [B] of rovers (positions [B, N, 2]) within the radius of their own target
    POI (targets [B, N, 2]): eq. 8 with each rover held to one POI, the one nearest its start,
    so that a crowd leaving for a type goes to the same POI of it."""
    return (((positions - targets) ** 2).sum(-1) <= config.obs_radius**2).mean(axis=-1)


def n_crowded_starts(n_envs: int, crowded_fraction: float) -> int:
    """How many of `training_starts`' n_envs starts are crowded (they come last)."""
    return int(round(crowded_fraction * n_envs))


def training_starts(
    config: RoverConfig,
    kind: int,
    n_envs: int,
    rng: np.random.Generator,
    crowded_fraction: float = 0.5,
    crowd_spread: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Start states [E, N, 2], [E, N] for training the skill of type `kind`.

    The first (1 - crowded_fraction) envs place every rover uniformly over the whole world;
    the rest put the whole team in a crowd around one POI of another type (the hand-off the
    selector needs: leave a crowded POI for the next type). Headings are uniform.
    """
    n = config.n_rovers
    hw, hh = config.world_width / 2, config.world_height / 2
    positions = rng.uniform([-hw, -hh], [hw, hh], size=(n_envs, n, 2))
    n_crowded = n_crowded_starts(n_envs, crowded_fraction)
    poi = np.asarray(config.poi_positions)
    others = np.flatnonzero(np.asarray(config.poi_types) != kind)
    if n_crowded and len(others):
        spread = config.obs_radius if crowd_spread is None else crowd_spread
        centres = poi[rng.choice(others, size=n_crowded)]
        crowd = centres[:, None, :] + rng.uniform(-spread, spread, size=(n_crowded, n, 2))
        positions[n_envs - n_crowded :] = np.clip(crowd, [-hw, -hh], [hw, hh])
    headings = rng.uniform(-np.pi, np.pi, size=(n_envs, n))
    return positions, headings


def arrival_sensor(config: RoverConfig, kind: int) -> tuple[list[int], float]:
    """(sensor indices, threshold): max(obs[indices]) >= threshold iff the rover is within the
    radius of a POI of `kind` (exact for the `closest` sensor model with obs_radius >= 1)."""
    if config.sensor_model != "closest":
        raise ValueError(f"arrival_sensor needs sensor_model='closest', got {config.sensor_model!r}")
    start = N_QUADRANTS * kind
    return list(range(start, start + N_QUADRANTS)), 1.0 / max(config.obs_radius, 1.0)


def sequence_progress(config: RoverConfig, positions: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Replay the sequence over a trajectory with only `active` rovers counted.

    positions [T, B, N, 2]; active [..., B, N] bool (leading dims: counterfactuals).
    Returns the progress [..., B] reached at the end, with the core's rules (coupling at
    the same step, in order, at most one advance per step).
    """
    poi_type = np.asarray(config.poi_types)
    sequence = np.asarray(config.sequence)
    within = within_each_poi(config, positions)  # [T, B, N, P]
    counts = np.einsum("tbnp,...bn->...tbp", within.astype(np.int32), active.astype(np.int32))
    observed = counts >= config.coupling  # [..., T, B, P]
    progress = np.zeros(active.shape[:-1], dtype=np.int64)
    for t in range(positions.shape[0]):
        need = sequence[np.minimum(progress, len(sequence) - 1)]
        hit = (observed[..., t, :, :] & (poi_type == need[..., None])).any(-1)
        progress = progress + (hit & (progress < len(sequence)))
    return progress


def difference_rewards(config: RoverConfig, positions: np.ndarray) -> np.ndarray:
    """D_i = G(z) - G(z without rover i) [B, N] for a trajectory positions [T, B, N, 2]:
    the counterfactual removes rover i from every coupling count."""
    n = positions.shape[2]
    everyone = np.ones(positions.shape[1:3], dtype=bool)
    removed = np.repeat(everyone[None], n, axis=0)
    removed[np.arange(n), :, np.arange(n)] = False  # [N cf, B, N]
    g = sequence_progress(config, positions, everyone) / len(config.sequence)
    g_without = sequence_progress(config, positions, removed) / len(config.sequence)  # [N cf, B]
    return g[:, None] - g_without.T


def swept_observation(
    config: RoverConfig, reference: np.ndarray, next_type: int, rover_distance: np.ndarray, poi_distance: np.ndarray
) -> np.ndarray:
    """Observations [M, D] for decision-boundary plots (thesis Figs. 5-6).

    Start from `reference` [D]; the next type needed is `next_type` (one-hot); the nearest
    other rover and the nearest POI of that type are straight ahead (the front-left sensor,
    by the quadrant convention) at the given distances, so their sensors read 1/max(d, 1)
    and their other quadrants read 0. Everything else keeps the reference values.
    """
    if config.sensor_model != "closest":
        raise ValueError("swept_observation assumes sensor_model='closest'")
    m = len(rover_distance)
    obs = np.repeat(np.asarray(reference, dtype=np.float32)[None], m, axis=0)
    front_left = 1
    poi_slots = slice(N_QUADRANTS * next_type, N_QUADRANTS * (next_type + 1))
    rover_slots = slice(N_QUADRANTS * config.n_poi_types, N_QUADRANTS * (config.n_poi_types + 1))
    obs[:, poi_slots] = 0.0
    obs[:, poi_slots.start + front_left] = 1.0 / np.maximum(poi_distance, 1.0)
    obs[:, rover_slots] = 0.0
    obs[:, rover_slots.start + front_left] = 1.0 / np.maximum(rover_distance, 1.0)
    onehot = slice(config.n_sensors, config.n_sensors + config.n_poi_types)
    obs[:, onehot] = 0.0
    obs[:, config.n_sensors + next_type] = 1.0
    return obs
