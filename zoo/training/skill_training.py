"""Wiring of skill evolution (thesis Algorithm 1) on the multi-rover domain.

One skill per POI type: every rover of the team runs the same candidate MLP, the fitness
is the thesis' eq. 8 (fraction of rovers within the radius of that type, averaged over
steps), starts are random over the world or crowded at POIs of other types. The elite is
validated every few generations on fixed starts; the best validated one becomes the skill.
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
from options_rl.envs.multi_rover.multi_rover_v0 import MultiRoverParallelEnv
from options_rl.envs.multi_rover.skills import arrival_sensor, training_starts, type_reward
from options_rl.evolution import EvolutionConfig, initial_population, next_generation
from options_rl.evolution.rollouts import shared_policy_scores
from options_rl.options import MLPPolicy, Option, OptionLibrary, SensorThreshold
from options_rl.options.mlp import n_params
from options_rl.validation import check_int, check_int_list, check_real
from options_rl.zoo.runs.progress import progress_bar
from options_rl.zoo.training.skill_eval import reach_rate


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
        ):
            object.__setattr__(self, name, check_int(label(name), getattr(self, name), 1, high))
        object.__setattr__(self, "crowded_fraction", check_real(label("crowded_fraction"), self.crowded_fraction, 0, 1))
        object.__setattr__(self, "hidden_sizes", check_int_list(label("hidden_sizes"), self.hidden_sizes, 1, 4096))
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"{label('env_kwargs')}={self.env_kwargs!r}: must be a mapping of RoverConfig fields")
        if not isinstance(self.evolution, EvolutionConfig):
            raise ValueError(f"{label('evolution')}={self.evolution!r}: must be a mapping of EvolutionConfig fields")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SkillHyperparams:
        data = dict(data)
        if "evolution" in data:
            data["evolution"] = EvolutionConfig.from_dict(data["evolution"])
        return dataclass_from_dict(cls, data, "skills hyperparameters")

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out


def layer_sizes(config: RoverConfig, hp: SkillHyperparams) -> list[int]:
    return [config.n_sensors, *hp.hidden_sizes, 2]


def skill_option(config: RoverConfig, kind: int, params: np.ndarray, hp: SkillHyperparams) -> Option:
    """Freeze evolved parameters into an Option that ends on arrival at a POI of `kind`."""
    policy = MLPPolicy.from_flat(params, layer_sizes(config, hp), input_indices=range(config.n_sensors))
    indices, threshold = arrival_sensor(config, kind)
    return Option(
        policy, name=f"to_type_{kind}", max_steps=hp.option_max_steps, termination=SensorThreshold(indices, threshold)
    )


def evolve_skill(config: RoverConfig, kind: int, hp: SkillHyperparams, seed: int, ticks: Any = None) -> dict[str, Any]:
    """Evolve the skill for POI type `kind`. Returns its parameters and per-generation history."""
    rng = np.random.default_rng([seed, kind])
    evo = hp.evolution
    sizes = layer_sizes(config, hp)
    pop_size, per = evo.population_size, hp.envs_per_individual
    core = BatchedRoverCore(config, n_envs=pop_size * per)
    population = initial_population(n_params(sizes), evo, rng)
    val_pos, val_head = training_starts(
        config, kind, hp.n_validation_envs, np.random.default_rng([seed, kind, 1]), hp.crowded_fraction
    )
    inputs = list(range(config.n_sensors))

    def score(obs, reward, info):
        return type_reward(config, info["positions"], kind)

    history: list[dict[str, float]] = []
    best = {"params": population[0].copy(), "validation": -1.0, "generation": -1}
    start = time.perf_counter()
    for generation in range(hp.generations):
        pos, head = training_starts(config, kind, per, rng, hp.crowded_fraction)
        reset = {"positions": np.tile(pos, (pop_size, 1, 1)), "headings": np.tile(head, (pop_size, 1))}
        fitness = shared_policy_scores(core, population, sizes, score, input_indices=inputs, reset_kwargs=reset).mean(
            axis=1
        )
        row = {
            "generation": generation,
            "best_fitness": float(fitness.max()),
            "mean_fitness": float(fitness.mean()),
            "validation_reach": float("nan"),
            "seconds": time.perf_counter() - start,
        }
        if generation % hp.validate_every == 0 or generation == hp.generations - 1:
            elite = population[int(np.argmax(fitness))]
            reach = reach_rate(config, skill_option(config, kind, elite, hp), kind, val_pos, val_head)
            row["validation_reach"] = reach
            if reach > best["validation"]:
                best = {"params": elite.copy(), "validation": reach, "generation": generation}
        history.append(row)
        population = next_generation(population, fitness, evo, rng)
        if ticks is not None:
            ticks.put(1)
    return {
        "kind": kind,
        "params": best["params"],
        "validation_reach": best["validation"],
        "best_generation": best["generation"],
        "history": history,
        "seconds": time.perf_counter() - start,
    }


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
        "best_generation": [r["best_generation"] for r in results],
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
