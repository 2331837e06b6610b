"""Neuroevolution operators, batched population rollouts and the rover skill fitness."""

import numpy as np
import pytest

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.envs.multi_rover.skills import arrival_sensor, training_starts, type_reward
from options_rl.evolution import (
    EvolutionConfig,
    initial_population,
    mutate,
    next_generation,
    per_agent_forward,
    population_forward,
    tournament_select,
)
from options_rl.evolution.rollouts import shared_policy_scores
from options_rl.options import MLPPolicy
from options_rl.options.mlp import n_params


def test_mutation_rate_and_scale():
    rng = np.random.default_rng(0)
    params = np.zeros((200, 500))
    out = mutate(params, 0.1, 0.2, rng)
    changed = out != 0
    assert changed.mean() == pytest.approx(0.1, abs=0.005)
    assert out[changed].std() == pytest.approx(0.2, rel=0.03)
    assert np.array_equal(params, np.zeros((200, 500)))  # input untouched


def test_tournament_picks_the_fitter_of_each_random_pair():
    fitness = np.arange(10.0)
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    winners = tournament_select(fitness, 1000, rng_a)
    pairs = rng_b.integers(0, 10, size=(1000, 2))
    assert np.array_equal(winners, pairs.max(axis=1))
    # P(index i wins) = (2i + 1) / 100 for 10 ranked individuals.
    freq = np.bincount(tournament_select(fitness, 200_000, rng_a), minlength=10) / 200_000
    np.testing.assert_allclose(freq, (2 * np.arange(10) + 1) / 100, atol=0.005)


def test_next_generation_keeps_the_elite_unchanged():
    cfg = EvolutionConfig(population_size=8, n_elite=2)
    rng = np.random.default_rng(0)
    pop = initial_population(30, cfg, rng)
    fitness = np.array([0.1, 0.9, 0.3, 0.95, 0.2, 0.0, 0.4, 0.5])
    nxt = next_generation(pop, fitness, cfg, rng)
    assert nxt.shape == pop.shape
    np.testing.assert_array_equal(nxt[0], pop[3])
    np.testing.assert_array_equal(nxt[1], pop[1])
    with pytest.raises(ValueError, match="NaN"):
        next_generation(pop, np.full(8, np.nan), cfg, rng)


def test_operators_are_seeded():
    cfg = EvolutionConfig(population_size=6)
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(42)
        pop = initial_population(10, cfg, rng)
        runs.append(next_generation(pop, np.arange(6.0), cfg, rng))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"population_size": 1}, "population_size=1"),
        ({"mutation_prob": 1.5}, "mutation_prob=1.5"),
        ({"n_elite": 50}, "n_elite=50"),
    ],
)
def test_bad_evolution_config_is_named(bad, field):
    with pytest.raises(ValueError, match=field):
        EvolutionConfig(**bad)
    with pytest.raises(ValueError, match="sigma_typo"):
        EvolutionConfig.from_dict({"sigma_typo": 1})


def test_population_forward_matches_each_policy():
    sizes = [5, 4, 2]
    rng = np.random.default_rng(0)
    params = rng.normal(size=(3, n_params(sizes)))
    obs = rng.normal(size=(3, 7, 5))
    out = population_forward(params, obs, sizes)
    per = per_agent_forward(params[:, None, :].repeat(7, axis=1), obs, sizes)
    for p in range(3):
        np.testing.assert_allclose(out[p], MLPPolicy.from_flat(params[p], sizes)(obs[p]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(per, out, rtol=1e-5, atol=1e-6)


def test_type_reward_counts_rovers_in_the_radius_on_hand_placed_states():
    cfg = RoverConfig()
    positions = np.full((2, 8, 2), [0.0, -9.0])
    positions[0, :3] = [[-8.0, 4.0], [-8.0, 6.0], [-20.0, -4.5]]  # 3 near type 0 (one on the edge)
    positions[0, 3] = [-8.0, 6.01]  # just outside
    positions[1, :2] = [[8.0, 4.0], [20.0, -4.0]]  # type 1, not type 0
    assert type_reward(cfg, positions, 0).tolist() == [3 / 8, 0.0]
    assert type_reward(cfg, positions, 1).tolist() == [0.0, 2 / 8]


def test_radius_kernel_equals_the_numpy_distance_test():
    from options_rl.envs.multi_rover.skills import within_radius_of_type

    cfg = RoverConfig()
    rng = np.random.default_rng(5)
    poi = np.asarray(cfg.poi_positions)
    # Rovers scattered around the POIs, many of them inside a radius, some on its edge.
    positions = poi[rng.integers(0, len(poi), (400, 8))] + rng.uniform(-1.5, 1.5, (400, 8, 2)) * cfg.obs_radius
    positions[:5, 0] = poi[0] + [cfg.obs_radius, 0.0]
    for kind in range(cfg.n_poi_types):
        of_kind = poi[np.asarray(cfg.poi_types) == kind]
        expected = (((positions[..., None, :] - of_kind) ** 2).sum(axis=-1) <= cfg.obs_radius**2).any(axis=-1)
        assert 0 < expected.mean() < 1
        assert (within_radius_of_type(cfg, positions, kind) == expected).all()
        assert (type_reward(cfg, positions, kind) == expected.mean(axis=-1)).all()
    # Any leading shape: [T, B, N, 2] -> [T, B, N].
    assert within_radius_of_type(cfg, positions.reshape(4, 100, 8, 2), 0).shape == (4, 100, 8)


def test_arrival_sensor_fires_exactly_inside_the_radius():
    cfg = RoverConfig()
    core = BatchedRoverCore(cfg, n_envs=1)
    indices, threshold = arrival_sensor(cfg, 2)
    positions = np.full((1, 8, 2), [0.0, 9.0])
    positions[0, 0] = [-8.0, -2.05]  # 1.95 from the type-2 POI at (-8, -4)
    positions[0, 1] = [-8.0, -1.9]  # 2.1 away
    obs = core.reset(positions=positions, headings=np.zeros((1, 8)))
    fired = obs[0, :, indices].max(axis=0) >= threshold
    assert fired[:2].tolist() == [True, False]


def test_training_starts_mix_world_and_crowds():
    cfg = RoverConfig()
    pos, head = training_starts(cfg, 0, 10, np.random.default_rng(0), crowded_fraction=0.5)
    assert pos.shape == (10, 8, 2) and head.shape == (10, 8)
    assert np.all(np.abs(pos[..., 0]) <= 24) and np.all(np.abs(pos[..., 1]) <= 10)
    crowd_spread = np.ptp(pos[5:], axis=1).max()
    assert crowd_spread <= 4.0 and np.ptp(pos[:5], axis=1).max() > 8.0
    poi = np.asarray(cfg.poi_positions)
    centre_types = [np.asarray(cfg.poi_types)[np.argmin(np.linalg.norm(poi - c, axis=1))] for c in pos[5:].mean(axis=1)]
    assert 0 not in centre_types  # crowds sit at POIs of other types


def test_short_evolution_improves_fitness_on_a_tiny_configuration():
    cfg = RoverConfig(
        n_rovers=2,
        coupling=1,
        max_cycles=20,
        world_width=16,
        world_height=8,
        poi_positions=((4.0, 0.0), (-4.0, 0.0)),
        poi_types=(0, 1),
        n_poi_types=2,
        sequence=(0, 1),
    )
    evo = EvolutionConfig(population_size=20)
    rng = np.random.default_rng(0)
    sizes = [cfg.n_sensors, 8, 2]
    pop = initial_population(n_params(sizes), evo, rng)
    core = BatchedRoverCore(cfg, n_envs=20 * 4)
    starts = {"positions": np.zeros((80, 2, 2)), "headings": np.tile(np.linspace(-3, 3, 8).reshape(4, 2), (20, 1))}

    def score(obs, reward, info):
        return type_reward(cfg, info["positions"], 0)

    def best():
        return shared_policy_scores(
            core, pop, sizes, score, input_indices=range(cfg.n_sensors), reset_kwargs=starts
        ).mean(axis=1)

    first = best()
    for _ in range(25):
        fitness = best()
        pop = next_generation(pop, fitness, evo, rng)
    assert best().max() > first.max() + 0.1


def test_nearest_poi_reward_holds_each_rover_to_the_poi_nearest_its_start():
    from options_rl.envs.multi_rover.skills import nearest_poi_of_kind, nearest_poi_reward

    cfg = RoverConfig()  # type 0 at (-8, 4) and (-20, -4)
    start = np.full((1, 8, 2), [0.0, -9.0])
    start[0, :3] = [[-10.0, 3.0], [-18.0, -2.0], [-14.0, 0.0]]  # nearest: (-8, 4), (-20, -4), (-8, 4)
    targets = nearest_poi_of_kind(cfg, start, 0)
    assert targets[0, :3].tolist() == [[-8.0, 4.0], [-20.0, -4.0], [-8.0, 4.0]]
    assert targets[0, 3].tolist() == [-8.0, 4.0]  # (0, -9): 14.9 from (-8, 4), 20.6 from (-20, -4)
    end = np.full((1, 8, 2), [0.0, -9.0])
    end[0, :3] = [[-8.0, 5.0], [-8.0, 4.0], [-20.0, -4.0]]  # at its own POI, at the other, at the other
    assert nearest_poi_reward(cfg, end, targets).tolist() == [1 / 8]
    assert type_reward(cfg, end, 0).tolist() == [3 / 8]  # eq. 8 counts all three
    with pytest.raises(ValueError, match="no POI of type 5"):
        nearest_poi_of_kind(cfg, start, 5)
