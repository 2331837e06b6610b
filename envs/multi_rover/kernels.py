"""Fused numba kernels: the one implementation of the multi-rover dynamics and sensors.

Every face of the domain (batched core, PettingZoo env) calls these; `tests/reference_rover.py`
holds a plain-numpy version of the same maths that the tests compare against.

Quadrants are taken relative to a rover's heading h = (cos, sin) from the signs of
fwd = v . h and left = h x v for the vector v from the rover to the object:
0 front-right (fwd >= 0, left < 0), 1 front-left (fwd >= 0, left >= 0),
2 rear-left (fwd < 0, left >= 0), 3 rear-right (fwd < 0, left < 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, fastmath=False)
def move_rovers(pos, heading, heading_cos, heading_sin, actions, max_speed, max_turn, half_w, half_h):
    """Turn, then move, then clip at the walls.

    Mutates pos [B, N, 2], heading [B, N] and its cosine and sine (kept for the sensors).
    """
    n_envs, n_rovers = heading.shape
    for b in range(n_envs):
        for i in range(n_rovers):
            h = heading[b, i] + actions[b, i, 1] * max_turn
            h -= TWO_PI * math.floor((h + math.pi) / TWO_PI)  # wrap to [-pi, pi)
            heading[b, i] = h
            c = math.cos(h)
            s = math.sin(h)
            heading_cos[b, i] = c
            heading_sin[b, i] = s
            speed = actions[b, i, 0] * max_speed
            x = pos[b, i, 0] + speed * c
            y = pos[b, i, 1] + speed * s
            pos[b, i, 0] = min(max(x, -half_w), half_w)
            pos[b, i, 1] = min(max(y, -half_h), half_h)


@njit(cache=True)
def observe_pois(pos, poi_pos, radius, coupling, observed):
    """observed[b, p] = at least `coupling` rovers within `radius` (inclusive) of POI p now."""
    n_envs, n_rovers = pos.shape[0], pos.shape[1]
    r2 = radius * radius
    for b in range(n_envs):
        for p in range(poi_pos.shape[0]):
            count = 0
            for i in range(n_rovers):
                dx = pos[b, i, 0] - poi_pos[p, 0]
                dy = pos[b, i, 1] - poi_pos[p, 1]
                if dx * dx + dy * dy <= r2:
                    count += 1
            observed[b, p] = count >= coupling


@njit(cache=True)
def advance_sequence(observed, poi_type, sequence, progress, advanced):
    """Advance progress[b] by at most one when a POI of the next needed type is observed."""
    n_seq = sequence.shape[0]
    for b in range(observed.shape[0]):
        advanced[b] = False
        if progress[b] >= n_seq:
            continue
        need = sequence[progress[b]]
        for p in range(observed.shape[1]):
            if observed[b, p] and poi_type[p] == need:
                progress[b] += 1
                advanced[b] = True
                break


@njit(cache=True, inline="always")
def _quadrant(dx, dy, hx, hy):
    # Branch-free (object directions are random, so branches would mispredict):
    # behind = fwd < 0, on_left = left >= 0; quadrant = 2 * behind + (behind xor on_left).
    behind = np.int64(dx * hx + dy * hy < 0.0)
    on_left = np.int64(hx * dy - hy * dx >= 0.0)
    return 2 * behind + (behind ^ on_left)


@njit(cache=True, inline="always")
def _accumulate(acc, slot, d2, density):
    """density: add 1/max(d, 1)^2; closest: keep the smallest max(d^2, 1)."""
    d2 = max(d2, 1.0)
    if density:
        acc[slot] += 1.0 / d2
    else:
        acc[slot] = min(acc[slot], d2)


@njit(cache=True)
def build_observations(
    pos, heading_cos, heading_sin, poi_pos, poi_type, n_types, progress, sequence, density, time_value, with_time, obs
):
    """Fill obs [B, N, D] (zeroed on entry) with quadrant sensors, next-type one-hot and time.

    Layout: [type 0 quadrants 0-3, ..., type K-1 quadrants, rover quadrants, one-hot(K), time?].
    Sensor per quadrant: `closest` = max over objects of 1/max(d, 1); `density` = sum of
    1/max(d, 1)^2; 0 when the quadrant is empty. `closest` keeps the smallest squared
    distance per quadrant and takes one square root at the end: max(1/d) = 1/min(d).
    """
    n_envs, n_rovers = heading_cos.shape
    n_slots = 4 * (n_types + 1)
    rover_base = 4 * n_types
    onehot_base = n_slots
    n_seq = sequence.shape[0]
    acc = np.empty(n_slots)
    for b in range(n_envs):
        for i in range(n_rovers):
            hx = heading_cos[b, i]
            hy = heading_sin[b, i]
            px = pos[b, i, 0]
            py = pos[b, i, 1]
            acc[:] = 0.0 if density else np.inf
            for p in range(poi_pos.shape[0]):
                dx = poi_pos[p, 0] - px
                dy = poi_pos[p, 1] - py
                _accumulate(acc, 4 * poi_type[p] + _quadrant(dx, dy, hx, hy), dx * dx + dy * dy, density)
            for j in range(n_rovers):
                if j == i:
                    continue
                dx = pos[b, j, 0] - px
                dy = pos[b, j, 1] - py
                _accumulate(acc, rover_base + _quadrant(dx, dy, hx, hy), dx * dx + dy * dy, density)
            for slot in range(n_slots):
                # An empty quadrant keeps inf: 1 / sqrt(inf) = 0, with no branch.
                obs[b, i, slot] = acc[slot] if density else 1.0 / math.sqrt(acc[slot])
            if progress[b] < n_seq:
                obs[b, i, onehot_base + sequence[progress[b]]] = 1.0
            if with_time:
                obs[b, i, onehot_base + n_types] = time_value


@njit(cache=True)
def within_radius(pos, poi_pos, radius_sq, out):
    """out[b, i] = whether rover i of env b (pos [B, N, 2]) is within the radius (squared:
    radius_sq) of some POI in poi_pos [P, 2]."""
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            inside = False
            for p in range(poi_pos.shape[0]):
                dx = pos[b, i, 0] - poi_pos[p, 0]
                dy = pos[b, i, 1] - poi_pos[p, 1]
                if dx * dx + dy * dy <= radius_sq:
                    inside = True
                    break
            out[b, i] = inside


def warm_up() -> None:
    """Compile (or load from cache) every kernel on tiny inputs."""
    pos = np.zeros((1, 2, 2))
    heading = np.zeros((1, 2))
    poi = np.zeros((1, 2))
    types = np.zeros(1, dtype=np.int64)
    seq = np.zeros(1, dtype=np.int64)
    progress = np.zeros(1, dtype=np.int64)
    observed = np.zeros((1, 1), dtype=np.bool_)
    move_rovers(pos, heading, np.ones((1, 2)), heading.copy(), np.zeros((1, 2, 2)), 0.5, 0.5, 1.0, 1.0)
    observe_pois(pos, poi, 1.0, 1, observed)
    advance_sequence(observed, types, seq, progress, np.zeros(1, dtype=np.bool_))
    within_radius(pos, poi, 1.0, np.zeros((1, 2), dtype=np.bool_))
    build_observations(
        pos,
        np.ones((1, 2)),
        heading,
        poi,
        types,
        1,
        progress,
        seq,
        False,
        0.0,
        False,
        np.zeros((1, 2, 9), dtype=np.float32),
    )
