"""The Level-Based Foraging domain: its scripted options checked by hand on crafted observations
and on the real lbforaging env, the zoo's `--env Foraging-...` ids, and its skill library."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from options_rl.envs.foraging.controllers import (
    CONTESTED,
    EAST,
    LOAD,
    NONE,
    NORTH,
    SOUTH,
    WEST,
    FoodGone,
    FoodThere,
    ToFood,
)
from options_rl.options import OptionLibrary
from options_rl.wrappers import TupleParallelEnv
from options_rl.zoo.domains.foraging_skills import build_skills
from options_rl.zoo.domains.registry import SKILL_BUILDERS, EnvSpec, domain_entry, is_tuple_gym_id
from options_rl.zoo.runs.hyperparams import load_hyperparams

LBF = "Foraging-8x8-2p-2f-coop-v3"
LAYOUT = {"rows": 5, "cols": 5, "n_food": 2, "n_players": 2}


def observation(foods, players):
    """LBF's vector observation: (row, col, level) per food slot, then per player (self first)."""
    return np.array([v for triple in foods + players for v in triple], dtype=np.float32)


EMPTY = (-1, -1, 0)


def test_to_food_walks_a_shortest_free_path_and_loads_beside_the_food():
    policy = ToFood(0, **LAYOUT)
    # self at (4, 0), food 0 at (0, 0): north up the column, loading from (1, 0)
    assert policy(observation([(0, 0, 2), EMPTY], [(4, 0, 1), EMPTY])) == NORTH
    assert policy(observation([(0, 0, 2), EMPTY], [(1, 0, 1), EMPTY])) == LOAD
    # another food at (3, 0) blocks the column: around it, east first (north is blocked)
    assert policy(observation([(0, 0, 2), (3, 0, 1)], [(4, 0, 1), EMPTY])) == EAST
    # the other player holds (1, 0): the free cell beside the food is (0, 1)
    assert policy(observation([(0, 0, 2), EMPTY], [(2, 1, 1), (1, 0, 1)])) == NORTH  # (1, 1), then (0, 1)
    # an empty slot, and a food no free cell of which can be reached: stand still
    assert policy(observation([EMPTY, EMPTY], [(4, 0, 1), EMPTY])) == NONE
    walled = ToFood(0, rows=1, cols=3, n_food=1, n_players=2)
    assert walled(np.array([0, 0, 2, 0, 2, 1, 0, 1, 1], np.float32)) == NONE  # (0,1) is the other player's


def test_a_contested_cell_goes_to_the_agent_first_in_row_major_order():
    """Both agents want (2, 2), beside the food at (2, 3): the one at (1, 2) comes first and steps
    in; the one at (2, 1) takes the equally short detour south instead of colliding forever."""
    policy = ToFood(0, **LAYOUT)
    first = observation([(2, 3, 2), EMPTY], [(1, 2, 1), (2, 1, 1)])
    second = observation([(2, 3, 2), EMPTY], [(2, 1, 1), (1, 2, 1)])
    alone = observation([(2, 3, 2), EMPTY], [(2, 1, 1), EMPTY])
    assert policy(alone) == EAST  # into (2, 2)
    assert policy(first) == SOUTH  # into (2, 2)
    assert (
        policy(second) == SOUTH
    )  # to (3, 1), then (3, 2) and (3, 3): two steps, as short as the contested way plus one


def reference_to_food(obs, k, rows, cols, n_food, n_players):
    """ToFood's rule written plainly: a full breadth-first search over the free cells from the
    free cells beside the target, CONTESTED steps more into a cell beside a walking agent that
    comes first in row-major order, the first of the shortest moves."""
    triples = [tuple(int(v) for v in obs[3 * i : 3 * i + 3]) for i in range(n_food + n_players)]
    foods, (me, *others) = triples[:n_food], triples[n_food:]
    target = foods[k]
    if target[2] <= 0:
        return NONE
    if abs(me[0] - target[0]) + abs(me[1] - target[1]) == 1:
        return LOAD
    obstacles = {(r, c) for r, c, level in foods if level > 0} | {(r, c) for r, c, _ in others if r >= 0}

    def free(r, c):
        return 0 <= r < rows and 0 <= c < cols and (r, c) not in obstacles

    moves = [(NORTH, -1, 0), (SOUTH, 1, 0), (WEST, 0, -1), (EAST, 0, 1)]
    dist, queue = {}, deque()
    for _, dr, dc in moves:
        cell = (target[0] + dr, target[1] + dc)
        if free(*cell) and cell not in dist:
            dist[cell] = 0
            queue.append(cell)
    while queue:
        r, c = queue.popleft()
        for _, dr, dc in moves:
            cell = (r + dr, c + dc)
            if free(*cell) and cell not in dist:
                dist[cell] = dist[(r, c)] + 1
                queue.append(cell)
    beside_food = {(r + dr, c + dc) for r, c, level in foods if level > 0 for _, dr, dc in moves}
    first = [
        (r, c)
        for r, c, _ in others
        if r >= 0 and (r, c) not in beside_food and r * (cols + 1) + c < me[0] * (cols + 1) + me[1]
    ]
    far = rows * cols + 1
    best, action = far + CONTESTED, NONE
    for move, dr, dc in moves:
        cell = (me[0] + dr, me[1] + dc)
        d = dist.get(cell, far) + CONTESTED * sum(abs(r - cell[0]) + abs(c - cell[1]) == 1 for r, c in first)
        if d < best:
            best, action = d, move
    return action if best < far else NONE


@pytest.mark.parametrize("rows, cols, n_food, n_players", [(5, 5, 2, 2), (10, 10, 3, 3), (4, 7, 3, 4), (1, 3, 1, 2)])
def test_to_food_matches_a_plain_breadth_first_search_on_random_grids(rows, cols, n_food, n_players):
    """Random foods and players (empty slots, unseen players, crowded grids): the batched policy
    gives the plain rule's action for every observation, in every food slot."""
    rng = np.random.default_rng(rows * 100 + cols)
    batch = []
    for _ in range(300):
        cells = rng.permutation(rows * cols)[: n_food + n_players]
        values = []
        for j, cell in enumerate(cells):
            r, c = divmod(int(cell), cols)
            level = int(rng.integers(1, 4))
            if j != n_food and rng.random() < 0.25:  # an empty food slot or an unseen player (never self)
                r, c, level = -1, -1, 0
            values += [r, c, level]
        batch.append(values)
    obs = np.array(batch, dtype=np.float32)
    layout = {"rows": rows, "cols": cols, "n_food": n_food, "n_players": n_players}
    for k in range(n_food):
        expected = [reference_to_food(o, k, **layout) for o in obs]
        assert ToFood(k, **layout)(obs).tolist() == expected
        assert ToFood(k, **layout)(obs[:7].reshape(7, 1, -1)).shape == (7, 1)


def test_termination_and_initiation_read_the_slot():
    gone, there = FoodGone(1, **LAYOUT), FoodThere(1, **LAYOUT)
    obs = np.stack(
        [observation([(0, 0, 2), EMPTY], [(4, 0, 1), EMPTY]), observation([(0, 0, 2), (3, 3, 1)], [(4, 0, 1), EMPTY])]
    )
    assert gone(obs).tolist() == [True, False]
    assert there(obs).tolist() == [False, True]
    with pytest.raises(ValueError, match="k=2 but the observation has 2 food slots"):
        FoodGone(2, **LAYOUT)
    with pytest.raises(ValueError, match="an observation of 3 values, expected 12"):
        gone(np.zeros(3))


def test_everyone_on_slot_0_collects_every_food_on_the_real_env():
    spec = EnvSpec(LBF)
    env = spec.make_parallel()
    assert isinstance(env, TupleParallelEnv) and env.max_cycles == 50
    library, _ = build_skills(spec)
    option = library[0]
    collected = []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        total = 0.0
        while env.agents:
            batch = np.stack([obs[a] for a in env.agents])
            actions = option.act_batch(batch)
            obs, rewards, *_ = env.step({a: int(x) for a, x in zip(env.agents, actions)})
            total += sum(rewards.values())
        collected.append(total)
    assert np.mean(np.isclose(collected, 1.0)) >= 0.95  # every food, summed over agents, is 1


def test_the_zoo_knows_lbf_ids_and_saves_the_library(tmp_path):
    assert is_tuple_gym_id(LBF) and not is_tuple_gym_id("mpe2.simple_spread_v3:parallel_env")
    assert domain_entry(SKILL_BUILDERS, "Foraging-10x10-3p-3f-v3") == SKILL_BUILDERS["Foraging-"]
    spec = EnvSpec(LBF)
    assert list(spec.hooks.sync_indices(spec)) == list(range(6))
    assert spec.file_name() == LBF
    library, summary = build_skills(spec)
    assert library.names == ["to_food_0", "to_food_1"] and "8x8 field" in summary
    path = library.save(tmp_path / "skills.npz")
    loaded = OptionLibrary.load(path)
    obs = observation([(0, 0, 2), EMPTY], [(4, 0, 1), EMPTY])
    assert int(loaded[0].act(obs)) == int(library[0].act(obs)) == NORTH
    assert loaded[1].can_start(obs) is False and loaded[1].terminates(obs) is True
    with pytest.raises(ValueError, match="env_kwargs"):
        EnvSpec(LBF, {"no_such_kwarg": 1}).make_parallel()


def test_a_yml_default_entry_stands_under_every_env(tmp_path):
    path = tmp_path / "hp.yml"
    path.write_text(
        "default:\n  n_episodes: 100\n  selector: {gamma: 0.9, mixer: vdn}\n"
        "Foraging-8x8-2p-2f-coop-v3:\n  n_episodes: 50\n  selector: {gamma: 0.5}\n"
    )
    assert load_hyperparams("x", LBF, path) == {"n_episodes": 50, "selector": {"gamma": 0.5, "mixer": "vdn"}}
    assert load_hyperparams("x", "other", path) == {"n_episodes": 100, "selector": {"gamma": 0.9, "mixer": "vdn"}}
    path.write_text("MultiRover-v0: {n_episodes: 1}\n")
    with pytest.raises(ValueError, match="no entry for env id 'other' and no 'default' entry"):
        load_hyperparams("x", "other", path)


def test_the_options_read_past_the_time_left():
    spec = EnvSpec(LBF, {"time_feature": True})
    library, _ = build_skills(spec)
    obs = observation([(0, 0, 2), EMPTY], [(4, 0, 1), EMPTY])
    assert library.observation_space.shape == (13,)
    assert int(library[0].act(np.append(obs, 0.5))) == NORTH
    assert bool(library[1].terminates(np.append(obs, 0.5))) is True
