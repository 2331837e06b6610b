"""Scripted options on Level-Based Foraging's vector observation of one agent (lbforaging 2.0):
[food slots (row, col, level) x F, players (row, col, level) x P], the observing agent first
among the players; an unseen or eaten food is (-1, -1, 0), an unseen player (-1, -1, 0). The
food slots list the foods left in row-major order, so slot k names another food once a food
before it is eaten. Actions: 0 none, 1 north (row - 1), 2 south (row + 1), 3 west (col - 1),
4 east (col + 1), 5 load.

Every class is batched over observations [..., D] and saved by name in an option library.
"""

from __future__ import annotations

from typing import Any

import numpy as np

NONE, NORTH, SOUTH, WEST, EAST, LOAD = range(6)
MOVES = ((NORTH, -1, 0), (SOUTH, 1, 0), (WEST, 0, -1), (EAST, 0, 1))
CONTESTED = 3  # extra steps counted for a cell another agent may step into first (see ToFood)


def _count(value: Any, what: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{what}={value!r} must be an integer >= {low}")
    return int(value)


class FoodLayout:
    """Where a Level-Based Foraging observation keeps its foods and players."""

    def __init__(self, rows: int, cols: int, n_food: int, n_players: int) -> None:
        self.rows = _count(rows, "rows", 1)
        self.cols = _count(cols, "cols", 1)
        self.n_food = _count(n_food, "n_food", 1)
        self.n_players = _count(n_players, "n_players", 1)
        self.size = 3 * (self.n_food + self.n_players)

    def kwargs(self) -> dict[str, int]:
        return {"rows": self.rows, "cols": self.cols, "n_food": self.n_food, "n_players": self.n_players}

    def check(self, obs: np.ndarray, who: str) -> np.ndarray:
        """The observation [..., D] with D = size, or size + 1 where the time left is appended."""
        obs = np.asarray(obs)
        if obs.shape[-1] not in (self.size, self.size + 1):
            raise ValueError(
                f"{who}: an observation of {obs.shape[-1]} values, expected {self.size} "
                f"({self.n_food} foods and {self.n_players} players as (row, col, level)), or one more "
                "with the time left"
            )
        return obs[..., : self.size]

    def food(self, obs: np.ndarray, k: int) -> np.ndarray:
        """[..., 3] food slot k: (row, col, level); level 0 where the slot is empty."""
        return obs[..., 3 * k : 3 * k + 3]

    def players(self, obs: np.ndarray) -> np.ndarray:
        """[..., P, 3] the players (row, col, level), the observing agent first."""
        return obs[..., 3 * self.n_food :].reshape(*obs.shape[:-1], self.n_players, 3)


def _slot(k: Any, layout: FoodLayout, who: str) -> int:
    k = _count(k, f"{who}: k", 0)
    if k >= layout.n_food:
        raise ValueError(f"{who}: k={k} but the observation has {layout.n_food} food slots")
    return k


class FoodSlotPart:
    """A scripted part about food slot k of a layout (batched; saved by name with its kwargs)."""

    batched = True

    def __init__(self, k: int, rows: int, cols: int, n_food: int, n_players: int) -> None:
        self.layout = FoodLayout(rows, cols, n_food, n_players)
        self.k = _slot(k, self.layout, type(self).__name__)

    def to_spec(self) -> dict[str, Any]:
        return {
            "type": "scripted",
            "path": f"{__name__}:{type(self).__name__}",
            "kwargs": {"k": self.k, **self.layout.kwargs()},
        }


class ToFood(FoodSlotPart):
    """Policy: walk a shortest free path to a cell beside the food in slot k, then load it
    (batched over [..., D]); "none" where the slot is empty or no free cell beside it is
    reachable. Foods and the other players are obstacles.

    Two agents stepping into one cell both stay (LBF's rule), and deterministic policies would
    repeat that forever: a cell next to another walking agent (one beside no food) that comes
    first in row-major order counts CONTESTED steps longer for this one, which then takes a
    detour up to CONTESTED - 1 steps longer if there is one. Of equally short moves, the first
    in MOVES' order is taken."""

    def __init__(self, k: int, rows: int, cols: int, n_food: int, n_players: int) -> None:
        super().__init__(k, rows, cols, n_food, n_players)
        # the grid padded by one cell of wall, flat, row-major: cell (r, c) is (r + 1) * width + c + 1
        self._width = cols + 2
        walls = np.zeros((rows + 2, cols + 2), dtype=np.uint8)
        walls[[0, -1], :] = 1
        walls[:, [0, -1]] = 1
        self._walls = bytes(walls.ravel())
        self._offsets = tuple(dr * self._width + dc for _, dr, dc in MOVES)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = self.layout.check(obs, f"ToFood({self.k})")
        flat = obs.reshape(-1, obs.shape[-1])
        actions = [self._act(row) for row in flat.astype(np.int64).tolist()]
        return np.asarray(actions, dtype=np.int64).reshape(obs.shape[:-1])

    def _act(self, row: list[int]) -> int:
        """One observation (a list of D ints) -> its action. A breadth-first search from the free
        cells beside the target, over the free cells, until it has reached every free cell beside
        this agent (at most two steps after the first: through this agent's own cell)."""
        lay, width = self.layout, self._width
        n_food, k = lay.n_food, self.k
        target_row, target_col = row[3 * k], row[3 * k + 1]
        if row[3 * k + 2] <= 0:
            return NONE
        me_row, me_col = row[3 * n_food], row[3 * n_food + 1]
        if me_row < 0:  # this agent unseen (LBF always shows it): no position to walk from
            return NONE
        if abs(me_row - target_row) + abs(me_col - target_col) == 1:
            return LOAD
        foods = [(row[3 * j], row[3 * j + 1]) for j in range(n_food) if row[3 * j + 2] > 0]
        base = 3 * n_food
        others = [(row[base + 3 * i], row[base + 3 * i + 1]) for i in range(1, lay.n_players) if row[base + 3 * i] >= 0]
        blocked = bytearray(self._walls)
        for r, c in foods + others:
            blocked[(r + 1) * width + c + 1] = 1
        offsets = self._offsets
        me = (me_row + 1) * width + me_col + 1
        beside_me = [me + o for o in offsets]
        target = (target_row + 1) * width + target_col + 1
        dist: dict[int, int] = {}
        frontier = []
        for cell in (target + o for o in offsets):
            if not blocked[cell] and cell not in dist:
                dist[cell] = 0
                frontier.append(cell)
        unreached = {cell for cell in beside_me if not blocked[cell] and cell not in dist}
        steps = 0
        while frontier and unreached:
            steps += 1
            next_frontier = []
            for cell in frontier:
                for o in offsets:
                    n = cell + o
                    if not blocked[n] and n not in dist:
                        dist[n] = steps
                        next_frontier.append(n)
                        unreached.discard(n)
            frontier = next_frontier
        # the cells of walking agents that come first in row-major order (see the class docstring)
        me_key = me_row * (lay.cols + 1) + me_col
        first = [
            (r, c)
            for r, c in others
            if r * (lay.cols + 1) + c < me_key and not any(abs(r - fr) + abs(c - fc) == 1 for fr, fc in foods)
        ]
        far = lay.rows * lay.cols + 1
        best, action = far + CONTESTED, NONE
        for (move, dr, dc), cell in zip(MOVES, beside_me):
            d = dist.get(cell, far)
            d += CONTESTED * sum(abs(r - me_row - dr) + abs(c - me_col - dc) == 1 for r, c in first)
            if d < best:
                best, action = d, move
        return action if best < far else NONE


class FoodGone(FoodSlotPart):
    """Predicate: food slot k is empty (a termination for ToFood: the food was eaten, or the
    slot now names no food)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = self.layout.check(obs, f"FoodGone({self.k})")
        return self.layout.food(obs, self.k)[..., 2] <= 0


class FoodThere(FoodSlotPart):
    """Predicate: food slot k holds a food (the initiation set of ToFood)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = self.layout.check(obs, f"FoodThere({self.k})")
        return self.layout.food(obs, self.k)[..., 2] > 0
