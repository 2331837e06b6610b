"""How the selectors explore: epsilon-greedy choices, and plans in which one agent, or a group
of agents together, holds one random option over a window of primitive steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEAM_TIMINGS = ("window", "joint_decisions")


@dataclass
class ExplorationPlan:
    """Per env and agent [B, N]: whether the agent explores this episode, the option it holds,
    and the window [start, end) of primitive steps in which it holds it.

    With `team_at_joint_decisions`, the team part is drawn during the episode instead: at every
    point where all of an env's agents decide together (the episode's start, and for event-timed
    decisions every event that ends all their options), with probability `p_team` a random group
    of 2..N agents holds one random option until the env's next such point."""

    explorer: np.ndarray
    option: np.ndarray
    start: np.ndarray
    end: np.ndarray
    team_at_joint_decisions: bool = False
    p_team: float = 0.0
    n_options: int = 0
    team_group: np.ndarray | None = None  # [B, N] bool: the group holding team_option now
    team_option: np.ndarray | None = None  # [B]

    def forced(self, t: int) -> np.ndarray:
        """[B, N] bool: agents whose choice the plan fixes at primitive step t (the windows only)."""
        return self.explorer & (t >= self.start) & (t < self.end)

    def holds(
        self, t: int, deciding: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The agents whose choice the plan fixes at step t [B, N] and the options it fixes
        [B, N]. With team_at_joint_decisions, `deciding` [B, N] (the agents choosing now) and
        `rng` draw a new team where all of an env's agents decide."""
        forced, option = self.forced(t), self.option
        if not self.team_at_joint_decisions:
            return forced, option
        if deciding is None or rng is None:
            raise ValueError("team exploration at joint decisions needs the deciding agents and a generator")
        n_envs, n_agents = forced.shape
        if self.team_group is None or self.team_option is None:
            self.team_group = np.zeros((n_envs, n_agents), dtype=bool)
            self.team_option = np.zeros(n_envs, dtype=np.int64)
        joint = deciding.all(axis=1)
        if joint.any():
            k = int(joint.sum())
            teams = rng.random(k) < self.p_team
            size = rng.integers(2, n_agents + 1, k)
            member = rng.random((k, n_agents)).argsort(axis=1) < size[:, None]
            self.team_group[joint] = teams[:, None] & member
            self.team_option[joint] = rng.integers(0, self.n_options, k)
        group = self.team_group
        return forced | group, np.where(group, self.team_option[:, None], option)


def committed_plan(
    rng: np.random.Generator,
    shape: tuple[int, int],
    n_options: int,
    horizon: int,
    p_agent: float,
    p_team: float,
    team_timing: str = "window",
) -> ExplorationPlan | None:
    """Committed exploration: with probability `p_agent` an agent explores this episode by holding
    one random option at every decision inside a random window of primitive steps. Team-coordinated
    exploration: in an env, with probability `p_team`, a random group of 2..N agents holds one
    random option together, over one random window ("window") or from each point where all the
    env's agents decide to the next ("joint_decisions", drawn as the episode runs: see
    ExplorationPlan). None when both are 0."""
    if team_timing not in TEAM_TIMINGS:
        raise ValueError(f"team_timing={team_timing!r}: expected one of {TEAM_TIMINGS}")
    if p_agent <= 0 and p_team <= 0:
        return None
    start = rng.integers(0, horizon, shape)
    plan = ExplorationPlan(
        explorer=rng.random(shape) < p_agent,
        option=rng.integers(0, n_options, shape),
        start=start,
        end=start + 1 + rng.integers(0, horizon, shape),
    )
    if p_team > 0 and team_timing == "joint_decisions":
        plan.team_at_joint_decisions, plan.p_team, plan.n_options = True, p_team, n_options
    elif p_team > 0:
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


def masked_max(q: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """max over the last axis among the allowed options (mask [..., K] bool, None: all); 0 where
    none is allowed (nothing to bootstrap from, as at a terminal state)."""
    if mask is None:
        return q.max(axis=-1)
    mask = np.asarray(mask, dtype=bool)
    return np.where(mask.any(axis=-1), np.where(mask, q, -np.inf).max(axis=-1), 0.0)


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
    deciding: np.ndarray | None = None,
) -> np.ndarray:
    """Choices [B, N] from Q-values [B, N, K]: greedy, a random option with probability epsilon,
    and the plan's option where the plan holds one at step t (if the mask allows it).
    `deciding` [B, N]: the agents choosing now (a plan with team_at_joint_decisions needs it)."""
    n_options = q.shape[-1]
    choices = masked_argmax(q, mask)
    random = rng.random(choices.shape) < epsilon
    choices = np.where(random, random_allowed(rng, choices.shape, n_options, mask), choices)
    if plan is not None:
        forced, option = plan.holds(t, deciding, rng)
        if mask is not None:
            forced &= np.take_along_axis(mask, option[..., None], axis=-1)[..., 0]
        choices = np.where(forced, option, choices)
    return choices
