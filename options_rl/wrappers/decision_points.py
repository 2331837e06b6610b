"""The semi-MDP, in one place: what a BatchedOptionRunner speaks (its decision modes and their
defaults, the sync events that make every agent of an env choose again, and the DecisionPoint
each reset and step returns). Every face runs it: `BatchedOptionRunner` (B envs x N agents),
`ParallelOptionWrapper` (PettingZoo, B = 1), `OptionWrapper` (Gymnasium, B = N = 1) and the
selectors built from an env.

One semi-MDP, with these defaults everywhere:
- decisions: "termination" (an agent chooses again when its option ends: its termination
  fires, its `max_steps` pass, or the episode ends); "fixed" (the thesis) makes every agent
  choose together every `period` primitive steps;
- termination trigger: "enter" (a termination fires when its predicate turns true: an option
  started inside its own termination region runs on until `max_steps`); "level" ends it
  whenever the predicate holds after a step (the textbook beta(s));
- gamma: 1.0 (undiscounted, the thesis); an option of k steps returns sum_j gamma^j r_j and
  is discounted by gamma^k, with k in `option_duration`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DECISION_MODES = ("fixed", "termination")
TERMINATION_TRIGGERS = ("enter", "level")
DEFAULT_DECISION_MODE = "termination"
DEFAULT_TERMINATION_TRIGGER = "enter"
DEFAULT_GAMMA = 1.0
SyncEvent = Callable[[np.ndarray, np.ndarray, dict[str, Any]], np.ndarray]


class ObservationChanged:
    """Sync event: fires for env b when obs[b, :, indices] changed in the last primitive step
    (for the rover domain: the one-hot of the next type needed, i.e. the sequence advanced).

    Args:
        indices: the observation entries watched.
    """

    def __init__(self, indices: Sequence[int]) -> None:
        self.indices = np.asarray(indices, dtype=np.int64)

    def __call__(self, prev_obs: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        idx = self.indices
        return np.any(prev_obs[..., idx] != obs[..., idx], axis=(1, 2))


@dataclass
class DecisionPoint:
    """Where the agents stand after `reset` or `step`.

    Attributes:
        obs: [B, N, *obs shape] the agents' observations now.
        needs_decision: [B, N] agents that choose now (their option ended, alive, episode not over).
        option_return: [B, N] each ended option's return, discounted with gamma over the option.
        option_duration: [B, N] each ended option's primitive steps k.
        done: [B] terminated | truncated: the env's episode is over.
        episode_return: [B] the undiscounted team reward (mean over agents) so far.
        info: the last primitive step's info.
        steps: primitive steps taken by this call.
        terminated: [B] the task ended (no bootstrapping).
        truncated: [B] a time limit cut it (bootstrap through it).
        team_return: [B] this call's team reward, discounted from the call's start.
        ended: [B, N] options that ended at this point (a transition to record).
        alive: [B, N] agents still in their episode.
        agent_terminal: [B, N] an ended option's agent may not be bootstrapped from (its task ended).
        next_obs: [B, N, *obs shape] where each ended option ended (an env's final observation,
            before any auto-reset).
    """

    obs: np.ndarray
    needs_decision: np.ndarray
    option_return: np.ndarray
    option_duration: np.ndarray
    done: np.ndarray
    episode_return: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)
    steps: int = 0
    terminated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    truncated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    team_return: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ended: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    alive: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    agent_terminal: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    next_obs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))


class Segment:
    """The state of one BatchedOptionRunner.step call, from decision point to decision point: observations now [B, N, D], which envs still run [B],
    primitive steps so far, the team's discounted return [B] and which agents left by
    termination [B, N]."""

    def __init__(self, obs: np.ndarray, active: np.ndarray, n_envs: int, shape: tuple[int, int]) -> None:
        self.obs, self.active, self.steps = obs, active, 0
        self.team_return = np.zeros(n_envs)
        self.team_discount = 1.0
        self.agent_terminal = np.zeros(shape, dtype=bool)

    def add_team_reward(self, team_reward: np.ndarray, gamma: float) -> None:
        self.team_return += self.team_discount * team_reward
        self.team_discount *= gamma
