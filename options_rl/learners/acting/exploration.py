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

    Two kinds of team are drawn during the episode instead, at every point where all of an env's
    agents decide together (the episode's start, and for event-timed decisions every event that
    ends all their options), to hold one random option until the env's next such point:
    - with `team_at_joint_decisions`, with probability `p_team` a random group of 2..N agents;
    - with `p_sub_team` > 0, with that probability a sub-team: a random agent and every agent
      whose last option was its own (`shared_option_group`), so the agents that went somewhere
      together leave together for somewhere else (none at the start, where nobody has chosen)."""

    explorer: np.ndarray
    option: np.ndarray
    start: np.ndarray
    end: np.ndarray
    team_at_joint_decisions: bool = False
    p_team: float = 0.0
    p_sub_team: float = 0.0
    n_options: int = 0
    team_group: np.ndarray | None = None  # [B, N] bool: the group holding team_option now
    team_option: np.ndarray | None = None  # [B]
    last_choice: np.ndarray | None = None  # [B, N] each agent's last option (-1: none yet)

    @property
    def draws_at_joint_decisions(self) -> bool:
        """Whether teams are drawn as the episode runs (at the points where all agents decide)."""
        return self.team_at_joint_decisions or self.p_sub_team > 0

    def forced(self, t: int) -> np.ndarray:
        """[B, N] bool: agents whose choice the plan fixes at primitive step t (the windows only)."""
        return self.explorer & (t >= self.start) & (t < self.end)

    def holds(
        self, t: int, deciding: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The agents whose choice the plan fixes at step t [B, N] and the options it fixes
        [B, N]. Where teams are drawn at joint decisions, `deciding` [B, N] (the agents choosing
        now) and `rng` draw a new team where all of an env's agents decide."""
        forced, option = self.forced(t), self.option
        if not self.draws_at_joint_decisions:
            return forced, option
        if deciding is None or rng is None:
            raise ValueError("team exploration at joint decisions needs the deciding agents and a generator")
        n_envs, n_agents = forced.shape
        if self.team_group is None or self.team_option is None:
            self.team_group = np.zeros((n_envs, n_agents), dtype=bool)
            self.team_option = np.zeros(n_envs, dtype=np.int64)
        if self.p_sub_team > 0 and self.last_choice is None:  # only sub-teams read the last options
            self.last_choice = np.full((n_envs, n_agents), -1, dtype=np.int64)
        joint = deciding.all(axis=1)
        if joint.any():
            k = int(joint.sum())
            if self.team_at_joint_decisions:
                teams = rng.random(k) < self.p_team
                size = rng.integers(2, n_agents + 1, k)
                member = rng.random((k, n_agents)).argsort(axis=1) < size[:, None]
            else:
                assert self.last_choice is not None
                last = self.last_choice[joint]
                teams = (rng.random(k) < self.p_sub_team) & (last >= 0).all(axis=1)
                member = shared_option_group(last, rng.integers(0, n_agents, k))
            self.team_group[joint] = teams[:, None] & member
            self.team_option[joint] = rng.integers(0, self.n_options, k)
        group = self.team_group
        return forced | group, np.where(group, self.team_option[:, None], option)

    def note_choices(self, choices: np.ndarray, deciding: np.ndarray | None) -> None:
        """Keep the options [B, N] that the deciding agents [B, N] (None: all) chose: the last
        options that sub-teams are formed from."""
        if self.last_choice is not None:
            self.last_choice = np.where(True if deciding is None else deciding, choices, self.last_choice)


def shared_option_group(last_choice: np.ndarray, leader: np.ndarray) -> np.ndarray:
    """[E, N] bool: in each env, the agents whose last option (last_choice [E, N]) is that of its
    leader (leader [E], an agent index): the sub-team that ran one option together, the leader
    included."""
    return last_choice == last_choice[np.arange(len(leader)), leader][:, None]


def committed_plan(
    rng: np.random.Generator,
    shape: tuple[int, int],
    n_options: int,
    horizon: int,
    p_agent: float,
    p_team: float,
    team_timing: str = "window",
    p_sub_team: float = 0.0,
) -> ExplorationPlan | None:
    """Committed exploration: with probability `p_agent` an agent explores this episode by holding
    one random option at every decision inside a random window of primitive steps. Team-coordinated
    exploration: in an env, with probability `p_team`, a random group of 2..N agents holds one
    random option together, over one random window ("window") or from each point where all the
    env's agents decide to the next ("joint_decisions", drawn as the episode runs). Sub-team
    exploration: at each such point, with probability `p_sub_team`, the agents that shared an
    option hold a new one together (see ExplorationPlan). None when all three are 0."""
    if team_timing not in TEAM_TIMINGS:
        raise ValueError(f"team_timing={team_timing!r}: expected one of {TEAM_TIMINGS}")
    if p_sub_team > 0 and p_team > 0 and team_timing == "joint_decisions":
        raise ValueError(
            f"p_sub_team={p_sub_team!r} with team_timing='joint_decisions': both would draw a team at the "
            "same points; time the team exploration by windows, or use one of them"
        )
    if p_agent <= 0 and p_team <= 0 and p_sub_team <= 0:
        return None
    start = rng.integers(0, horizon, shape)
    plan = ExplorationPlan(
        explorer=rng.random(shape) < p_agent,
        option=rng.integers(0, n_options, shape),
        start=start,
        end=start + 1 + rng.integers(0, horizon, shape),
        p_sub_team=float(p_sub_team),
        n_options=n_options,
    )
    team = p_team > 0 and shape[1] >= 2  # one agent forms no team: its committed exploration is all
    if team and team_timing == "joint_decisions":
        plan.team_at_joint_decisions, plan.p_team = True, p_team
    elif team:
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
        plan.note_choices(choices, deciding)
    return choices
