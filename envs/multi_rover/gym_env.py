"""A Gymnasium face for one rover (n_rovers = 1), over the same batched core (no registry id:
construct `SingleRoverEnv(...)` directly)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from options_rl.envs.multi_rover.config import RoverConfig
from options_rl.envs.multi_rover.core import ACTION_DIM, BatchedRoverCore
from options_rl.envs.multi_rover.multi_rover_v0 import observation_bounds, rover_action


class SingleRoverEnv(gym.Env):
    """One rover alone (so `coupling` must be 1); obs [D], action [2], reward at the last step."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: RoverConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        base = config if config is not None else RoverConfig(n_rovers=1, coupling=1)
        self.config = RoverConfig.from_dict({**base.to_dict(), **overrides}) if overrides else base
        if self.config.n_rovers != 1:
            raise ValueError(f"SingleRoverEnv: n_rovers={self.config.n_rovers} (must be 1)")
        self.render_mode = render_mode
        self.core = BatchedRoverCore(self.config, n_envs=1)
        high = observation_bounds(self.config)
        self.observation_space = gym.spaces.Box(np.zeros_like(high), high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed)
        return obs[0, 0], {"progress": 0}

    def step(self, action):
        action = rover_action(action, "rover_0")
        obs, reward, terminated, truncated, info = self.core.step(action[None, None])
        return (
            obs[0, 0],
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            {"progress": int(info["progress"][0])},
        )

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from options_rl.envs.multi_rover.rendering import render_rgb

        core = self.core
        return render_rgb(self.config, core.positions[0], core.headings[0], int(core.progress[0]), core.t)
