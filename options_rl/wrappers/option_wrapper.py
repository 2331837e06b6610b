"""OptionWrapper: a Gymnasium env with primitive actions -> a semi-MDP over a list of options."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from options_rl.options import Option
from options_rl.wrappers.choices import option_index


class OptionWrapper(gym.Wrapper):
    """Action i runs options[i] until its termination fires, `max_steps` pass, or the episode ends.

    The reward is the discounted return sum_j gamma^j r_j of the primitive rewards; `info`
    holds `option_duration` (k), `option_rewards`, `option` (its name) and `action_mask`
    (which options may start in the new state, from their initiation sets).
    """

    def __init__(self, env: gym.Env, options: Sequence[Option], gamma: float = 0.99) -> None:
        super().__init__(env)
        if len(options) == 0:
            raise ValueError("OptionWrapper needs at least one option")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma={gamma!r}: must be in [0, 1]")
        self.options = list(options)
        self.gamma = float(gamma)
        self.action_space = gym.spaces.Discrete(len(self.options))
        self._obs: Any = None

    def action_mask(self, obs: Any) -> np.ndarray:
        return np.array([o.can_start(obs) for o in self.options], dtype=np.int8)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, {**info, "action_mask": self.action_mask(obs)}

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("step() called before reset()")
        option = self.options[option_index(action, len(self.options), "the agent")]
        if not option.can_start(self._obs):
            raise ValueError(
                f"option {option.name!r} (index {int(action)}) cannot start here: "
                "the state is outside its initiation set (see info['action_mask'])"
            )
        obs, rewards = self._obs, []
        terminated = truncated = False
        info: dict[str, Any] = {}
        for _ in range(option.max_steps):
            obs, reward, terminated, truncated, info = self.env.step(option.act(obs))
            rewards.append(float(reward))
            if terminated or truncated or option.terminates(obs):
                break
        self._obs = obs
        discounted = float(np.polyval(rewards[::-1], self.gamma)) if self.gamma != 1.0 else float(sum(rewards))
        info = {
            **info,
            "option": option.name,
            "option_duration": len(rewards),
            "option_rewards": rewards,
            "action_mask": self.action_mask(obs),
        }
        return obs, discounted, terminated, truncated, info
