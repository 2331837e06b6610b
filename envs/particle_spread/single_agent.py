"""A single-agent Gymnasium view of simple_spread for training one skill with SB3: the
agent `agent_0` is controlled, the others hold still, and the reward is minus the distance
to landmark `k` (the skill "go to landmark k")."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from options_rl.envs.particle_spread.controllers import landmark_offset


class GoToLandmarkEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, k: int = 0, **spread_kwargs: Any) -> None:
        from mpe2 import simple_spread_v3

        self.k = int(k)
        self.env = simple_spread_v3.parallel_env(
            **{"N": 3, "max_cycles": 25, "continuous_actions": False, **spread_kwargs}
        )
        self.agent = self.env.possible_agents[0]
        self.observation_space = self.env.observation_space(self.agent)
        self.action_space = self.env.action_space(self.agent)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed)
        return obs[self.agent], {}

    def step(self, action):
        actions = {a: 0 for a in self.env.agents}
        actions[self.agent] = int(action)
        obs, _, terms, truncs, _ = self.env.step(actions)
        own = obs[self.agent]
        reward = -float(np.linalg.norm(landmark_offset(own, self.k)))
        return own, reward, bool(terms[self.agent]), bool(truncs[self.agent]), {}
