"""Small deterministic Gymnasium tasks for the option wrapper tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class Corridor(gym.Env):
    """x in [0, length] from x = start; action a in [-1, 1] moves x by a. Reaching the far end
    pays `goal_reward`, reaching 0 (when start > 0) pays the decoy `near_reward`; both end the
    episode. Otherwise `step_reward(t)` per step; truncated after `max_steps`."""

    def __init__(
        self,
        length: float = 30.0,
        max_steps: int = 60,
        goal_reward: float = 1.0,
        step_reward=lambda t: 0.0,
        start: float = 0.0,
        near_reward: float = 0.0,
    ) -> None:
        self.length, self.max_steps, self.goal_reward, self.step_reward = length, max_steps, goal_reward, step_reward
        self.start, self.near_reward = start, near_reward
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = self.start, 0
        return self._obs(), {}

    def step(self, action):
        self.x = float(np.clip(self.x + float(np.asarray(action).reshape(-1)[0]), 0.0, self.length))
        self.t += 1
        at_goal = self.x >= self.length
        at_decoy = self.start > 0 and self.x <= 0.0
        terminated = at_goal or at_decoy
        if at_goal:
            reward = self.goal_reward
        elif at_decoy:
            reward = self.near_reward
        else:
            reward = float(self.step_reward(self.t))
        return self._obs(), reward, terminated, self.t >= self.max_steps and not terminated, {}

    def _obs(self):
        return np.array([self.x / self.length], dtype=np.float32)


class DiscreteCorridor(gym.Wrapper):
    """The flat agent's version of a corridor: Discrete(2) = step left / step right."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(2)

    def step(self, action):
        return self.env.step(np.array([1.0 if int(action) == 1 else -1.0]))


class KeyCorridor(gym.Env):
    """Fetch a key at the far end x = length, then come back to x = 0 (pays 1). Coming back
    without the key pays the decoy 0.1. Start at x = start; obs (x / length, has_key).
    No constant action sequence solves it: the choice must depend on the state."""

    def __init__(self, length: float = 40.0, start: float = 5.0, max_steps: int = 120) -> None:
        self.length, self.start, self.max_steps = length, start, max_steps
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t, self.key = self.start, 0, False
        return self._obs(), {}

    def step(self, action):
        self.x = float(np.clip(self.x + float(np.asarray(action).reshape(-1)[0]), 0.0, self.length))
        self.t += 1
        self.key = self.key or self.x >= self.length
        terminated = self.x <= 0.0
        reward = (1.0 if self.key else 0.1) if terminated else 0.0
        return self._obs(), reward, terminated, self.t >= self.max_steps and not terminated, {}

    def _obs(self):
        return np.array([self.x / self.length, float(self.key)], dtype=np.float32)


class MatrixGame:
    """A one-step cooperative game on the batched protocol: each of 2 agents outputs its option
    index as a 1-d action; the team reward is payoff[a0, a1]. Observations are constant."""

    n_agents = 2
    obs_dim = 2
    max_cycles = 1

    def __init__(self, payoff, n_envs: int = 16) -> None:
        self.payoff = np.asarray(payoff, dtype=np.float64)
        self.n_envs = n_envs

    def reset(self, seed=None, **kwargs):
        return np.ones((self.n_envs, 2, self.obs_dim), dtype=np.float32)

    def step(self, actions):
        a = np.rint(np.asarray(actions)[..., 0]).astype(int)
        reward = self.payoff[a[:, 0], a[:, 1]]
        done = np.ones(self.n_envs, dtype=bool)
        return self.reset(), reward, done, np.zeros(self.n_envs, dtype=bool), {}


def index_options(n: int):
    """Options that output their own index as the action, for MatrixGame."""
    from options_rl.options import Option

    def constant(k):
        f = lambda obs: np.full(np.shape(obs)[:-1] + (1,), float(k))  # noqa: E731
        f.batched = True
        return f

    return [Option(constant(k), name=f"a{k}", max_steps=1) for k in range(n)]


class StepLine(gym.Env):
    """Positions 0..length on a line, observed one-hot; action 1 moves right, 0 stays. Reaching
    `length` pays 1 and ends the episode; truncated after `max_steps`."""

    def __init__(self, length: int = 3, max_steps: int = 20) -> None:
        self.length, self.max_steps = length, max_steps
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(length + 1,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0, 0
        return self._obs(), {}

    def step(self, action):
        self.x = min(self.x + int(action), self.length)
        self.t += 1
        terminated = self.x == self.length
        return self._obs(), float(terminated), terminated, self.t >= self.max_steps and not terminated, {}

    def _obs(self):
        obs = np.zeros(self.length + 1, dtype=np.float32)
        obs[self.x] = 1.0
        return obs


def move_right(obs: np.ndarray) -> np.ndarray:
    return np.ones(np.shape(obs)[:-1], dtype=np.int64)


move_right.batched = True  # type: ignore[attr-defined]


class ImageGrid(gym.Env):
    """A size x size room seen as an image obs [size, size, 2] uint8 (channel 0: the agent, 1:
    the goal); Discrete(4) moves (0 right, 1 down, 2 left, 3 up). The agent starts at (0, 0),
    the goal is the far corner: reaching it pays 1 and ends the episode; truncated after
    `max_steps`."""

    metadata = {"render_modes": []}

    def __init__(self, size: int = 5, max_steps: int = 40) -> None:
        self.size, self.max_steps = size, max_steps
        self.observation_space = gym.spaces.Box(0, 255, shape=(size, size, 2), dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(4)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = (0, 0), 0
        return self._obs(), {}

    def step(self, action):
        dr, dc = [(0, 1), (1, 0), (0, -1), (-1, 0)][int(action)]
        r, c = self.pos
        self.pos = (min(max(r + dr, 0), self.size - 1), min(max(c + dc, 0), self.size - 1))
        self.t += 1
        at_goal = self.pos == (self.size - 1, self.size - 1)
        return self._obs(), float(at_goal), at_goal, self.t >= self.max_steps and not at_goal, {}

    def _obs(self):
        image = np.zeros((self.size, self.size, 2), dtype=np.uint8)
        image[self.pos[0], self.pos[1], 0] = 255
        image[-1, -1, 1] = 255
        return image


def agent_cell(image: np.ndarray) -> tuple[int, int]:
    """(row, column) of the agent in one ImageGrid observation [size, size, 2]."""
    row, col = np.argwhere(image[..., 0] > 0)[0]
    return int(row), int(col)


gym.register("ImageGrid-v0", entry_point="tests.tiny_envs:ImageGrid", max_episode_steps=40)
