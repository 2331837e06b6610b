"""Wiring of skill evolution (thesis Algorithm 1) on the multi-rover domain.

One skill per POI type: every rover of the team runs the same candidate MLP, the fitness
is the thesis' eq. 8 (fraction of rovers within the radius of that type, averaged over
steps; with `fitness: nearest_poi`, of the POI of that type nearest each rover's start, so
that the rovers of a crowd pick the same POI), starts are random over the world or crowded
at POIs of other types. The elite is validated every few generations on fixed starts; the
best validated one becomes the skill.

The quality gate: reach is counted among the rovers that can arrive in time
(`skill_eval.reachable_rovers`); a skill whose best validated reach is under `reach_goal`
after `generations` keeps evolving, up to `max_generations`; one still under it then starts
again from a fresh population, up to `restarts` times, and the best validated elite of all
attempts is kept. Each skill's reach is then measured on test starts that played no part in
choosing it.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import queue
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from options_rl.config_utils import dataclass_from_dict
from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.envs.multi_rover.config import N_QUADRANTS
from options_rl.envs.multi_rover.multi_rover_v0 import MultiRoverParallelEnv
from options_rl.envs.multi_rover.skills import (
    arrival_sensor,
    n_crowded_starts,
    nearest_poi_of_kind,
    nearest_poi_reward,
    training_starts,
    type_reward,
)
from options_rl.evolution import EvolutionConfig, initial_population, next_generation
from options_rl.evolution.rollouts import StepScore, shared_policy_scores
from options_rl.options import MLPPolicy, Option, OptionLibrary, SensorThreshold
from options_rl.options.mlp import n_params
from options_rl.validation import check_int, check_int_list, check_real
from options_rl.zoo.runs.progress import progress_bar
from options_rl.zoo.training.skill_eval import reach_by_start_kind, reachable_rovers, run_skill

SKILL_INPUTS = ("all_sensors", "own_type", "own_type_and_rovers")
# any_poi: thesis eq. 8, a rover scores inside any POI of the type; nearest_poi: only inside
# the one nearest its start (`skills.nearest_poi_reward`)
SKILL_FITNESS = ("any_poi", "nearest_poi")


@dataclass(frozen=True)
class SkillHyperparams:
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    generations: int = 1000
    envs_per_individual: int = 8
    crowded_fraction: float = 0.25
    hidden_sizes: tuple[int, ...] = (16,)
    option_max_steps: int = 10
    validate_every: int = 10
    n_validation_envs: int = 128
    reach_goal: float = 0.0
    max_generations: int | None = None
    restarts: int = 0
    n_test_envs: int = 1000
    inputs: str = "all_sensors"
    fitness: str = "any_poi"
    evolution: EvolutionConfig = EvolutionConfig()

    def __post_init__(self) -> None:
        def label(name: str) -> str:
            return f"skills hyperparameter {name}"

        for name, high in (
            ("generations", 1_000_000),
            ("envs_per_individual", 10_000),
            ("option_max_steps", 1_000_000),
            ("validate_every", 1_000_000),
            ("n_validation_envs", 1_000_000),
            ("n_test_envs", 1_000_000),
        ):
            object.__setattr__(self, name, check_int(label(name), getattr(self, name), 1, high))
        object.__setattr__(self, "restarts", check_int(label("restarts"), self.restarts, 0, 100))
        if self.inputs not in SKILL_INPUTS:
            raise ValueError(f"{label('inputs')}={self.inputs!r}: must be one of {SKILL_INPUTS}")
        if self.fitness not in SKILL_FITNESS:
            raise ValueError(f"{label('fitness')}={self.fitness!r}: must be one of {SKILL_FITNESS}")
        object.__setattr__(self, "reach_goal", check_real(label("reach_goal"), self.reach_goal, 0, 1))
        cap = self.generations if self.max_generations is None else self.max_generations
        cap = check_int(label("max_generations"), cap, 1, 10_000_000)
        if cap < self.generations:
            raise ValueError(f"{label('max_generations')}={cap}: must be >= generations ({self.generations})")
        object.__setattr__(self, "max_generations", cap)
        object.__setattr__(self, "crowded_fraction", check_real(label("crowded_fraction"), self.crowded_fraction, 0, 1))
        object.__setattr__(self, "hidden_sizes", check_int_list(label("hidden_sizes"), self.hidden_sizes, 1, 4096))
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"{label('env_kwargs')}={self.env_kwargs!r}: must be a mapping of RoverConfig fields")
        if not isinstance(self.evolution, EvolutionConfig):
            raise ValueError(f"{label('evolution')}={self.evolution!r}: must be a mapping of EvolutionConfig fields")

    @property
    def generation_cap(self) -> int:
        """max_generations, set (to generations when not given) by the checks."""
        return int(self.max_generations or self.generations)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillHyperparams:
        data = dict(data)
        if "evolution" in data:
            data["evolution"] = EvolutionConfig.from_dict(data["evolution"])
        return dataclass_from_dict(cls, data, "skills hyperparameters")

    @staticmethod
    def fix_generations(data: dict[str, Any], generations: int) -> None:
        """Set a hyperparameter mapping to a fixed count: `generations` each, the gate evolving on
        no further (`max_generations` the same) and no restart."""
        data["generations"] = data["max_generations"] = generations
        data["restarts"] = 0

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out


def skill_inputs(config: RoverConfig, kind: int, hp: SkillHyperparams) -> list[int]:
    """The observation indices the skill of `kind` reads: every sensor, only the four quadrant
    sensors of its own POI type ("own_type"), or those and the four rover sensors."""
    if hp.inputs == "all_sensors":
        return list(range(config.n_sensors))
    rovers = list(range(N_QUADRANTS * config.n_poi_types, config.n_sensors))
    return arrival_sensor(config, kind)[0] + (rovers if hp.inputs == "own_type_and_rovers" else [])


def layer_sizes(config: RoverConfig, kind: int, hp: SkillHyperparams) -> list[int]:
    return [len(skill_inputs(config, kind, hp)), *hp.hidden_sizes, 2]


def skill_option(config: RoverConfig, kind: int, params: np.ndarray, hp: SkillHyperparams) -> Option:
    """Freeze evolved parameters into an Option that ends on arrival at a POI of `kind`."""
    policy = MLPPolicy.from_flat(params, layer_sizes(config, kind, hp), input_indices=skill_inputs(config, kind, hp))
    indices, threshold = arrival_sensor(config, kind)
    return Option(
        policy, name=f"to_type_{kind}", max_steps=hp.option_max_steps, termination=SensorThreshold(indices, threshold)
    )


def validation_starts(
    config: RoverConfig, kind: int, hp: SkillHyperparams, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[slice]]:
    """The gate's fixed starts: positions [E, N, 2], headings [E, N], the reachable rovers
    [E, N] and the env slices of its whole-world and crowded parts (the non-empty ones)."""
    positions, headings = training_starts(
        config, kind, hp.n_validation_envs, np.random.default_rng([seed, kind, 1]), hp.crowded_fraction
    )
    reachable = reachable_rovers(config, kind, positions, headings)
    if not reachable.any():
        raise ValueError(
            f"skill to_type_{kind}: from none of the {hp.n_validation_envs} validation starts can a rover "
            f"arrive within max_cycles={config.max_cycles} steps"
        )
    n_crowded = n_crowded_starts(hp.n_validation_envs, hp.crowded_fraction)
    n_world = hp.n_validation_envs - n_crowded
    parts = [part for part, size in ((slice(0, n_world), n_world), (slice(n_world, None), n_crowded)) if size]
    return positions, headings, reachable, parts


def step_score(config: RoverConfig, kind: int, hp: SkillHyperparams, start_positions: np.ndarray) -> StepScore:
    """The per-step fitness (hp.fitness) [B] of the envs reset to start_positions [B, N, 2]."""
    if hp.fitness == "any_poi":
        return lambda obs, reward, info: type_reward(config, info["positions"], kind)
    targets = nearest_poi_of_kind(config, start_positions, kind)
    return lambda obs, reward, info: nearest_poi_reward(config, info["positions"], targets)


def evolve_skill(config: RoverConfig, kind: int, hp: SkillHyperparams, seed: int, ticks: Any = None) -> dict[str, Any]:
    """Evolve the skill for POI type `kind`: `hp.generations`, then on while the best validated
    reach (of the reachable rovers) is under `hp.reach_goal`, up to `hp.max_generations`; still
    under it, again from a fresh population, up to `hp.restarts` times. Returns its parameters,
    validation and test reach, generations (all attempts), restarts and per-generation history."""
    rng = np.random.default_rng([seed, kind])
    evo = hp.evolution
    sizes = layer_sizes(config, kind, hp)
    pop_size, per = evo.population_size, hp.envs_per_individual
    core = BatchedRoverCore(config, n_envs=pop_size * per)
    population = initial_population(n_params(sizes), evo, rng)
    val_pos, val_head, val_reachable, val_parts = validation_starts(config, kind, hp, seed)
    inputs = skill_inputs(config, kind, hp)

    def validated(generation: int) -> bool:
        return generation % hp.validate_every == 0 or generation + 1 in (hp.generations, hp.generation_cap)

    history: list[dict[str, float]] = []
    best = {"params": population[0].copy(), "validation": -1.0, "generation": -1}
    start = time.perf_counter()
    generation = attempt = 0
    while True:
        under_goal = best["validation"] < hp.reach_goal
        if not (generation < hp.generations or (under_goal and generation < hp.generation_cap)):
            if not under_goal or attempt == hp.restarts:
                break
            # The gate's last resort: a fresh population (its own stream) for a skill still under the goal.
            attempt, generation = attempt + 1, 0
            population = initial_population(n_params(sizes), evo, np.random.default_rng([seed, kind, 3, attempt]))
        pos, head = training_starts(config, kind, per, rng, hp.crowded_fraction)
        reset = {"positions": np.tile(pos, (pop_size, 1, 1)), "headings": np.tile(head, (pop_size, 1))}
        score = step_score(config, kind, hp, reset["positions"])
        fitness = shared_policy_scores(core, population, sizes, score, input_indices=inputs, reset_kwargs=reset).mean(
            axis=1
        )
        row = {
            "attempt": attempt,
            "generation": len(history),  # over all attempts
            "best_fitness": float(fitness.max()),
            "mean_fitness": float(fitness.mean()),
            "validation_reach": float("nan"),
            "seconds": time.perf_counter() - start,
        }
        if validated(generation):
            elite = population[int(np.argmax(fitness))]
            option = skill_option(config, kind, elite, hp)
            reach = worst_part_reach(config, option, kind, val_pos, val_head, val_reachable, val_parts)
            row["validation_reach"] = reach
            if reach > best["validation"]:
                best = {"params": elite.copy(), "validation": reach, "generation": len(history)}
        history.append(row)
        population = next_generation(population, fitness, evo, rng)
        generation += 1
        if ticks is not None:
            ticks.put(1)
    return {
        "kind": kind,
        "params": best["params"],
        "validation_reach": best["validation"],
        "best_generation": best["generation"],
        "generations": len(history),
        "restarts": attempt,
        "test_reach": reach_by_start_kind(  # a stream no generation or validation drew from
            config,
            skill_option(config, kind, best["params"], hp),
            kind,
            hp.n_test_envs,
            np.random.default_rng([seed, kind, 2]),
        ),
        "history": history,
        "seconds": time.perf_counter() - start,
    }


def worst_part_reach(
    config: RoverConfig,
    option: Option,
    kind: int,
    positions: np.ndarray,
    headings: np.ndarray,
    reachable: np.ndarray,
    parts: list[slice],
) -> float:
    """The lowest reach, among the reachable rovers, over the parts (env slices) of the starts
    [E, N, 2]: whole-world and crowded starts must each meet the goal, not only their mix."""
    inside = run_skill(config, option, kind, positions, headings)[-1]
    return min(float(inside[part][reachable[part]].mean()) for part in parts if reachable[part].any())


def skills_summary(results: list[dict[str, Any]], hp: SkillHyperparams) -> str:
    """One line: each skill's test reach of the reachable rovers (whole-world / crowded starts),
    its generations, and the skills whose validated reach stayed under the goal."""
    reach = ", ".join(
        f"{r['test_reach']['world_of_reachable']:.3f}/{r['test_reach']['crowded_of_reachable']:.3f}" for r in results
    )
    line = (
        f"skills: test reach of the reachable rovers per type (world/crowded) [{reach}], "
        f"generations {[r['generations'] for r in results]}, restarts {[r['restarts'] for r in results]}, "
        f"slowest skill {max(r['seconds'] for r in results):.1f} s"
    )
    if hp.reach_goal > 0:
        short = [f"to_type_{r['kind']}" for r in results if r["validation_reach"] < hp.reach_goal]
        line += f"; under the validation goal {hp.reach_goal:g} at {hp.generation_cap}: {', '.join(short) or 'none'}"
    return line


def _evolve_worker(args: tuple) -> dict[str, Any]:
    config_dict, kind, hp_dict, seed, ticks = args
    return evolve_skill(RoverConfig.from_dict(config_dict), kind, SkillHyperparams.from_dict(hp_dict), seed, ticks)


def train_skills(
    config: RoverConfig, hp: SkillHyperparams, seed: int, workers: int = 2, progress: bool = True
) -> tuple[OptionLibrary, list[dict[str, Any]]]:
    """Evolve one skill per POI type (in `workers` processes) and freeze them into a library."""
    kinds = list(range(config.n_poi_types))
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ctx.Pool(min(workers, len(kinds))) as pool:
        ticks = manager.Queue()
        jobs = [(config.to_dict(), k, hp.to_dict(), seed, ticks) for k in kinds]
        pending = pool.map_async(_evolve_worker, jobs)
        with progress_bar(
            total=hp.generations * len(kinds), desc="evolving skills", unit="gen", disable=not progress
        ) as bar:
            while not pending.ready() or not ticks.empty():
                try:
                    ticks.get(timeout=0.2)
                    bar.update(1)
                    if bar.total is not None and bar.n > bar.total:  # the gate evolves a skill on, or restarts it
                        bar.total = hp.generation_cap * len(kinds) * (1 + hp.restarts)
                except queue.Empty:  # the manager's proxy re-raises the queue's own Empty
                    pass
        results = sorted(pending.get(), key=lambda r: r["kind"])
    options = [skill_option(config, r["kind"], r["params"], hp) for r in results]
    face = MultiRoverParallelEnv(config)
    agent = face.possible_agents[0]
    training = {
        "seed": seed,
        "hyperparams": hp.to_dict(),
        "validation_reach": [r["validation_reach"] for r in results],
        "test_reach": [r["test_reach"] for r in results],
        "reach_goal": hp.reach_goal,
        "generations": [r["generations"] for r in results],
        "best_generation": [r["best_generation"] for r in results],
        "restarts": [r["restarts"] for r in results],
        "seconds": [r["seconds"] for r in results],
    }
    library = OptionLibrary(
        options,
        observation_space=face.observation_space(agent),
        action_space=face.action_space(agent),
        env_config=config.to_dict(),
        training=training,
    )
    return library, results
