"""VectorParallelEnv: B copies of any PettingZoo ParallelEnv as one batched env (the batched
protocol of options_rl.wrappers.protocol), in the manner of gymnasium's SyncVectorEnv.

    env = VectorParallelEnv([lambda: simple_spread_v3.parallel_env() for _ in range(16)])
    obs = env.reset(seed=0)                       # [B, N, D]
    obs, reward, terminated, truncated, info = env.step(actions)   # actions [B, N, ...]

Agents with different spaces form groups (`groups`, agent_groups.py): each agent's row is then
its own observation padded to the largest and a one-hot of its group, and each agent's action
is cast to its own space. An agent that is absent or
has finished has zeros as its observation and False in `alive` [B, N]; its actions are not
passed on. When an env's episode ends it is reset at once (with `autoreset`): `obs[b]` is
the new episode's first observation and info["final_obs"][b] the last one of the ended
episode (and info["final_state"][b], where the env has `state()`, its last global state). `terminated` and `truncated` [B] stay apart, and per agent in info["terminations"]
and info["truncations"] [B, N].

`step(actions, active=mask)` steps only the copies in `mask` [B] (what BatchedOptionRunner
does: a copy whose episode has ended waits for the next `reset()` instead of playing steps
that belong to no episode); there an ended copy is not auto-reset (the next `reset()` resets
it), a copy left out keeps its last observation with zero reward, and `copies_stepped` counts
the copies' steps taken.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from options_rl.wrappers.agent_groups import AgentGroups
from options_rl.wrappers.protocol import find_horizon


def block_env_seeds(seed: int | Sequence[int] | None, n_envs: int) -> list[int | None]:
    """Each env's reset seed: seed + b for one seed; for K block seeds, seeds[k] + j for env j of
    block k (each block as a B/K-env batch with its own seed); None: unseeded."""
    if seed is None:
        return [None] * n_envs
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + b for b in range(n_envs)]
    seeds = [int(s) for s in seed]
    if not seeds or n_envs % len(seeds):
        raise ValueError(f"seed: {len(seeds)} block seeds do not split {n_envs} envs into equal blocks")
    size = n_envs // len(seeds)
    return [seeds[b // size] + b % size for b in range(n_envs)]


class VectorParallelEnv:
    """B PettingZoo ParallelEnvs stepped together; obs [B, N, D] (observations flattened to D)."""

    def __init__(
        self,
        env_fns: Sequence[Callable[[], ParallelEnv]],
        *,
        horizon: int | None = None,
        autoreset: bool = True,
        group_map: dict[str, list[str]] | None = None,
    ) -> None:
        """B envs stepped together.

        Args:
            env_fns: B factories of the same env.
            horizon: primitive steps per episode where the env does not say.
            autoreset: reset an env as its episode ends.
            group_map: group name -> its agents (default: agents with equal spaces together,
                AgentGroups.of_env).
        """
        if len(env_fns) == 0:
            raise ValueError("VectorParallelEnv needs at least one env factory")
        self.envs = [fn() for fn in env_fns]
        first = self.envs[0]
        for k, env in enumerate(self.envs):
            if not hasattr(env, "possible_agents") or not callable(getattr(env, "step", None)):
                raise ValueError(f"env_fns[{k}] made a {type(env).__name__}, not a PettingZoo ParallelEnv")
            if list(env.possible_agents) != list(first.possible_agents):
                raise ValueError(f"env_fns[{k}] has agents {env.possible_agents}, env 0 has {first.possible_agents}")
        self.agents = list(first.possible_agents)
        self.n_envs, self.n_agents = len(self.envs), len(self.agents)
        self.groups = AgentGroups.of_env(first, group_map)
        self.observation_space = self.groups.observation_space
        self.action_space = self.groups.action_space
        self.obs_dim = self.groups.obs_dim
        self.horizon = horizon if horizon is not None else find_horizon(first)
        # a global state where the env gives one (PettingZoo's base class has a state() that raises)
        self._has_state = callable(getattr(first, "state", None)) and getattr(first, "state_space", None) is not None
        if self._has_state:
            self.state_space = first.state_space
        self.autoreset = autoreset
        self.alive = np.zeros((self.n_envs, self.n_agents), dtype=bool)
        self.last_infos: list[dict[str, Any]] = [{} for _ in self.envs]
        self._index = {a: i for i, a in enumerate(self.agents)}
        self._last_obs = np.zeros((self.n_envs, self.n_agents, self.obs_dim), dtype=np.float32)
        self.copies_stepped = 0  # ParallelEnv.step calls made, over every copy

    steps_active_only = True  # step(actions, active=mask) steps only the copies in the mask

    # ------------------------------------------------------------------ the batched protocol
    def reset(self, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None) -> np.ndarray:
        """Reset every env.

        Args:
            seed: env b resets with seed + b (as SyncVectorEnv does); a sequence of K seeds resets
                K equal blocks of envs, block k's env j with seeds[k] + j; None: unseeded.
            options: passed to every env's reset.

        Returns:
            Observations [B, N, D].
        """
        return self.reset_each(block_env_seeds(seed, self.n_envs), options)

    def reset_each(self, env_seeds: Sequence[int | None], options: dict[str, Any] | None = None) -> np.ndarray:
        """Reset each env with its own seed (`reset` after block_env_seeds; the async workers reset
        their block of envs with it too).

        Args:
            env_seeds: [B] env b's reset seed, or None.
            options: passed to every env's reset.

        Returns:
            Observations [B, N, D].
        """
        obs = np.zeros((self.n_envs, self.n_agents, self.obs_dim), dtype=np.float32)
        for b in range(self.n_envs):
            obs[b] = self._reset_one(b, env_seeds[b], options)
        self._last_obs = obs.copy()
        return obs

    def step(
        self, actions: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env (or of the copies in `active`).

        Args:
            actions: [B, N, *action shape] every agent's action (those of copies left out are ignored).
            active: [B] bool, the copies to step; None: every copy, and a copy whose episode ended
                is reset (autoreset; its last state in `info["final_state"]`). With a mask an ended
                copy is not reset: it waits, left out, for the next reset().

        Returns:
            (obs [B, N, D], rewards [B, N], terminations [B], truncations [B], info); a copy left
            out keeps its last observation, with zero rewards and no flags.
        """
        actions = np.asarray(actions)
        if actions.shape[:2] != (self.n_envs, self.n_agents):
            raise ValueError(f"actions: expected shape ({self.n_envs}, {self.n_agents}, ...), got {actions.shape}")
        masked = active is not None
        if masked:
            active = np.asarray(active, dtype=bool)
            if active.shape != (self.n_envs,):
                raise ValueError(f"active: expected shape ({self.n_envs},), got {active.shape}")
        shape = (self.n_envs, self.n_agents)
        obs = np.zeros(shape + (self.obs_dim,), dtype=np.float32)
        final_obs = np.zeros_like(obs)
        final_states: dict[int, np.ndarray] = {}  # env b -> its state() before an auto-reset
        reward = np.zeros(shape)
        agent_terms, agent_truncs = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
        terminated, truncated = np.zeros(self.n_envs, dtype=bool), np.zeros(self.n_envs, dtype=bool)
        discrete = self.groups.cast_discrete_batch(actions)
        for b, env in enumerate(self.envs):
            if masked and not active[b]:  # type: ignore[index]
                obs[b] = self._last_obs[b]
                continue
            if not env.agents:
                raise RuntimeError(f"env {b}'s episode is over: call reset() (or use autoreset=True)")
            self.copies_stepped += 1
            if discrete is not None:
                env_actions = {a: discrete[b][self._index[a]] for a in env.agents}
            else:
                env_actions = {
                    a: self.groups.cast_action(self._index[a], actions[b, self._index[a]]) for a in env.agents
                }
            step_obs, rewards, terms, truncs, infos = env.step(env_actions)
            self.last_infos[b] = infos
            for a, o in step_obs.items():
                obs[b, self._index[a]] = self.groups.pack(self._index[a], o)
            for a, r in rewards.items():
                reward[b, self._index[a]] = float(r)
            for a in terms:
                agent_terms[b, self._index[a]] = bool(terms[a])
                agent_truncs[b, self._index[a]] = bool(truncs.get(a, False)) and not bool(terms[a])
            self.alive[b] = [a in env.agents for a in self.agents]
            if not env.agents:  # the episode is over
                stepped = [self._index[a] for a in step_obs]
                truncated[b] = bool(stepped) and bool(agent_truncs[b, stepped].all())
                terminated[b] = not truncated[b]
                final_obs[b] = obs[b]
                if self.autoreset and not masked:
                    if self._has_state:
                        final_states[b] = np.asarray(env.state(), dtype=np.float32).reshape(-1)
                    obs[b] = self._reset_one(b, None, None)
        info = {
            "alive": self.alive.copy(),
            "terminations": agent_terms,
            "truncations": agent_truncs,
            "final_obs": final_obs,
            "agent_infos": list(self.last_infos),
        }
        if final_states:
            info["final_state"] = final_states
        self._last_obs = obs.copy()
        return obs, reward, terminated, truncated, info

    def state(self) -> np.ndarray:
        """The envs' global states [B, S] (PettingZoo's `state()`)."""
        if not callable(getattr(self.envs[0], "state", None)):
            raise ValueError(f"{type(self.envs[0]).__name__} has no state()")
        return np.stack([np.asarray(env.state(), dtype=np.float32).reshape(-1) for env in self.envs])

    def close(self) -> None:
        """Close every env."""
        for env in self.envs:
            env.close()

    # ------------------------------------------------------------------ internals
    def _reset_one(self, b: int, seed: int | None, options: dict[str, Any] | None) -> np.ndarray:
        env_obs, infos = self.envs[b].reset(seed=seed, options=options)
        self.last_infos[b] = infos
        out = np.zeros((self.n_agents, self.obs_dim), dtype=np.float32)
        for a, o in env_obs.items():
            out[self._index[a]] = self.groups.pack(self._index[a], o)
        self.alive[b] = [a in self.envs[b].agents for a in self.agents]
        return out
