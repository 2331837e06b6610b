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
        if not isinstance(env.observation_space, (gym.spaces.Box, gym.spaces.Discrete)):
            raise ValueError(
                f"OptionWrapper needs a Box (of any rank) or Discrete observation space, got {env.observation_space}: "
                "flatten a Dict or Tuple space with gymnasium.wrappers.FlattenObservation (or, for MiniGrid, "
                "minigrid.wrappers.ImgObsWrapper) before OptionWrapper"
            )
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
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


MASKED_CHOICES = ("substitute", "raise")


class OptionWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A Gymnasium env with primitive actions as a semi-MDP over options: action i runs
    options[i] until it ends (by default: its termination fires, its `max_steps` pass, or the
    episode ends; decision_points.py), and the step returns where it ended.

    The reward is the option's discounted return sum_j gamma^j r_j of its k primitive rewards.
    `info` holds:
    - `option_duration`: k, the primitive steps the option ran (a learner discounts by gamma^k);
    - `option_rewards`: the k primitive rewards; `option_gamma`: the gamma of the sum;
    - `option`: the name of the option that ran;
    - `action_mask`: [K] int8, which options may start at the new observation (their initiation
      sets; all ones without any), also returned by `action_masks()` as sb3-contrib's
      MaskablePPO reads it;
    - `episode_env_steps`: the primitive steps of this episode so far;
    - `masked_choice`: True where the chosen option could not start and another ran (below).

    Observations are the env's own: a Box of any rank (vectors, images, grids) or Discrete, and
    every option's callables receive one observation in that shape. Dict and Tuple spaces are
    refused: flatten them first (gymnasium.wrappers.FlattenObservation).

    Args:
        env: the Gymnasium env (primitive actions).
        options: the K options; action i runs options[i].
        gamma: the discount per primitive step inside an option (an SB3 learner on top must use
            the same: OptionDQN checks it).
        decision_mode: "termination" (choose again when the option ends) or "fixed" (every
            `period` primitive steps).
        period: the primitive steps between decisions in the fixed mode (None: the shortest
            option's `max_steps`).
        termination_trigger: "enter" (a termination fires when its predicate turns true: an
            option started inside its own termination region runs on to `max_steps`) or "level"
            (it fires whenever the predicate holds after a step, the textbook beta(s)).
        masked_choice: what a choice outside its option's initiation set does. "substitute"
            (default): the first option, in list order, that may start runs instead, and
            `info["masked_choice"]` is True. Gymnasium requires every action of the action
            space to be steppable (its and SB3's `check_env`, SB3's unmasked DQN); OptionDQN
            never makes such a choice, as it masks. "raise": a ValueError names the option.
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
        masked_choice: str = "substitute",
    ) -> None:
        if masked_choice not in MASKED_CHOICES:
            raise ValueError(f"masked_choice={masked_choice!r}: must be one of {MASKED_CHOICES}")
        gym.utils.RecordConstructorArgs.__init__(  # what check_env rebuilds the env from
            self,
            _disable_deepcopy=True,
            options=list(options),
            gamma=gamma,
            decision_mode=decision_mode,
            period=period,
            termination_trigger=termination_trigger,
            masked_choice=masked_choice,
        )
        gym.Wrapper.__init__(self, env)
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
        self.masked_choice = masked_choice
        self.action_space = gym.spaces.Discrete(len(self.options))
        self._mask: np.ndarray | None = None
        self._episode_env_steps = 0
        self.env_steps = 0  # primitive steps over every episode (the run's env steps)

    def action_mask(self, obs: Any) -> np.ndarray:
        """[K] int8: which options may start at one observation (the runner's initiation sets)."""
        return self.runner.action_mask(np.asarray(obs)[None, None])[0, 0].astype(np.int8)

    def action_masks(self) -> np.ndarray:
        """[K] bool: which options may start now (sb3-contrib's MaskablePPO and OptionDQN read it)."""
        if self._mask is None:
            raise RuntimeError("action_masks() called before reset()")
        return self._mask.astype(bool)

    def _new_mask(self, obs: Any) -> np.ndarray:
        self._mask = self.action_mask(obs)
        return self._mask

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Gymnasium's reset.

        Args:
            seed: the env's reset seed.
            options: the env's reset options.

        Returns:
            (the first observation, info with `action_mask`).
        """
        point = self.runner.reset(seed=seed, options=options)
        obs = point.obs[0, 0]
        self._episode_env_steps = 0
        return obs, {**self._batched.last_info, "action_mask": self._new_mask(obs), "episode_env_steps": 0}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Run option `action` until it ends.

        Returns:
            (observation, the option's discounted reward, terminated, truncated, info with
            `option_duration` k, `option_gamma`, `action_mask` and `episode_env_steps`).
        """
        if self._mask is None:
            raise RuntimeError("step() called before reset()")
        k = option_index(action, len(self.options), "the agent")
        if not self._mask.any():
            raise ValueError(
                "no option may start at this observation (every initiation set excludes it): "
                "give at least one option that may start everywhere the episode can go on"
            )
        substituted = not self._mask[k]
        if substituted:
            if self.masked_choice == "raise":
                raise ValueError(
                    f"option {self.options[k].name!r} (index {k}) cannot start here: the state is outside "
                    "its initiation set (see info['action_mask'], or OptionWrapper(masked_choice='substitute'))"
                )
            k = int(np.argmax(self._mask))
        option = self.options[k]
        self._batched.mark()
        point = self.runner.step(np.array([[k]]))
        obs = point.obs[0, 0]
        duration = int(point.option_duration[0, 0])
        self._episode_env_steps += duration
        self.env_steps += duration
        info = {
            **self._batched.last_info,
            "option": option.name,
            "option_duration": duration,
            "option_rewards": list(self._batched.rewards),
            "option_gamma": self.gamma,
            "action_mask": self._new_mask(obs),
            "episode_env_steps": self._episode_env_steps,
            "masked_choice": substituted,
        }
        return obs, float(point.option_return[0, 0]), bool(point.terminated[0]), bool(point.truncated[0]), info
