"""Agent groups, in BenchMARL's manner (`group_map`): agents with the same observation and
action spaces form a group, each group has its own option library, and one batched env holds
every group.

    groups = AgentGroups.of_env(env)         # speaker: [speaker_0], listener: [listener_0]
    env = VectorParallelEnv([make_env] * 16)  # obs [B, N, D]: each agent's own, padded
    options = group_options({"speaker": speaker_lib, "listener": listener_lib}, env.groups)  # group_options.py
    model = OptionSelectors(env, options)     # per-agent selectors; mixers see every agent

Where agents differ, an agent's row of the batched observation is its own flattened observation
zero-padded to the largest group's D, followed by a one-hot of its group ([B, N, max D_g + G]).
The options of all groups form one list of K = sum of K_g options; an option of group g reads the
first D_g entries of a row, may start only where the row's group entry is set (an initiation
set, so selectors, explorers and baselines choose among their own group's options through the
masks they already use, as EPyMARL's `avail_actions`), and returns an action of its group's
space; the env casts each agent's action to its own space. Where every agent has the same
spaces there is one group and nothing is padded: the observations and options are as before.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["AgentGroups", "check_group_names"]


def _group_name(agents: Sequence[str]) -> str:
    """The name agents share before a trailing "_<number>" (speaker_0 -> speaker)."""
    stems = {re.sub(r"_\d+$", "", a) for a in agents}
    return stems.pop() if len(stems) == 1 else agents[0]


@dataclass(frozen=True)
class AgentGroups:
    """Which agents form which group, and the batched layout of their observations and actions.

    Attributes:
        agents: the N agents, in the env's order.
        names: the G group names.
        members: the agents of each group.
        observation_spaces: each group's observation space (a Box).
        action_spaces: each group's action space (Discrete or Box where G > 1).
    """

    agents: tuple[str, ...]
    names: tuple[str, ...]
    members: tuple[tuple[str, ...], ...]
    observation_spaces: tuple[spaces.Space, ...]
    action_spaces: tuple[spaces.Space, ...]

    @classmethod
    def of_env(cls, env: Any, group_map: Mapping[str, Sequence[str]] | None = None) -> AgentGroups:
        """The groups of a PettingZoo env: `group_map` (group name -> its agents) where given,
        else agents with equal spaces together, named by their common stem (speaker_0 -> speaker).

        Args:
            env: a PettingZoo ParallelEnv (its possible_agents and per-agent spaces).
            group_map: an explicit grouping of every agent; its agents must share their spaces.

        Returns:
            The groups, in the order of their first agents.
        """
        agents = tuple(env.possible_agents)
        spaces_of = {a: (env.observation_space(a), env.action_space(a)) for a in agents}
        if group_map is None:
            grouped: dict[int, list[str]] = {}
            keys: list[tuple[spaces.Space, spaces.Space]] = []
            for a in agents:
                index = next((k for k, key in enumerate(keys) if key == spaces_of[a]), len(keys))
                if index == len(keys):
                    keys.append(spaces_of[a])
                grouped.setdefault(index, []).append(a)
            member_lists = [grouped[k] for k in range(len(keys))]
            names = [_group_name(m) for m in member_lists]
            if len(set(names)) != len(names):
                names = [f"{n}_{k}" for k, n in enumerate(names)]
        else:
            names, member_lists = _checked_group_map(group_map, agents)
        for name, members in zip(names, member_lists):
            for a in members[1:]:
                if spaces_of[a] != spaces_of[members[0]]:
                    raise ValueError(
                        f"group {name!r}: agent {a!r} has spaces {spaces_of[a]}, agent {members[0]!r} has "
                        f"{spaces_of[members[0]]}: the agents of a group must share their spaces"
                    )
        groups = cls(
            agents,
            tuple(names),
            tuple(tuple(m) for m in member_lists),
            tuple(spaces_of[m[0]][0] for m in member_lists),
            tuple(spaces_of[m[0]][1] for m in member_lists),
        )
        groups._check_spaces()
        return groups

    # ------------------------------------------------------------------ layout
    @property
    def homogeneous(self) -> bool:
        """One group: observations and actions as the env gives them, nothing padded."""
        return len(self.names) == 1

    @cached_property
    def group_index(self) -> np.ndarray:
        """[N] int: each agent's group."""
        where = {a: g for g, members in enumerate(self.members) for a in members}
        return np.array([where[a] for a in self.agents], dtype=np.int64)

    def group_of(self, agent: str) -> str:
        """The name of `agent`'s group."""
        return self.names[int(self.group_index[self.agents.index(agent)])]

    @cached_property
    def obs_dims(self) -> tuple[int, ...]:
        """Each group's flattened observation size D_g."""
        return tuple(int(np.prod(s.shape or ())) for s in self.observation_spaces)

    @cached_property
    def one_hot_start(self) -> int:
        """The column where a padded row's group one-hot begins: the largest D_g."""
        return max(self.obs_dims)

    @cached_property
    def obs_dim(self) -> int:
        """D of a batched row: D_g for one group, else max D_g + G (the padding and the one-hot)."""
        return self.obs_dims[0] if self.homogeneous else self.one_hot_start + len(self.names)

    @cached_property
    def observation_space(self) -> spaces.Space:
        """One row's space: the group's own for one group, else a Box of the padded rows."""
        if self.homogeneous:
            return self.observation_spaces[0]
        low, high = np.zeros(self.obs_dim, np.float32), np.zeros(self.obs_dim, np.float32)
        for space, d in zip(self.observation_spaces, self.obs_dims):
            assert isinstance(space, spaces.Box)  # (_check_spaces)
            low[:d] = np.minimum(low[:d], np.asarray(space.low, np.float32).reshape(-1))
            high[:d] = np.maximum(high[:d], np.asarray(space.high, np.float32).reshape(-1))
        high[self.one_hot_start :] = 1.0
        return spaces.Box(low, high, dtype=np.float32)

    @cached_property
    def action_width(self) -> int:
        """Entries of a padded action where groups differ (Discrete: 1, Box: its size)."""
        return max(1 if isinstance(s, spaces.Discrete) else int(np.prod(s.shape or ())) for s in self.action_spaces)

    @cached_property
    def action_space(self) -> spaces.Space:
        """One agent's action as the runner fills it: the group's own for one group; for Discrete
        groups one integer (a Discrete covering all of them); else a Box of `action_width` values."""
        if self.homogeneous:
            return self.action_spaces[0]
        discrete = [s for s in self.action_spaces if isinstance(s, spaces.Discrete)]
        if len(discrete) == len(self.action_spaces):
            start = min(int(s.start) for s in discrete)
            stop = max(int(s.start) + int(s.n) for s in discrete)
            return spaces.Discrete(stop - start, start=start)
        return spaces.Box(-np.inf, np.inf, (self.action_width,), np.float64)

    def pack(self, agent_index: int, obs: Any) -> np.ndarray:
        """One agent's observation as its batched row.

        Args:
            agent_index: the agent's position in `agents`.
            obs: its observation, in its group's space.

        Returns:
            [obs_dim] float32: flattened, and where groups differ zero-padded with the group's one-hot.
        """
        flat = np.asarray(obs, dtype=np.float32).reshape(-1)
        if self.homogeneous:
            return flat
        row = np.zeros(self.obs_dim, np.float32)
        row[: flat.size] = flat
        row[self.one_hot_start + self.group_index[agent_index]] = 1.0
        return row

    def cast_action(self, agent_index: int, action: Any) -> Any:
        """An agent's action from its batched entry to its own space and dtype.

        Args:
            agent_index: the agent's position in `agents`.
            action: its entry of the batched actions (a scalar, or a padded row where a group acts in a Box).

        Returns:
            The action as the env takes it (an int for Discrete, an array of the space's dtype and shape).

        Raises:
            ValueError: naming the agent, where a Discrete action is not one integer.
        """
        space = self._agent_action_spaces[agent_index]
        value = np.asarray(action)
        if isinstance(space, spaces.Discrete):
            flat = value.reshape(-1)
            if self.pads_actions:  # a padded row: the integer comes first
                flat = flat[:1]
            if flat.size != 1 or flat[0] != np.round(flat[0]):
                raise ValueError(f"action of {self.agents[agent_index]}: {action!r} is not one integer for {space}")
            return int(flat[0])
        if isinstance(space, (spaces.Box, spaces.MultiDiscrete, spaces.MultiBinary)):
            if self.pads_actions:  # a padded row: the group's own entries come first
                value = value.reshape(-1)[: int(np.prod(space.shape))]
            return np.asarray(value, dtype=space.dtype).reshape(space.shape)
        return action

    def cast_discrete_batch(self, actions: np.ndarray) -> list[list[int]] | None:
        """Every copy's actions at once, where every agent acts in a Discrete space (the common
        case, cast without a call per agent).

        Args:
            actions: [B, N] the batched actions.

        Returns:
            B lists of N ints, or None where an agent's space is not Discrete or an entry is not one
            integer (then cast each with cast_action, which names the bad one).
        """
        if actions.ndim != 2 or not self._every_action_discrete:
            return None
        if actions.dtype.kind in "iu":
            return actions.tolist()
        if actions.dtype.kind == "f" and np.array_equal(actions, np.round(actions)):
            return actions.astype(np.int64).tolist()
        return None

    @cached_property
    def _every_action_discrete(self) -> bool:
        return all(isinstance(space, spaces.Discrete) for space in self._agent_action_spaces)

    @cached_property
    def _agent_action_spaces(self) -> tuple[spaces.Space, ...]:
        return tuple(self.action_spaces[g] for g in self.group_index)

    @cached_property
    def pads_actions(self) -> bool:
        """Whether an action is a padded row (groups differ and one acts in a Box), not one integer."""
        return not self.homogeneous and isinstance(self.action_space, spaces.Box)

    # ------------------------------------------------------------------ checks
    def _check_spaces(self) -> None:
        for name, space in zip(self.names, self.observation_spaces):
            if not isinstance(space, spaces.Box):
                raise ValueError(f"group {name!r}: observations must be a Box space, got {space}")
        if self.homogeneous:
            return
        for name, space in zip(self.names, self.action_spaces):
            if not isinstance(space, (spaces.Discrete, spaces.Box)):
                raise ValueError(
                    f"group {name!r}: action space {space} is not supported where groups differ (Discrete and Box are)"
                )

    def describe(self) -> str:
        """ "speaker (speaker_0), listener (listener_0)": the groups and their agents."""
        return ", ".join(f"{n} ({', '.join(m)})" for n, m in zip(self.names, self.members))


def _checked_group_map(
    group_map: Mapping[str, Sequence[str]], agents: tuple[str, ...]
) -> tuple[list[str], list[list[str]]]:
    names = [str(n) for n in group_map]
    member_lists = [list(group_map[n]) for n in group_map]
    placed = [a for m in member_lists for a in m]
    unknown = sorted(set(placed) - set(agents))
    if unknown:
        raise ValueError(f"group_map names agents {unknown} that the env does not have (it has {list(agents)})")
    twice = sorted({a for a in placed if placed.count(a) > 1})
    if twice:
        raise ValueError(f"group_map puts agents {twice} in more than one group")
    missing = [a for a in agents if a not in placed]
    if missing:
        raise ValueError(f"group_map leaves agents {missing} in no group")
    if any(not m for m in member_lists):
        raise ValueError(f"group_map: every group needs an agent, got {dict(group_map)}")
    order = sorted(range(len(names)), key=lambda g: agents.index(member_lists[g][0]))
    return [names[g] for g in order], [member_lists[g] for g in order]


def check_group_names(given: Iterable[str], groups: AgentGroups, context: str) -> None:
    """Refuse a set of group names that is not the env's (ValueError starting with `context`,
    naming the groups that have no library and the names that are no group)."""
    given = list(given)
    missing = [n for n in groups.names if n not in given]
    extra = [n for n in given if n not in groups.names]
    if missing or extra:
        raise ValueError(
            f"{context}: the env's groups are {groups.describe()}"
            + (f"; no library for {missing}" if missing else "")
            + (f"; no group {extra}" if extra else "")
        )
