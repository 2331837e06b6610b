"""Neuroevolution of MLP populations: flat parameter vectors, Gaussian mutation, tournaments.

The thesis' operators (Algorithm 1): each weight mutated with probability `mutation_prob`
by adding N(0, mutation_sigma); parents picked by tournaments on random pairs; the elite
kept unchanged. Everything works on a [P, n_params] array, so evaluation can be batched.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from options_rl.config_utils import dataclass_from_dict
from options_rl.validation import check_int, check_real


@dataclass(frozen=True)
class EvolutionConfig:
    population_size: int = 50
    mutation_prob: float = 0.1
    mutation_sigma: float = 0.2
    n_elite: int = 1
    init_sigma: float = 2.0  # large initial weights: the rovers' 1/d sensors are small far from anything

    def __post_init__(self) -> None:
        def setv(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        setv("population_size", check_int("EvolutionConfig.population_size", self.population_size, 2, 1_000_000))
        setv("mutation_prob", check_real("EvolutionConfig.mutation_prob", self.mutation_prob, 0.0, 1.0))
        setv("mutation_sigma", check_real("EvolutionConfig.mutation_sigma", self.mutation_sigma, 0.0, 1e6))
        setv(
            "n_elite",
            check_int("EvolutionConfig.n_elite", self.n_elite, 0, self.population_size - 1, " (population_size - 1)"),
        )
        setv("init_sigma", check_real("EvolutionConfig.init_sigma", self.init_sigma, 0.0, 1e6, low_open=True))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EvolutionConfig:
        """The config of a dict, each value checked; unknown keys are refused by name."""
        return dataclass_from_dict(cls, data)


def initial_population(n_params: int, config: EvolutionConfig, rng: np.random.Generator) -> np.ndarray:
    """The first generation: every parameter drawn from N(0, config.init_sigma).

    Args:
        n_params: parameters per individual.
        config: population_size and init_sigma.
        rng: the generator to draw with.

    Returns:
        [population_size, n_params].
    """
    return rng.normal(0.0, config.init_sigma, size=(config.population_size, n_params))


def mutate(params: np.ndarray, prob: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """A copy of params where each entry, with probability `prob`, gets N(0, sigma) added.

    Args:
        params: [..., n_params] one or more individuals.
        prob: the chance that an entry mutates (the thesis: 0.1).
        sigma: the mutation's standard deviation (the thesis: 0.2).
        rng: the generator to draw with.

    Returns:
        The mutated copy, of params' shape.
    """
    mask = rng.random(params.shape) < prob
    return params + mask * rng.normal(0.0, sigma, size=params.shape)


def tournament_select(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of n parents, each the fitter of a uniformly random pair (ties: the first).

    Args:
        fitness: [P] one value per individual.
        n: how many parents.
        rng: the generator to draw with.

    Returns:
        [n] indices into the population.
    """
    pairs = rng.integers(0, len(fitness), size=(n, 2))
    first_wins = fitness[pairs[:, 0]] >= fitness[pairs[:, 1]]
    return np.where(first_wins, pairs[:, 0], pairs[:, 1])


def elite_indices(fitness: np.ndarray, n_elite: int) -> np.ndarray:
    """The n_elite fittest, best first (stable for ties).

    Args:
        fitness: [P] one value per individual.
        n_elite: how many to keep.

    Returns:
        [n_elite] indices into the population.
    """
    return np.argsort(-fitness, kind="stable")[:n_elite]


def next_generation(
    population: np.ndarray, fitness: np.ndarray, config: EvolutionConfig, rng: np.random.Generator
) -> np.ndarray:
    """The elite unchanged in the first rows, then mutated tournament winners.

    Args:
        population: [P, n_params].
        fitness: [P] its fitness.
        config: the elite size, mutation rate and sigma.
        rng: the generator to draw with.

    Returns:
        [P, n_params], the next generation.
    """
    if fitness.shape != (len(population),):
        raise ValueError(f"fitness has shape {fitness.shape}, expected ({len(population)},)")
    if not np.isfinite(fitness).all():
        raise ValueError("fitness contains NaN or inf")
    elite = population[elite_indices(fitness, config.n_elite)]
    parents = population[tournament_select(fitness, len(population) - config.n_elite, rng)]
    children = mutate(parents, config.mutation_prob, config.mutation_sigma, rng)
    return np.concatenate([elite, children], axis=0)
