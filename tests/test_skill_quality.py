"""Skill quality: reach counted among the rovers that can arrive in time, and the gate that
evolves a skill on while it is under the reach goal."""

import dataclasses

import numpy as np
import pytest

from options_rl.envs.multi_rover import RoverConfig
from options_rl.evolution import EvolutionConfig
from options_rl.options import Option
from options_rl.zoo.training import skill_training
from options_rl.zoo.training.skill_eval import reach_rate, reachable_rovers
from options_rl.zoo.training.skill_training import SkillHyperparams, evolve_skill

# One rover, two POIs: type 0 at (4, 0), type 1 at (-4, 0); 10 steps of at most 0.5.
TINY = RoverConfig(
    n_rovers=1,
    coupling=1,
    max_cycles=10,
    world_width=40,
    world_height=8,
    poi_positions=((4.0, 0.0), (-4.0, 0.0)),
    poi_types=(0, 1),
    n_poi_types=2,
    sequence=(0, 1),
)


def starts(*xs: float) -> tuple[np.ndarray, np.ndarray]:
    """One env per x: the rover at (x, 0) facing +x."""
    return np.array([[[x, 0.0]] for x in xs]), np.zeros((len(xs), 1))


def test_reachable_rovers_are_those_within_a_straight_drive_of_the_type():
    # radius 2 and 10 steps of 0.5: from x = 4 - 2 - 5 = -3 the drive just arrives; from -6 it cannot
    pos, head = starts(4.0, 0.0, -2.5, -6.0, 19.0)
    assert reachable_rovers(TINY, 0, pos, head)[:, 0].tolist() == [True, True, True, False, False]


def test_reach_counts_only_the_rovers_given():
    standing = Option(lambda obs: np.zeros(2), name="stand")
    pos, head = starts(4.0, 5.0, 0.0, -6.0)  # inside, inside, reachable but standing outside, unreachable
    assert reach_rate(TINY, standing, 0, pos, head) == pytest.approx(2 / 4)
    among = reachable_rovers(TINY, 0, pos, head)
    assert reach_rate(TINY, standing, 0, pos, head, among) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="selects no rover"):
        reach_rate(TINY, standing, 0, pos, head, np.zeros_like(among))


GATE = dict(
    envs_per_individual=2,
    hidden_sizes=(4,),
    validate_every=2,
    n_validation_envs=8,
    n_test_envs=8,
    evolution=EvolutionConfig(population_size=4),
)


def test_the_gate_evolves_on_until_the_goal_or_the_cap(monkeypatch):
    no_gate = evolve_skill(TINY, 0, SkillHyperparams(generations=3, **GATE), seed=0)
    assert no_gate["generations"] == 3 and len(no_gate["history"]) == 3

    capped = evolve_skill(TINY, 0, SkillHyperparams(generations=3, max_generations=7, reach_goal=1.0, **GATE), seed=0)
    if capped["validation_reach"] < 1.0:  # a random 4-unit MLP that reaches every rover is not impossible
        assert capped["generations"] == 7
    validated = [row["generation"] for row in capped["history"] if not np.isnan(row["validation_reach"])]
    assert validated[-1] == capped["generations"] - 1  # the last generation is always validated

    reaches = iter([0.5, 0.5, 0.97, 0.2, 0.2])  # validations at generations 0, 2, 4, 6, ...
    monkeypatch.setattr(skill_training, "worst_part_reach", lambda *args: next(reaches))
    met = evolve_skill(TINY, 0, SkillHyperparams(generations=3, max_generations=20, reach_goal=0.95, **GATE), seed=0)
    assert met["generations"] == 5 and met["best_generation"] == 4 and met["validation_reach"] == 0.97
    assert set(met["test_reach"]) == {"world", "world_of_reachable", "crowded", "crowded_of_reachable"}


def test_a_cap_under_the_generations_is_named():
    with pytest.raises(ValueError, match=r"max_generations=5: must be >= generations \(10\)"):
        SkillHyperparams(generations=10, max_generations=5)
    with pytest.raises(ValueError, match="reach_goal"):
        SkillHyperparams(reach_goal=1.5)
    assert SkillHyperparams(generations=10).max_generations == 10


def test_an_own_type_skill_reads_only_its_types_sensors():
    from options_rl.envs.multi_rover import MultiRoverParallelEnv
    from options_rl.options.mlp import n_params
    from options_rl.zoo.training.skill_training import layer_sizes, skill_option

    config = RoverConfig()
    hp = SkillHyperparams(inputs="own_type")
    assert layer_sizes(config, 2, hp) == [4, 16, 2]
    option = skill_option(config, 2, np.random.default_rng(0).normal(0, 2, n_params(layer_sizes(config, 2, hp))), hp)
    obs = np.random.default_rng(1).uniform(
        0, 1, (5, MultiRoverParallelEnv(config).observation_space("rover_0").shape[0])
    )
    changed = obs.copy()
    changed[:, :8] = 0.0  # types 0 and 1
    changed[:, 12:] = 0.0  # type 3, the rovers and the progress one-hot
    np.testing.assert_array_equal(option.act_batch(obs), option.act_batch(changed))
    changed[:, 9] += 0.5  # one of type 2's own
    assert not np.allclose(option.act_batch(obs), option.act_batch(changed))
    from options_rl.zoo.training.skill_training import skill_inputs

    assert skill_inputs(config, 2, SkillHyperparams(inputs="own_type_and_rovers")) == [8, 9, 10, 11, 16, 17, 18, 19]
    assert skill_inputs(config, 2, SkillHyperparams(inputs="all_sensors")) == list(range(20))
    with pytest.raises(ValueError, match="inputs='every'"):
        SkillHyperparams(inputs="every")


def test_the_gate_asks_every_part_of_the_starts_to_meet_the_goal():
    from options_rl.zoo.training.skill_training import worst_part_reach

    standing = Option(lambda obs: np.zeros(2), name="stand")
    pos, head = starts(4.0, 5.0, 4.5, 0.0, -1.0)  # part one: 3 of 3 inside; part two: 0 of 2
    reachable = reachable_rovers(TINY, 0, pos, head)
    assert worst_part_reach(TINY, standing, 0, pos, head, reachable, [slice(0, 3)]) == 1.0
    assert worst_part_reach(TINY, standing, 0, pos, head, reachable, [slice(0, 3), slice(3, None)]) == 0.0


def test_a_type_no_rover_can_reach_in_time_is_named():
    far = RoverConfig(**{**TINY.to_dict(), "max_cycles": 1, "world_width": 400})
    with pytest.raises(ValueError, match="to_type_1: from none of the 8 validation starts"):
        evolve_skill(far, 1, SkillHyperparams(generations=1, **GATE), seed=0)


def test_the_nearest_poi_fitness_scores_against_the_pois_nearest_the_starts(monkeypatch):
    two = dataclasses.replace(TINY, poi_positions=((4.0, 0.0), (-4.0, 0.0), (0.0, 3.0)), poi_types=(0, 0, 1))
    seen = {}
    real_nearest, real_reward = skill_training.nearest_poi_of_kind, skill_training.nearest_poi_reward

    def nearest(config, positions, kind):
        seen.setdefault("starts", positions.copy())
        seen.setdefault("targets", real_nearest(config, positions, kind))
        return real_nearest(config, positions, kind)

    def reward(config, positions, targets):
        seen.setdefault("scored_targets", targets)
        return real_reward(config, positions, targets)

    monkeypatch.setattr(skill_training, "nearest_poi_of_kind", nearest)
    monkeypatch.setattr(skill_training, "nearest_poi_reward", reward)
    evolve_skill(two, 0, SkillHyperparams(generations=1, **GATE), seed=0)
    assert "starts" not in seen  # the thesis' eq. 8 is the default
    evolve_skill(two, 0, SkillHyperparams(generations=1, fitness="nearest_poi", **GATE), seed=0)
    assert seen["starts"].shape == (4 * 2, 1, 2)  # population 4, 2 starts each
    expected = np.where(seen["starts"][..., :1] >= 0, [4.0, 0.0], [-4.0, 0.0])
    assert (seen["targets"] == expected).all() and seen["scored_targets"] is not None
    assert (seen["scored_targets"] == expected).all()
    with pytest.raises(ValueError, match="fitness='closest'"):
        SkillHyperparams(fitness="closest")


def test_a_skill_still_under_the_goal_at_the_cap_restarts_from_a_fresh_population(monkeypatch):
    hp = dict(generations=2, max_generations=4, reach_goal=0.95, **GATE)  # every generation of an attempt validated
    reaches = iter([0.3, 0.5, 0.6, 0.2, 0.4, 0.97])  # attempt 0 never meets the goal; attempt 1 at its generation 1
    monkeypatch.setattr(skill_training, "worst_part_reach", lambda *args: next(reaches))
    populations = []
    real_initial = skill_training.initial_population

    def initial(n, evo, rng):
        populations.append(real_initial(n, evo, rng))
        return populations[-1]

    monkeypatch.setattr(skill_training, "initial_population", initial)
    out = evolve_skill(TINY, 0, SkillHyperparams(restarts=1, **hp), seed=0)
    assert out["restarts"] == 1 and out["generations"] == 4 + 2  # over the goal after `generations`: it stops
    assert out["validation_reach"] == 0.97 and out["best_generation"] == 4 + 1
    assert [row["attempt"] for row in out["history"]] == [0] * 4 + [1] * 2
    assert [row["generation"] for row in out["history"]] == list(range(6))
    assert len(populations) == 2 and not np.array_equal(populations[0], populations[1])

    reaches = iter([0.3, 0.5, 0.6, 0.2])
    no_restart = evolve_skill(TINY, 0, SkillHyperparams(**hp), seed=0)  # the default: no restart
    assert no_restart["restarts"] == 0 and no_restart["generations"] == 4
    with pytest.raises(ValueError, match="restarts=-1"):
        SkillHyperparams(restarts=-1)
