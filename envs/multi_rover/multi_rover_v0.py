"""MultiRover-v0: the PettingZoo face of the multi-rover domain (a thin adapter over the batched core).

    from options_rl.envs.multi_rover import parallel_env
    env = parallel_env(coupling=3, max_cycles=60)
    obs, infos = env.reset(seed=0)

Agents are `rover_0` ... `rover_{N-1}`. Every rover receives the global reward, which is 0
except at the last step. The episode ends by `terminations` at step `max_cycles`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from options_rl.envs.multi_rover.config import N_QUADRANTS, RoverConfig
from options_rl.envs.multi_rover.core import ACTION_DIM, BatchedRoverCore, global_state


def observation_bounds(config: RoverConfig) -> np.ndarray:
    """Upper bound of each observation component (all are >= 0)."""
    high = np.ones(config.obs_dim, dtype=np.float32)
    if config.sensor_model == "density":
        counts = [config.poi_types.count(k) for k in range(config.n_poi_types)] + [config.n_rovers - 1]
        high[: config.n_sensors] = np.repeat(np.asarray(counts, dtype=np.float32), N_QUADRANTS)
    return high


def rover_action(value: Any, agent: str) -> np.ndarray:
    """One rover's action as float64 [2]; ValueError naming the agent for anything else."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise ValueError(f"action of {agent}: expected 2 numbers, got {type(value).__name__} {value!r}")
    try:
        action = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action of {agent}: expected 2 numbers, got {value!r}") from None
    if action.shape != (ACTION_DIM,):
        raise ValueError(f"action of {agent}: expected shape ({ACTION_DIM},), got {action.shape}")
    return action  # finite and in [-1, 1]: checked once for the whole batch by the core, naming the rover


class MultiRoverParallelEnv(ParallelEnv):
    """PettingZoo ParallelEnv over a `BatchedRoverCore` with one env."""

    metadata: dict[str, Any] = {
        "name": "multi_rover_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(self, config: RoverConfig | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}: must be None or one of {self.metadata['render_modes']}")
        self.config = config if config is not None else RoverConfig()
        self.render_mode = render_mode
        self.core = BatchedRoverCore(self.config, n_envs=1)
        self.possible_agents = [f"rover_{i}" for i in range(self.config.n_rovers)]
        self.agents: list[str] = []
        high = observation_bounds(self.config)
        self._observation_spaces = {
            a: spaces.Box(low=np.zeros_like(high), high=high, dtype=np.float32) for a in self.possible_agents
        }
        self._action_spaces = {
            a: spaces.Box(low=-1.0, high=1.0, shape=(ACTION_DIM,), dtype=np.float32) for a in self.possible_agents
        }
        state_dim = 4 * self.config.n_rovers + len(self.config.sequence) + 1
        self.state_space = spaces.Box(low=-1.0, high=1.0, shape=(state_dim,), dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """`options` may hold `positions` [N, 2] and `headings` [N] for a chosen start."""
        options = options or {}
        positions = options.get("positions")
        headings = options.get("headings")
        obs = self.core.reset(
            seed=seed,
            positions=None if positions is None else np.asarray(positions)[None],
            headings=None if headings is None else np.asarray(headings)[None],
        )
        self.agents = list(self.possible_agents)
        return self._per_agent(obs[0]), {a: self._agent_info(i) for i, a in enumerate(self.agents)}

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called before reset() or after the episode ended")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        unknown = set(actions) - set(self.possible_agents)
        if unknown:
            raise ValueError(f"actions for unknown agents {sorted(map(str, unknown))}")
        batch = np.empty((1, len(self.possible_agents), ACTION_DIM))
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions:
                raise ValueError(f"no action for {agent}: every live rover must act each step")
            batch[0, i] = rover_action(actions[agent], agent)
        obs, reward, terminated, truncated, info = self.core.step(batch)
        agents = self.agents
        observations = self._per_agent(obs[0])
        rewards = {a: float(reward[0]) for a in agents}
        terminations = {a: bool(terminated[0]) for a in agents}
        truncations = {a: bool(truncated[0]) for a in agents}
        infos = {a: self._agent_info(i) for i, a in enumerate(agents)}
        if terminated[0] or truncated[0]:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        core = self.core
        return global_state(self.config, core.positions, core.headings, core.progress)[0]

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        from options_rl.envs.multi_rover.rendering import render_rgb

        core = self.core
        return render_rgb(self.config, core.positions[0], core.headings[0], int(core.progress[0]), core.t)

    def close(self) -> None:
        pass

    def _per_agent(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _agent_info(self, index: int) -> dict[str, Any]:
        return {"progress": int(self.core.progress[0]), "t": self.core.t}


def parallel_env(render_mode: str | None = None, **config: Any) -> MultiRoverParallelEnv:
    """PettingZoo factory: `parallel_env(coupling=3, max_cycles=60, ...)`; kwargs are RoverConfig fields."""
    return MultiRoverParallelEnv(RoverConfig.from_dict(config), render_mode=render_mode)


def raw_env(render_mode: str | None = None, **config: Any) -> AECEnv:
    """The AEC form without PettingZoo's checking wrappers (PettingZoo's `raw_env` convention)."""
    return parallel_to_aec(parallel_env(render_mode=render_mode, **config))


def env(render_mode: str | None = None, **config: Any) -> AECEnv:
    """The AEC form with PettingZoo's usual wrappers: out-of-bounds actions refused, order enforced."""
    aec = raw_env(render_mode=render_mode, **config)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
