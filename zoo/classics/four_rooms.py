"""MiniGrid's four rooms (`MiniGrid-FourRooms-v0`) with hallway options, as in Sutton, Precup and
Singh (1999).

The env is seen whole: `FullyObsWrapper` then `ImgObsWrapper` give a grid observation
[19, 19, 3] uint8 (object index, colour, state per cell; the agent's cell holds its direction),
and every option is a plain function of that grid. The hallways and the goal move with each
episode, so the options find them in the observation:

- `to_<hallway>` (north, south, west, east) walks the shortest path to that hallway; it may
  start in either room the hallway joins, but not in the hallway itself, and ends there;
- `to_goal` walks the shortest path to the goal; it may start where the goal is in one of the
  agent's rooms.

A hallway cell belongs to both rooms it joins. MiniGrid's actions: 0 turn left, 1 turn right,
2 forward; a direction 0 faces +x, 1 +y, 2 -x, 3 -y.
"""

from __future__ import annotations

from collections import deque
from functools import lru_cache

import gymnasium as gym
import numpy as np

from options_rl.options import Option

ENV_ID = "MiniGrid-FourRooms-v0"
SIZE = 19  # the grid's cells per side
MIDDLE = SIZE // 2  # the inner walls' coordinate
WALL, GOAL, AGENT = 2, 8, 10  # MiniGrid's object indices
TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))
HALLWAYS = ("north", "south", "west", "east")
# the rooms (column, row) = (x > MIDDLE, y > MIDDLE) each hallway joins
HALLWAY_ROOMS = {
    "north": ((0, 0), (1, 0)),
    "south": ((0, 1), (1, 1)),
    "west": ((0, 0), (0, 1)),
    "east": ((1, 0), (1, 1)),
}


def make_env(**kwargs) -> gym.Env:
    """The four rooms seen whole: observations [19, 19, 3] uint8 (needs the `classics` extra)."""
    from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper

    return ImgObsWrapper(FullyObsWrapper(gym.make(ENV_ID, **kwargs)))


def agent_of(grid: np.ndarray) -> tuple[int, int, int]:
    """(x, y, direction) of the agent in one grid observation [19, 19, 3]."""
    x, y = np.argwhere(grid[..., 0] == AGENT)[0]
    return int(x), int(y), int(grid[x, y, 2])


def goal_of(grid: np.ndarray) -> tuple[int, int]:
    """(x, y) of the goal (the agent's cell once it stands on the goal and hides it)."""
    found = np.argwhere(grid[..., 0] == GOAL)
    if len(found) == 0:
        return agent_of(grid)[:2]
    return int(found[0][0]), int(found[0][1])


def hallway_of(grid: np.ndarray, name: str) -> tuple[int, int]:
    """(x, y) of one hallway: the open cell of its inner-wall segment."""
    if name in ("north", "south"):
        ys = range(1, MIDDLE) if name == "north" else range(MIDDLE + 1, SIZE - 1)
        return next((MIDDLE, y) for y in ys if grid[MIDDLE, y, 0] != WALL)
    xs = range(1, MIDDLE) if name == "west" else range(MIDDLE + 1, SIZE - 1)
    return next((x, MIDDLE) for x in xs if grid[x, MIDDLE, 0] != WALL)


def rooms_of(x: int, y: int) -> set[tuple[int, int]]:
    """The rooms a cell is in: one, or the two a hallway joins."""
    columns = {0, 1} if x == MIDDLE else {int(x > MIDDLE)}
    rows = {0, 1} if y == MIDDLE else {int(y > MIDDLE)}
    return {(c, r) for c in columns for r in rows}


@lru_cache(maxsize=4096)
def _distances(walls: bytes, target: tuple[int, int]) -> np.ndarray:
    """[19, 19] steps from every cell to `target` (a large number where walls cut it off)."""
    blocked = np.frombuffer(walls, dtype=bool).reshape(SIZE, SIZE)
    dist = np.full((SIZE, SIZE), 10**6, dtype=np.int64)
    dist[target] = 0
    queue = deque([target])
    while queue:
        x, y = queue.popleft()
        for dx, dy in DIRECTIONS:
            nx, ny = x + dx, y + dy
            if not blocked[nx, ny] and dist[nx, ny] > dist[x, y] + 1:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


def step_towards(grid: np.ndarray, target: tuple[int, int]) -> int:
    """The primitive action that follows a shortest path to `target` (turn left where already there)."""
    x, y, facing = agent_of(grid)
    dist = _distances((grid[..., 0] == WALL).tobytes(), target)
    if dist[x, y] == 0:
        return TURN_LEFT
    best = min(range(4), key=lambda d: (dist[x + DIRECTIONS[d][0], y + DIRECTIONS[d][1]], (d - facing) % 4))
    turn = (best - facing) % 4
    return FORWARD if turn == 0 else TURN_RIGHT if turn == 1 else TURN_LEFT


def hallway_option(name: str, max_steps: int = 40) -> Option:
    """Walk to hallway `name`, from either room it joins."""

    def policy(grid: np.ndarray) -> int:
        return step_towards(grid, hallway_of(grid, name))

    def at_hallway(grid: np.ndarray) -> bool:
        return agent_of(grid)[:2] == hallway_of(grid, name)

    def may_start(grid: np.ndarray) -> bool:
        x, y, _ = agent_of(grid)
        return bool(rooms_of(x, y) & set(HALLWAY_ROOMS[name])) and (x, y) != hallway_of(grid, name)

    return Option(policy, name=f"to_{name}", max_steps=max_steps, termination=at_hallway, initiation=may_start)


def goal_option(max_steps: int = 40) -> Option:
    """Walk to the goal, where it is in one of the agent's rooms."""

    def policy(grid: np.ndarray) -> int:
        return step_towards(grid, goal_of(grid))

    def may_start(grid: np.ndarray) -> bool:
        x, y, _ = agent_of(grid)
        return bool(rooms_of(x, y) & rooms_of(*goal_of(grid)))

    # the episode ends at the goal: no termination is needed
    return Option(policy, name="to_goal", max_steps=max_steps, initiation=may_start)


def options() -> list[Option]:
    """The four hallway options and the goal option."""
    return [*(hallway_option(name) for name in HALLWAYS), goal_option()]
