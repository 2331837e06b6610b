"""Dietterich's taxi (Gymnasium's `Taxi-v4`) with navigation options, the task of MAXQ (2000)
and of many options papers since.

The observation is Gymnasium's Discrete(500) state, decoded by the options as the env encodes
it: ((taxi row * 5 + taxi column) * 5 + passenger location) * 4 + destination. The options:

- `to_<landmark>` (R, G, Y, B) drives the shortest path to that landmark (the walls are the
  env's fixed map) and ends there; it may start anywhere but there;
- `pickup` and `dropoff` are the primitive actions as one-step options.

Actions: 0 south, 1 north, 2 east, 3 west, 4 pickup, 5 dropoff.
"""

from __future__ import annotations

from collections import deque
from functools import cache

import gymnasium as gym
import numpy as np

from options_rl.options import Option

ENV_ID = "Taxi-v4"
MAP = ("+---------+", "|R: | : :G|", "| : | : : |", "| : : : : |", "| | : | : |", "|Y| : |B: |", "+---------+")
LANDMARKS = {"R": (0, 0), "G": (0, 4), "Y": (4, 0), "B": (4, 3)}
MOVES = {0: (1, 0), 1: (-1, 0), 2: (0, 1), 3: (0, -1)}  # action -> (d row, d column)
PICKUP, DROPOFF = 4, 5


def make_env(**kwargs) -> gym.Env:
    """Gymnasium's taxi (Discrete(500) observations, 200 steps)."""
    return gym.make(ENV_ID, **kwargs)


def decode(state: int) -> tuple[int, int, int, int]:
    """(taxi row, taxi column, passenger location, destination) of a state."""
    state = int(state)
    return state // 100, (state // 20) % 5, (state // 4) % 5, state % 4


def can_move(row: int, col: int, action: int) -> bool:
    """Whether the taxi at (row, col) may move by `action` (the grid's edges and the map's walls)."""
    d_row, d_col = MOVES[action]
    new_row, new_col = row + d_row, col + d_col
    if not (0 <= new_row < 5 and 0 <= new_col < 5):
        return False
    if d_col:  # east or west: a ':' between the two cells lets the taxi through
        return MAP[1 + row][2 * min(col, new_col) + 2] == ":"
    return True


@cache
def _distances(target: tuple[int, int]) -> np.ndarray:
    """[5, 5] moves from every cell to `target`."""
    dist = np.full((5, 5), 10**6, dtype=np.int64)
    dist[target] = 0
    queue = deque([target])
    while queue:
        row, col = queue.popleft()
        for action, (d_row, d_col) in MOVES.items():
            # moves are symmetric: (row, col) -> neighbour is allowed iff the reverse is
            if can_move(row, col, action) and dist[row + d_row, col + d_col] > dist[row, col] + 1:
                dist[row + d_row, col + d_col] = dist[row, col] + 1
                queue.append((row + d_row, col + d_col))
    return dist


def landmark_option(name: str, max_steps: int = 12) -> Option:
    """Drive to landmark `name` along a shortest path."""
    target = LANDMARKS[name]

    def policy(state: int) -> int:
        row, col, _, _ = decode(state)
        dist = _distances(target)
        allowed = [a for a in MOVES if can_move(row, col, a)]
        return min(allowed, key=lambda a: dist[row + MOVES[a][0], col + MOVES[a][1]])

    def there(state: int) -> bool:
        return decode(state)[:2] == target

    def elsewhere(state: int) -> bool:
        return not there(state)

    return Option(policy, name=f"to_{name}", max_steps=max_steps, termination=there, initiation=elsewhere)


def options() -> list[Option]:
    """The four landmark options, then pickup and dropoff."""
    return [
        *(landmark_option(name) for name in LANDMARKS),
        Option(lambda state: PICKUP, name="pickup", max_steps=1),
        Option(lambda state: DROPOFF, name="dropoff", max_steps=1),
    ]
