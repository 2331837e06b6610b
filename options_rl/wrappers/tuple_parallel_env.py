"""TupleParallelEnv: an EPyMARL-style Gymnasium multi-agent env as a PettingZoo ParallelEnv.

Level-Based Foraging (`lbforaging`), the multi-robot warehouse (`rware`) and the other envs
EPyMARL runs are single Gymnasium envs whose observations, actions and rewards are tuples with
one entry per agent, and whose episode ends at a step limit they report as `terminated`. The
adapter gives them PettingZoo's parallel API, so the rest of options-rl (VectorParallelEnv,
the runner, the zoo) sees them as any other ParallelEnv:

    env = TupleParallelEnv(gymnasium.make("Foraging-8x8-2p-2f-coop-v3"))
    obs, infos = env.reset(seed=0)                         # {"agent_0": obs_0, "agent_1": obs_1}
    obs, rewards, terminations, truncations, infos = env.step({"agent_0": 1, "agent_1": 4})

- Agents are `agent_0 .. agent_{n-1}`, in the tuple's order; every agent acts until the episode
  ends (these envs have no agents that leave early).
- A team reward (a scalar) is given to every agent; a tuple of rewards stays per agent.
- The step limit is truncation, not termination (EPyMARL's convention): the episode is cut, the
  task not done, so a learner bootstraps through it. The limit is `max_steps` where given, else
  the env's own (`_max_episode_steps` as LBF keeps it, `max_steps` as RWARE does, or its
  TimeLimit's); `max_cycles` says it to the runner.
- `state()` is every agent's observation concatenated (EPyMARL's state for these envs), where the
  observations are Boxes.
- `time_feature=True` appends the fraction of the step limit left (1 at the start, 0 at the
  limit) to every agent's Box observation, as the rover env's `time_feature` does: where the
  limit is the task, what an action is worth depends on the time left.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from options_rl.registry import register_env_factory


def find_step_limit(env: gym.Env) -> int | None:
    """The env's own step limit: LBF's `_max_episode_steps`, RWARE's `max_steps`, or its spec's."""
    inner = env.unwrapped
    for name in ("_max_episode_steps", "max_steps"):
        value = getattr(inner, name, None)
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value > 0:
            return int(value)
    spec = getattr(env, "spec", None)
    return None if spec is None or spec.max_episode_steps is None else int(spec.max_episode_steps)


class TupleParallelEnv(ParallelEnv):
    """A Gymnasium env with Tuple observation and action spaces (one entry per agent) as a
    PettingZoo ParallelEnv (see the module docstring)."""

    metadata = {"name": "tuple_parallel_env", "render_modes": ["human", "rgb_array"]}

    def __init__(self, env: gym.Env, max_steps: int | None = None, time_feature: bool = False) -> None:
        """Wrap a Gymnasium env of tuple spaces.

        Args:
            env: the Gymnasium env (observation and action spaces: Tuples of equal length).
            max_steps: the step limit reported as truncation (default: the env's own, see
                find_step_limit).
            time_feature: append the fraction of the limit left to every observation (vector
                Box observations and a step limit needed).
        """
        obs_space, act_space = env.observation_space, env.action_space
        if not isinstance(obs_space, spaces.Tuple) or not isinstance(act_space, spaces.Tuple):
            raise ValueError(
                f"TupleParallelEnv needs Tuple observation and action spaces (one entry per agent), got "
                f"{type(obs_space).__name__} and {type(act_space).__name__}"
            )
        if len(obs_space.spaces) != len(act_space.spaces) or not obs_space.spaces:
            raise ValueError(
                f"TupleParallelEnv: {len(obs_space.spaces)} observation spaces and {len(act_space.spaces)} action "
                "spaces: one of each per agent"
            )
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
            raise ValueError(f"max_steps={max_steps!r}: must be an integer >= 1 (or None: the env's own limit)")
        if not isinstance(time_feature, bool):
            raise ValueError(f"time_feature={time_feature!r}: must be true or false")
        self.env = env
        self.possible_agents = [f"agent_{i}" for i in range(len(obs_space.spaces))]
        self.agents: list[str] = []
        self.max_cycles = max_steps if max_steps is not None else find_step_limit(env)
        self.time_feature = time_feature
        agent_spaces = list(obs_space.spaces)
        if time_feature:
            vectors = [s for s in agent_spaces if isinstance(s, spaces.Box) and len(s.shape) == 1]
            if self.max_cycles is None or len(vectors) != len(agent_spaces):
                raise ValueError(
                    "time_feature=True needs vector Box observations and a step limit (max_steps), got "
                    f"{obs_space} and max_steps {self.max_cycles}"
                )
            agent_spaces = [
                spaces.Box(np.append(s.low, 0.0).astype(np.float32), np.append(s.high, 1.0).astype(np.float32))
                for s in vectors
            ]
        self._observation_spaces = dict(zip(self.possible_agents, agent_spaces))
        self._action_spaces = dict(zip(self.possible_agents, act_space.spaces))
        self.render_mode = getattr(env, "render_mode", None)
        self._last_obs: tuple[Any, ...] | None = None
        self._steps = 0
        boxes = [s for s in agent_spaces if isinstance(s, spaces.Box)]
        if len(boxes) == len(agent_spaces):
            low = np.concatenate([np.asarray(s.low, np.float32).ravel() for s in boxes])
            high = np.concatenate([np.asarray(s.high, np.float32).ravel() for s in boxes])
            self.state_space = spaces.Box(low, high, dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Space:
        """The agent's entry of the env's Tuple observation space."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The agent's entry of the env's Tuple action space."""
        return self._action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Reset the env.

        Args:
            seed: the env's reset seed (None: unseeded).
            options: the env's own reset options.

        Returns:
            ({agent: observation}, {agent: the env's info}).
        """
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        self._steps = 0
        self._last_obs = tuple(obs)
        return self._per_agent(obs), {a: dict(info) if isinstance(info, dict) else {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One step with every agent's action ({agent: action}); returns PettingZoo's (observations,
        rewards, terminations, truncations, infos), the step limit as truncation."""
        if not self.agents:
            raise RuntimeError("TupleParallelEnv.step: the episode is over; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"TupleParallelEnv.step: no action for {missing}")
        obs, reward, terminated, truncated, info = self.env.step(tuple(actions[a] for a in self.agents))
        self._steps += 1
        self._last_obs = tuple(obs)
        rewards = self._rewards(reward)
        every_terminated, every_truncated = _every(terminated), _every(truncated)
        at_limit = self.max_cycles is not None and self._steps >= self.max_cycles
        if at_limit:  # the step limit cuts the episode: truncation, whatever the env called it
            cut, done = True, False
        else:
            cut, done = every_truncated and not every_terminated, every_terminated
        agents = list(self.agents)
        infos = {a: dict(info) if isinstance(info, dict) else {} for a in agents}
        terminations = dict.fromkeys(agents, done and not cut)
        truncations = dict.fromkeys(agents, cut)
        if every_terminated or every_truncated or at_limit:
            self.agents = []
        return self._per_agent(obs), rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Every agent's last observation, concatenated [sum of the observation sizes]."""
        if not hasattr(self, "state_space"):
            raise ValueError("TupleParallelEnv.state: the observations are not all Boxes")
        if self._last_obs is None:
            raise RuntimeError("TupleParallelEnv.state: call reset() first")
        return np.concatenate([o.ravel() for o in self._per_agent(self._last_obs).values()]).astype(np.float32)

    def render(self) -> Any:
        """The env's render."""
        return self.env.render()

    def close(self) -> None:
        """Close the env."""
        self.env.close()

    def _per_agent(self, obs: Any) -> dict[str, Any]:
        if self.time_feature:
            assert self.max_cycles is not None  # checked in __init__
            left = np.float32(max(0.0, 1.0 - self._steps / self.max_cycles))
            return {a: np.append(np.asarray(o, np.float32), left) for a, o in zip(self.possible_agents, obs)}
        return {a: np.asarray(o) for a, o in zip(self.possible_agents, obs)}

    def _rewards(self, reward: Any) -> dict[str, float]:
        if isinstance(reward, (list, tuple)) and len(reward) == len(self.possible_agents):
            return {a: float(r) for a, r in zip(self.possible_agents, reward)}
        values = np.asarray(reward, dtype=np.float64).reshape(-1)
        if values.size == 1:  # a team reward: every agent's
            return dict.fromkeys(self.possible_agents, float(values[0]))
        if values.size != len(self.possible_agents):
            raise ValueError(f"TupleParallelEnv: {values.size} rewards for {len(self.possible_agents)} agents")
        return {a: float(r) for a, r in zip(self.possible_agents, values)}


def _every(flags: Any) -> bool:
    """Whether a flag (a bool) or every flag of a sequence (one per agent) is set."""
    if isinstance(flags, (bool, np.bool_)):
        return bool(flags)
    if isinstance(flags, (list, tuple)):
        return all(bool(flag) for flag in flags)
    return bool(np.all(flags))


# Gymnasium ids of EPyMARL's benchmark envs -> the package that registers them on import.
KNOWN_PACKAGES = {"Foraging-": "lbforaging", "rware-": "rware"}


@register_env_factory
def make_tuple_parallel_env(
    gym_id: str, max_steps: int | None = None, time_feature: bool = False, **kwargs: Any
) -> TupleParallelEnv:
    """`gymnasium.make(gym_id, **kwargs)` as a TupleParallelEnv: the zoo's env for EPyMARL-style
    envs (`--env options_rl.wrappers.tuple_parallel_env:make_tuple_parallel_env --env-kwargs
    gym_id:Foraging-8x8-2p-2f-coop-v3`). LBF's and RWARE's packages are imported for their ids;
    another id must be registered already (a "module:id" id, which gymnasium would import, is
    refused: files name code only through options_rl.registry)."""
    if not isinstance(gym_id, str) or not gym_id or ":" in gym_id:
        raise ValueError(f"gym_id={gym_id!r}: a registered Gymnasium id such as 'Foraging-8x8-2p-2f-coop-v3'")
    for prefix, package in KNOWN_PACKAGES.items():
        if gym_id.startswith(prefix):
            try:
                importlib.import_module(package)
            except ImportError as err:
                raise ValueError(f"gym_id={gym_id!r} needs the package {package} (pip install {package})") from err
    if gym_id not in gym.registry:
        raise ValueError(f"gym_id={gym_id!r} is not a registered Gymnasium env (import the package that registers it)")
    # Gymnasium's passive checker warns at every step that a tuple of rewards is not a float:
    # these envs' convention, which the adapter handles
    kwargs.setdefault("disable_env_checker", True)
    return TupleParallelEnv(gym.make(gym_id, **kwargs), max_steps=max_steps, time_feature=time_feature)
