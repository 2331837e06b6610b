"""How the selectors explore: epsilon-greedy choices, and plans in which one agent, or a group
of agents together, holds one random option over a window of primitive steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ExplorationPlan:
    """Per env and agent [B, N]: whether the agent explores this episode, the option it holds,
    and the window [start, end) of primitive steps in which it holds it."""

    explorer: np.ndarray
    option: np.ndarray
    start: np.ndarray
    end: np.ndarray

    def forced(self, t: int) -> np.ndarray:
        """[B, N] bool: agents whose choice the plan fixes at primitive step t."""
        return self.explorer & (t >= self.start) & (t < self.end)


def committed_plan(
    rng: np.random.Generator, shape: tuple[int, int], n_options: int, horizon: int, p_agent: float, p_team: float
) -> ExplorationPlan | None:
    """Committed exploration: with probability `p_agent` an agent explores this episode by holding
    one random option at every decision inside a random window of primitive steps. Team-coordinated
    exploration: in an env, with probability `p_team`, a random group of 2..N agents holds one
    random option together over one random window. None when both are 0."""
    if p_agent <= 0 and p_team <= 0:
        return None
    start = rng.integers(0, horizon, shape)
    plan = ExplorationPlan(
        explorer=rng.random(shape) < p_agent,
        option=rng.integers(0, n_options, shape),
        start=start,
        end=start + 1 + rng.integers(0, horizon, shape),
    )
    if p_team > 0:
        n_envs, n_agents = shape
        teams = rng.random(n_envs) < p_team
        size = rng.integers(2, n_agents + 1, n_envs)
        member = rng.random(shape).argsort(axis=1) < size[:, None]
        group = teams[:, None] & member
        t0 = rng.integers(0, horizon, n_envs)
        shared_option = rng.integers(0, n_options, n_envs)
        shared_end = t0 + 1 + rng.integers(0, horizon, n_envs)
        plan.explorer |= group
        plan.option = np.where(group, shared_option[:, None], plan.option)
        plan.start = np.where(group, t0[:, None], plan.start)
        plan.end = np.where(group, shared_end[:, None], plan.end)
    return plan


def masked_argmax(q: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """argmax over the last axis among the allowed options (mask [..., K] bool, None: all)."""
    if mask is None:
        return q.argmax(axis=-1)
    return np.where(mask, q, -np.inf).argmax(axis=-1)


def random_allowed(
    rng: np.random.Generator, shape: tuple[int, ...], n_options: int, mask: np.ndarray | None
) -> np.ndarray:
    """A uniformly random option per entry [shape], among the allowed ones where a mask is given."""
    if mask is None:
        return rng.integers(0, n_options, shape)
    # Uniform among allowed options: the argmax of random keys, masked.
    keys = rng.random(shape + (n_options,))
    return np.where(mask, keys, -1.0).argmax(axis=-1)


def epsilon_greedy(
    q: np.ndarray,
    epsilon: float,
    rng: np.random.Generator,
    plan: ExplorationPlan | None = None,
    t: int = 0,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Choices [B, N] from Q-values [B, N, K]: greedy, a random option with probability epsilon,
    and the plan's option where the plan holds one at step t (if the mask allows it)."""
    n_options = q.shape[-1]
    choices = masked_argmax(q, mask)
    random = rng.random(choices.shape) < epsilon
    choices = np.where(random, random_allowed(rng, choices.shape, n_options, mask), choices)
    if plan is not None:
        forced = plan.forced(t)
        if mask is not None:
            forced &= np.take_along_axis(mask, plan.option[..., None], axis=-1)[..., 0]
        choices = np.where(forced, plan.option, choices)
    return choices
