"""OptionWrapper: a Gymnasium env with primitive actions -> a semi-MDP over a list of options.

It runs the same BatchedOptionRunner as batched training (B = N = 1, through `GymBatch`), so
its options end, and are discounted, exactly as the selectors' do (decision_points.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from options_rl.options import Option
from options_rl.wrappers.batched_options import BatchedOptionRunner
from options_rl.wrappers.choices import option_index
from options_rl.wrappers.decision_points import DEFAULT_DECISION_MODE, DEFAULT_GAMMA, DEFAULT_TERMINATION_TRIGGER


class GymBatch:
    """One Gymnasium env in the batched protocol (B = N = 1): obs [1, 1, *shape], reward [1],
    terminated [1], truncated [1]. It keeps the env's last info and the primitive rewards since
    `mark()`."""

    n_envs = 1
    n_agents = 1

    def __init__(self, env: gym.Env) -> None:
        if not isinstance(env.observation_space, gym.spaces.Box):
            raise ValueError(f"OptionWrapper needs a Box observation space, got {env.observation_space}")
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.obs_dim = int(np.prod(env.observation_space.shape))
        self.last_info: dict[str, Any] = {}
        self.rewards: list[float] = []

    def mark(self) -> None:
        """Start a new list of primitive rewards."""
        self.rewards = []

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> np.ndarray:
        obs, self.last_info = self.env.reset(seed=seed, options=options)
        return np.asarray(obs)[None, None]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        action = actions[0, 0]
        if isinstance(self.action_space, gym.spaces.Discrete):
            action = int(action)
        obs, reward, terminated, truncated, self.last_info = self.env.step(action)
        self.rewards.append(float(reward))
        return (
            np.asarray(obs)[None, None],
            np.array([float(reward)]),
            np.array([bool(terminated)]),
            np.array([bool(truncated)]),
            {},
        )


class OptionWrapper(gym.Wrapper):
    """Action i runs options[i] until it ends (decision_points.py: by default, its termination
    turns true, its `max_steps` pass, or the episode ends).

    The reward is the discounted return sum_j gamma^j r_j of the primitive rewards; `info`
    holds `option_duration` (k), `option_rewards`, `option` (its name), `option_gamma` (the
    gamma of that sum, which an `OptionReplayBuffer` checks against its own) and `action_mask`
    (which options may start in the new state, from their initiation sets).
    """

    def __init__(
        self,
        env: gym.Env,
        options: Sequence[Option],
        gamma: float = DEFAULT_GAMMA,
        *,
        decision_mode: str = DEFAULT_DECISION_MODE,
        period: int | None = None,
        termination_trigger: str = DEFAULT_TERMINATION_TRIGGER,
    ) -> None:
        super().__init__(env)
        self._batched = GymBatch(env)
        self.runner = BatchedOptionRunner(
            self._batched,
            options,
            gamma=gamma,
            decision_mode=decision_mode,
            period=period,
            termination_trigger=termination_trigger,
        )
        self.options = self.runner.options
        self.gamma = self.runner.gamma
        self.action_space = gym.spaces.Discrete(len(self.options))
        self._started = False

    def action_mask(self, obs: Any) -> np.ndarray:
        """[K] int8: which options may start at one observation."""
        return np.array([o.can_start(obs) for o in self.options], dtype=np.int8)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Gymnasium's reset.

        Args:
            seed: the env's reset seed.
            options: the env's reset options.

        Returns:
            (the first observation, info).
        """
        point = self.runner.reset(seed=seed, options=options)
        self._started = True
        obs = point.obs[0, 0]
        return obs, {**self._batched.last_info, "action_mask": self.action_mask(obs)}

    def step(self, action):
        """Run option `action` until it ends: (observation, the option's discounted reward, terminated,
        truncated, info with `option_duration` k and `option_gamma`).
        """
        if not self._started:
            raise RuntimeError("step() called before reset()")
        k = option_index(action, len(self.options), "the agent")
        option = self.options[k]
        if not option.can_start(self.runner.obs[0, 0]):
            raise ValueError(
                f"option {option.name!r} (index {k}) cannot start here: "
                "the state is outside its initiation set (see info['action_mask'])"
            )
        self._batched.mark()
        point = self.runner.step(np.array([[k]]))
        obs = point.obs[0, 0]
        info = {
            **self._batched.last_info,
            "option": option.name,
            "option_duration": int(point.option_duration[0, 0]),
            "option_rewards": list(self._batched.rewards),
            "option_gamma": self.gamma,
            "action_mask": self.action_mask(obs),
        }
        return obs, float(point.option_return[0, 0]), bool(point.terminated[0]), bool(point.truncated[0]), info
