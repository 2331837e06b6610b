"""Typed transition batches that the semi-MDP collector hands to the learners."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AgentTransitions:
    """M per-agent option decisions (for independent learners).

    agent [M] int; observations [M, D] at the decision; options [M] int; returns [M] the
    option's discounted reward (SMDP) or the discounted return to the episode's end (MC);
    durations [M] primitive steps the option ran; next_observations [M, D] where it ended;
    terminal [M] bool: no bootstrapping from next_observations (the task ended there).
    """

    agent: np.ndarray
    observations: np.ndarray
    options: np.ndarray
    returns: np.ndarray
    durations: np.ndarray
    next_observations: np.ndarray
    terminal: np.ndarray

    def __len__(self) -> int:
        return len(self.agent)

    def of_agent(self, agent: int) -> AgentTransitions:
        sel = self.agent == agent
        return AgentTransitions(*(getattr(self, name)[sel] for name in self.__dataclass_fields__))


@dataclass(frozen=True)
class TeamTransitions:
    """M team decision points (for value mixers).

    observations [M, N, D]: every agent's observation at its last decision; options [M, N]:
    the options then running; states [M, S]: the global state (S = 1, zeros, without one);
    returns [M]: the team's return from this decision point on, discounted from its own time;
    alive [M, N] bool: which agents were still in the episode (the mixers give a departed
    agent's Q-value zero weight, as PyMARL feeds dead agents zeros).

    The step to the env's next team point (for TD targets; None where not collected):
    rewards [M] the team's reward in between, discounted from this point's time; durations
    [M] its primitive steps; next_observations [M, N, D], next_options [M, N], next_alive
    [M, N] and next_states [M, S] as above at the next point; next_deciding [M, N] bool the
    agents that choose there (the others go on with their options); terminal [M] bool:
    nothing follows (the episode ended, or was cut where truncation is the task's end).
    """

    observations: np.ndarray
    options: np.ndarray
    states: np.ndarray
    returns: np.ndarray
    alive: np.ndarray
    rewards: np.ndarray | None = None
    durations: np.ndarray | None = None
    next_observations: np.ndarray | None = None
    next_options: np.ndarray | None = None
    next_deciding: np.ndarray | None = None
    next_alive: np.ndarray | None = None
    next_states: np.ndarray | None = None
    terminal: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.returns)
