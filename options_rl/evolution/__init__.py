"""Neuroevolution of MLP populations (batched), for skills and for CCEA baselines."""

from options_rl.evolution.batched_mlp import per_agent_forward, population_forward
from options_rl.evolution.neuroevolution import (
    EvolutionConfig,
    elite_indices,
    initial_population,
    mutate,
    next_generation,
    tournament_select,
)

__all__ = [
    "EvolutionConfig",
    "elite_indices",
    "initial_population",
    "mutate",
    "next_generation",
    "per_agent_forward",
    "population_forward",
    "tournament_select",
]
