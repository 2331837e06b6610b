"""Choosing every agent's option jointly: a team of N agents as one agent whose options are the
combinations of theirs (K_1 x ... x K_N joint options), for teams small enough to enumerate.

    team = TeamBatchedEnv(VectorParallelEnv([make_env] * 16))     # obs [B, 1, N * D]
    runner = BatchedOptionRunner(team, joint_options(options, team.env), ...)

A selector over the joint options is one centralised learner (its Q-network reads every agent's
observation and scores every combination), so the agents never miscoordinate: where independent
or mixed learners keep undoing each other's choices (three agents on Level-Based Foraging), the
team picks the combination. The set grows as K^N: `team_choice="auto"` in the zoo chooses
jointly only where there are at most JOINT_OPTIONS_AUTO_LIMIT combinations.

- The team's observation is the agents' rows side by side ([N * D], vector observations); its
  action the agents' actions ([N] for Discrete agents: a MultiDiscrete space).
- Its reward is the agents' mean, the team reward BatchedOptionRunner uses: the team return of an
  episode is the same as without the wrapper.
- A joint option starts where every member may start (each agent's initiation set), acts with
  every member on its agent's row, and ends when any member ends (its termination, or the
  fewest max_steps of its members): then the team chooses again, for everyone.
- Agents that finish early stay in the team (their actions are not passed on by the env); the
  team is alive while any agent is.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.options import Option
from options_rl.wrappers.protocol import agent_observation_space, env_obs_dim, find_horizon

JOINT_OPTIONS_AUTO_LIMIT = (
    32  # team_choice "auto": jointly where there are at most this many (screened: 27 paid, 64 did not)
)


class TeamBatchedEnv:
    """A batched env of N agents (the batched protocol) as a batched env of one agent, the team:
    obs [B, 1, N * D], actions [B, 1, N * A] (A: one agent's action size, 1 for Discrete),
    reward [B, 1] (the agents' mean). Reset seeds, state(), the horizon and stepping only some
    copies are the env's own."""

    n_agents = 1

    def __init__(self, env: Any) -> None:
        """The team of a batched env's agents.

        Args:
            env: a batched multi-agent env (VectorParallelEnv, or any of the batched protocol)
                with vector observations and Discrete or vector Box actions.
        """
        agent_space = agent_observation_space(env)
        if not isinstance(agent_space, spaces.Box) or len(agent_space.shape) != 1:
            raise ValueError(f"TeamBatchedEnv: the agents' observations must be vectors (a Box [D]), got {agent_space}")
        action_space = getattr(env, "action_space", None)
        self.env = env
        self.n_envs = int(env.n_envs)
        self.team_size = int(env.n_agents)
        self.agent_obs_dim = env_obs_dim(env)
        self.obs_dim = self.team_size * self.agent_obs_dim
        n = self.team_size
        self.observation_space = spaces.Box(
            np.tile(agent_space.low, n), np.tile(agent_space.high, n), dtype=agent_space.dtype
        )
        if isinstance(action_space, spaces.Discrete):
            self.action_space: spaces.Space = spaces.MultiDiscrete(
                [int(action_space.n)] * n, start=[int(action_space.start)] * n
            )
            self._action_shape: tuple[int, ...] = ()
        elif isinstance(action_space, spaces.Box) and len(action_space.shape) == 1:
            self.action_space = spaces.Box(
                np.tile(action_space.low, n), np.tile(action_space.high, n), dtype=action_space.dtype
            )
            self._action_shape = action_space.shape
        else:
            raise ValueError(
                f"TeamBatchedEnv: the agents' actions must be Discrete or a vector Box, got {action_space}"
            )
        self.horizon = find_horizon(env)
        if hasattr(env, "state_space"):
            self.state_space = env.state_space
        self.steps_active_only = bool(getattr(env, "steps_active_only", False))
        self.replayable = bool(getattr(env, "replayable", False))

    @property
    def alive(self) -> np.ndarray | None:
        """[B, 1]: the team is in its episode while any agent is (None where the env has no mask)."""
        alive = getattr(self.env, "alive", None)
        if alive is None:
            return None
        return np.asarray(np.asarray(alive, dtype=bool).any(axis=1, keepdims=True))

    @property
    def copies_stepped(self) -> int:
        """The env's count of copies stepped (where it keeps one)."""
        return int(getattr(self.env, "copies_stepped", 0))

    def team_rows(self, obs: np.ndarray) -> np.ndarray:
        """The agents' observations [B, N, D] -> the team's [B, 1, N * D]."""
        obs = np.asarray(obs)
        return obs.reshape(obs.shape[0], 1, self.obs_dim)

    def agent_rows(self, obs: np.ndarray) -> np.ndarray:
        """The team's observations [B, 1, N * D] -> the agents' [B, N, D]."""
        obs = np.asarray(obs)
        return obs.reshape(obs.shape[0], self.team_size, self.agent_obs_dim)

    def reset(self, seed: Any = None, **kwargs: Any) -> np.ndarray:
        """Reset the env.

        Args:
            seed: the env's reset seed (one seed, block seeds, or None), passed on.
            **kwargs: the env's own reset options.

        Returns:
            The team's observations [B, 1, N * D].
        """
        return self.team_rows(self.env.reset(seed=seed, **kwargs))

    def step(
        self, actions: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of the env with the team's actions.

        Args:
            actions: [B, 1, N * A] every agent's action, side by side.
            active: [B] bool, the copies to step (where the env steps only some), or None: all.

        Returns:
            (obs [B, 1, N * D], reward [B, 1] the agents' mean, terminated [B], truncated [B],
            info with the team's alive mask [B, 1] and final observations [B, 1, N * D]).
        """
        actions = np.asarray(actions).reshape(self.n_envs, self.team_size, *self._action_shape)
        if active is None:
            obs, reward, terminated, truncated, info = self.env.step(actions)
        else:
            obs, reward, terminated, truncated, info = self.env.step(actions, active=active)
        reward = np.asarray(reward, dtype=np.float64)
        team_reward = (reward if reward.ndim == 1 else reward.mean(axis=1)).reshape(self.n_envs, 1)
        info = dict(info) if isinstance(info, dict) else {}
        if "alive" in info:
            info["alive"] = np.asarray(info["alive"], dtype=bool).any(axis=1, keepdims=True)
        if "terminations" in info:  # the team's task is done where every agent's is
            info["terminations"] = np.asarray(info["terminations"], dtype=bool).all(axis=1, keepdims=True)
        if "truncations" in info:
            info["truncations"] = np.asarray(info["truncations"], dtype=bool).any(axis=1, keepdims=True)
        if "final_obs" in info:
            info["final_obs"] = self.team_rows(info["final_obs"])
        return self.team_rows(obs), team_reward, terminated, truncated, info

    def state(self) -> np.ndarray:
        """The env's global states [B, S]."""
        return self.env.state()

    def close(self) -> None:
        """Close the env."""
        close = getattr(self.env, "close", None)
        if callable(close):
            close()


class JointPart:
    """A part of a joint option: its members' parts on their agents' rows of the team's
    observation [..., N * D] (batched)."""

    batched = True

    def __init__(self, members: Sequence[Option], agent_obs_dim: int) -> None:
        self.members = list(members)
        self.agent_obs_dim = int(agent_obs_dim)

    def rows(self, obs: np.ndarray) -> list[np.ndarray]:
        """Each member's agent's row [..., D] of the team's observation [..., N * D]."""
        d = self.agent_obs_dim
        return [obs[..., i * d : (i + 1) * d] for i in range(len(self.members))]


class JointPolicy(JointPart):
    """Each member's action on its agent's row, side by side: [..., N * D] -> [..., N * A]."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        lead = obs.shape[:-1]
        acts = [np.asarray(m.act_batch(r)).reshape(*lead, -1) for m, r in zip(self.members, self.rows(obs))]
        return np.concatenate(acts, axis=-1)


class JointTermination(JointPart):
    """The joint option ends where any member ends: [..., N * D] -> [...] bool."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        out = np.zeros(obs.shape[:-1], dtype=bool)
        for m, r in zip(self.members, self.rows(obs)):
            if m.termination is not None:
                out |= m.terminates_batch(r)
        return out


class JointInitiation(JointPart):
    """The joint option may start where every member may: [..., N * D] -> [...] bool."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        out = np.ones(obs.shape[:-1], dtype=bool)
        for m, r in zip(self.members, self.rows(obs)):
            if m.initiation is not None:
                out &= m.can_start_batch(r)
        return out


def agent_choices(options: Sequence[Option], env: Any) -> list[list[int]]:
    """Each agent's options (indices into `options`): those of its group where the env's agents
    form groups of different spaces (`env.groups`), else all of them."""
    groups = getattr(env, "groups", None)
    n_agents = int(env.n_agents)
    if groups is None or groups.homogeneous:
        return [list(range(len(options)))] * n_agents
    return [
        [k for k, o in enumerate(options) if getattr(o, "group", None) == groups.names[groups.group_index[i]]]
        for i in range(n_agents)
    ]


def count_joint_options(options: Sequence[Option], env: Any) -> int:
    """How many joint options the env's agents have (the product of each agent's choices)."""
    return int(np.prod([len(c) for c in agent_choices(options, env)], dtype=object))


def joint_options(options: Sequence[Option], env: Any) -> list[Option]:
    """The joint options of a batched env's agents: every combination of each agent's options
    (agent 0's choice varying slowest), named "a|b|c" by their members, for the team of
    TeamBatchedEnv(env).

    Args:
        options: the options the agents choose from (one library, or group_options' for groups).
        env: the batched multi-agent env (not the team).

    Returns:
        K_1 x ... x K_N Options over the team's observation [N * D].
    """
    if isinstance(env, TeamBatchedEnv):
        raise ValueError("joint_options: pass the agents' env (TeamBatchedEnv.env), not the team")
    d = env_obs_dim(env)
    joint = []
    for combo in itertools.product(*agent_choices(options, env)):
        members = [options[k] for k in combo]
        joint.append(
            Option(
                JointPolicy(members, d),
                name="|".join(m.name for m in members),
                max_steps=min(m.max_steps for m in members),
                termination=JointTermination(members, d) if any(m.termination is not None for m in members) else None,
                initiation=JointInitiation(members, d) if any(m.initiation is not None for m in members) else None,
            )
        )
    return joint


class TeamSyncEvent:
    """A sync event of the agents' observations [B, N, D] read on the team's [B, 1, N * D]."""

    def __init__(self, event: Any, team: TeamBatchedEnv) -> None:
        self.event, self.team = event, team

    def __call__(self, prev_obs: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self.event(self.team.agent_rows(prev_obs), self.team.agent_rows(obs), info)
