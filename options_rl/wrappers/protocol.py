"""The batched protocol: B envs x N agents, as one object (shape names: B envs, N agents,
D observation features, S state features).

Every fast path (the rover core) and every adapter (VectorParallelEnv over any PettingZoo
ParallelEnv) implements it; BatchedOptionRunner and the learners need nothing else. The
functions below read what an env declares (its horizon, observation and state sizes) with the
fallbacks the runner uses.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces


@runtime_checkable
class BatchedMultiAgentEnv(Protocol):
    """reset(seed) -> obs [B, N, D]; step(actions [B, N, *action shape]) -> obs, reward [B] or
    [B, N], terminated [B], truncated [B], info.

    Optional parts a runner uses where present: `observation_space` / `action_space` (one
    agent's, homogeneous agents), `horizon` or `max_cycles` (primitive steps per episode),
    `state()` [B, S] with `state_space`, `alive` [B, N] (agents still in their episode), and
    in info "terminations" / "truncations" [B, N] per agent, `steps_active_only = True` where
    `step(actions, active=mask [B])` steps only the copies in the mask (the runner then never
    steps a copy whose episode has ended; see VectorParallelEnv.step), and `replayable = True` where an
    episode depends on its reset seed and the actions alone (no randomness inside `step`):
    checkpoints then rebuild their replay by replaying episodes (learners/replay_log.py).

    Block seeds (what `SeedBatch` needs to train several seeds in one env): `reset(seed=[s_0,
    ..., s_{K-1}])` splits the B envs into K equal blocks and resets block k exactly as a B/K-env
    batch of the same env would be reset with seed s_k.
    """

    n_envs: int
    n_agents: int

    def reset(self, seed: int | None = None, **kwargs: Any) -> np.ndarray:
        """Reset every env.

        Args:
            seed: one seed (env b gets seed + b), or K seeds: K equal blocks of envs, each reset as
                a B/K-env batch with its seed; None: unseeded.
            **kwargs: the env's own reset options.

        Returns:
            Observations [B, N, D].
        """

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One primitive step of every env.

        Args:
            actions: [B, N, *action shape], every agent's action.

        Returns:
            (observations [B, N, D], rewards [B, N], terminations [B, N], truncations [B, N], info).
        """


def primitive_action_template(
    space: spaces.Space | None, shape: tuple[int, int], trailing: tuple[int, ...] = ()
) -> np.ndarray:
    """An array for B x N primitive actions in the space's own dtype and shape, filled with a
    valid action (ignored for agents that run no option); without a space, float64 [B, N,
    *trailing] (trailing: one action's shape, as the options return it; () for scalars)."""
    if space is None:
        return np.zeros(shape + tuple(trailing), dtype=np.float64)
    if isinstance(space, spaces.Discrete):
        return np.full(shape, space.start, dtype=np.int64)
    if isinstance(space, spaces.MultiDiscrete):
        return np.broadcast_to(np.asarray(space.start, dtype=np.int64), shape + space.shape).copy()
    if isinstance(space, spaces.MultiBinary):
        return np.zeros(shape + tuple(np.atleast_1d(space.n)), dtype=np.int8)
    if isinstance(space, spaces.Box):
        filler = np.clip(np.zeros(space.shape), space.low, space.high).astype(space.dtype)
        return np.broadcast_to(filler, shape + space.shape).copy()
    raise ValueError(
        f"primitive actions in a {type(space).__name__} space are not supported "
        "(Box, Discrete, MultiDiscrete and MultiBinary are)"
    )


def find_horizon(env: Any) -> int | None:
    """An env's episode length in primitive steps: its `horizon` or PettingZoo's `max_cycles`,
    looked up on it and through its wrappers (`env`, `unwrapped`); None where none says."""
    seen: set[int] = set()
    while env is not None and id(env) not in seen:
        seen.add(id(env))
        for name in ("horizon", "max_cycles"):
            value = getattr(env, name, None)
            if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
                return int(value)
        inner = getattr(env, "env", None)
        env = inner if inner is not None else getattr(env, "unwrapped", None)
    return None


def env_obs_dim(env: Any) -> int:
    """D of a batched env's observations [B, N, D]: its `obs_dim`, else its observation space's size."""
    if hasattr(env, "obs_dim"):
        return int(env.obs_dim)
    return int(np.prod(env.observation_space.shape))


def agent_observation_space(env: Any) -> spaces.Space:
    """One agent's observation space: the env's where it declares one, else an unbounded Box [D]."""
    space = getattr(env, "observation_space", None)
    if isinstance(space, spaces.Space):
        return space
    return spaces.Box(-np.inf, np.inf, (env_obs_dim(env),), np.float32)


def observation_rank(space: spaces.Space) -> int:
    """The rank of one observation of `space`: 0 for Discrete, the Box's rank otherwise."""
    if isinstance(space, spaces.Discrete):
        return 0
    if not isinstance(space, spaces.Box):
        raise ValueError(
            f"options need Box (of any rank) or Discrete observations, got {space}: flatten a Dict or Tuple "
            "space with gymnasium.wrappers.FlattenObservation, or pick the part the options read"
        )
    return len(space.shape)


def env_alive(env: Any, info: dict[str, Any] | None, shape: tuple[int, int]) -> np.ndarray:
    """[B, N]: which agents are still in their episodes, by the env's alive mask (info["alive"]
    or env.alive); all True where it has none."""
    alive = None if info is None else info.get("alive")
    if alive is None:
        alive = getattr(env, "alive", None)
    if alive is None:
        return np.ones(shape, dtype=bool)
    return np.asarray(alive, dtype=bool)


def agents_terminated(info: dict[str, Any], terminated: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """[B, N]: whether an agent that left did so by termination: info["terminations"] per agent
    where the env gives it, else its env's `terminated` [B]."""
    per_agent = info.get("terminations") if isinstance(info, dict) else None
    if per_agent is not None:
        return np.asarray(per_agent, dtype=bool)
    return np.broadcast_to(terminated[:, None], shape)


def env_has_state(env: Any) -> bool:
    """Whether the env gives a global state (for QMIX's mixer)."""
    return callable(getattr(env, "state", None))


def env_state(env: Any) -> np.ndarray:
    """The env's global state [B, S]; a clear error where the env has none."""
    if not env_has_state(env):
        raise ValueError(
            f"{type(env).__name__} has no state(): a QMIX mixer needs a global state "
            "(use mixer: vdn, or give the env a state())"
        )
    return np.asarray(env.state())


def env_state_dim(env: Any) -> int:
    """S of the global state [B, S]: the env's `state_dim` or `state_space`, else one state() call."""
    if getattr(env, "state_dim", None) is not None:
        return int(env.state_dim)
    space = getattr(env, "state_space", None)
    if space is not None and getattr(space, "shape", None):
        return int(np.prod(space.shape))
    return int(env_state(env).shape[-1])
