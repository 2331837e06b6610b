"""A tiny PettingZoo ParallelEnv for the bring-your-own-env tests: Discrete actions, agents
that finish early, episodes of different lengths, truncation apart from termination."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from options_rl.options import Option, OptionLibrary
from options_rl.registry import register_env_factory, register_scripted

STAY, LEFT, RIGHT = 0, 1, 2


class LineWorld(ParallelEnv):
    """N agents on the integers 0..length. Discrete(3): stay, left, right. An agent that reaches
    `length` gets +1, is terminated and leaves; every step costs each agent `step_cost`. The
    episode is truncated after `max_cycles` steps; it terminates when every agent has left.
    obs: [position / length, t / max_cycles]; state(): every agent's position / length."""

    metadata = {"name": "line_world_v0", "render_modes": []}

    def __init__(
        self,
        n_agents: int = 2,
        length: int = 3,
        max_cycles: int = 10,
        step_cost: float = 0.0,
        starts: list[int] | None = None,
    ) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.length, self.max_cycles, self.step_cost = length, max_cycles, step_cost
        self.starts = starts
        self.agents: list[str] = []
        self.state_space = spaces.Box(0.0, 1.0, (n_agents,), np.float32)
        self._obs_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self._act_space = spaces.Discrete(3)

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None or not hasattr(self, "_rng"):
            self._rng = np.random.default_rng(seed)  # reset(seed=None) continues the stream, as PettingZoo envs do
        n = len(self.possible_agents)
        starts = self.starts if self.starts is not None else self._rng.integers(0, self.length, n).tolist()
        self.pos = {a: int(s) for a, s in zip(self.possible_agents, starts)}
        self.t = 0
        self.agents = list(self.possible_agents)
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        self.t += 1
        rewards, terms, truncs, obs = {}, {}, {}, {}
        for a in self.agents:
            action = actions[a]
            assert isinstance(action, int) and 0 <= action < 3, f"{a}: {action!r}"
            self.pos[a] = int(np.clip(self.pos[a] + (action == RIGHT) - (action == LEFT), 0, self.length))
            arrived = self.pos[a] == self.length
            rewards[a] = (1.0 if arrived else 0.0) - self.step_cost
            terms[a] = arrived
            truncs[a] = self.t >= self.max_cycles and not arrived
            obs[a] = self._obs(a)
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, {a: {} for a in obs}

    def state(self) -> np.ndarray:
        return np.array([self.pos[a] / self.length for a in self.possible_agents], dtype=np.float32)

    def _obs(self, agent: str) -> np.ndarray:
        return np.array([self.pos[agent] / self.length, self.t / self.max_cycles], dtype=np.float32)


@register_scripted
def go_right(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1], RIGHT, dtype=np.int64)


@register_scripted
def stay(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1], STAY, dtype=np.int64)


@register_scripted
def go_left(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1], LEFT, dtype=np.int64)


@register_scripted
def not_at_start(obs: np.ndarray) -> np.ndarray:
    return np.asarray(obs)[..., 0] > 0


for _fn in (go_right, stay, go_left, not_at_start):
    _fn.batched = True  # type: ignore[attr-defined]


def line_options(max_steps: int = 2) -> list[Option]:
    """right, stay, and left (whose initiation set excludes position 0): scripted, saveable by name."""
    return [
        Option(go_right, name="right", max_steps=max_steps),
        Option(stay, name="stay", max_steps=max_steps),
        Option(go_left, name="left", max_steps=max_steps, initiation=not_at_start),
    ]


@register_env_factory
def line_world(length: int = 5, max_cycles: int = 8) -> LineWorld:
    """A 'module:factory' for the zoo's --env."""
    return LineWorld(length=length, max_cycles=max_cycles)


@register_env_factory
def buggy_line_world(length: int = 5) -> LineWorld:
    """A factory with a bug of its own (the zoo must show its traceback, not blame the kwargs)."""
    return LineWorld(length=length, no_such_argument=1)  # type: ignore[call-arg]


class _NoHorizon:
    """LineWorld seen through a wrapper that hides its max_cycles and the env inside it: an
    env that does not say how long its episodes are."""

    def __init__(self, env: LineWorld) -> None:
        self._env = env

    def __getattr__(self, name: str):
        if name in ("max_cycles", "unwrapped", "env"):
            raise AttributeError(name)
        return getattr(self._env, name)


class Wrapped:
    """LineWorld inside a wrapper that does not forward max_cycles, as many wrappers: the
    horizon is found through `env` / `unwrapped`."""

    def __init__(self, env: LineWorld) -> None:
        self.env = env
        self.possible_agents = env.possible_agents
        self.metadata = env.metadata

    def reset(self, *args, **kwargs):
        return self.env.reset(*args, **kwargs)

    def step(self, actions):
        return self.env.step(actions)

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    @property
    def agents(self):
        return self.env.agents


@register_env_factory
def line_world_without_horizon(length: int = 5) -> LineWorld:
    return _NoHorizon(LineWorld(length=length, max_cycles=8))  # type: ignore[return-value]


@register_scripted
def broken_policy(obs: np.ndarray) -> np.ndarray:
    """A scripted skill with a bug of its own."""
    raise RuntimeError("a bug in the user's skill")


broken_policy.batched = True  # type: ignore[attr-defined]


class DiesOnStep(LineWorld):
    """A LineWorld whose process exits at its `at`-th step (a worker that dies)."""

    def __init__(self, at: int = 2) -> None:
        super().__init__()
        self.at, self.steps = at, 0

    def step(self, actions: dict[str, Any]):
        self.steps += 1
        if self.steps >= self.at:
            import os

            os._exit(3)
        return super().step(actions)


@register_env_factory
def dies_on_step() -> LineWorld:
    return DiesOnStep()


@register_env_factory
def raises_on_step() -> LineWorld:
    env = LineWorld()

    def step(actions):
        raise RuntimeError("a bug in the env")

    env.step = step  # type: ignore[method-assign]
    return env


class SignalWorld(ParallelEnv):
    """Two roles with different spaces, for the agent-group tests. The signaller sees which side
    is the goal ([2], one-hot) and says a word (Discrete(2)); the mover on [-1, 1] sees [position,
    the word heard (2, one-hot; zeros before the first)] and moves by 0.5 x its Box(-1, 1, (1,))
    action. After `max_cycles` steps both are paid 1 where the mover ends on the goal's side
    (x >= 0.5 for side 1, x <= -0.5 for side 0), else 0. state(): [goal one-hot, position]."""

    metadata = {"name": "signal_world_v0", "render_modes": []}

    def __init__(self, max_cycles: int = 6) -> None:
        self.possible_agents = ["signaller_0", "mover_0"]
        self.max_cycles = max_cycles
        self.agents: list[str] = []
        self.state_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._spaces = {
            "signaller_0": (spaces.Box(0.0, 1.0, (2,), np.float32), spaces.Discrete(2)),
            "mover_0": (spaces.Box(-1.0, 1.0, (3,), np.float32), spaces.Box(-1.0, 1.0, (1,), np.float32)),
        }

    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][1]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None or not hasattr(self, "_rng"):
            self._rng = np.random.default_rng(seed)
        self.goal, self.x, self.word, self.t = int(self._rng.integers(2)), 0.0, -1, 0
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        said, move = actions["signaller_0"], actions["mover_0"]
        assert isinstance(said, int) and said in (0, 1), f"signaller_0: {said!r}"
        assert isinstance(move, np.ndarray) and move.shape == (1,) and move.dtype == np.float32, f"mover_0: {move!r}"
        self.t += 1
        self.x = float(np.clip(self.x + 0.5 * float(move[0]), -1.0, 1.0))
        self.word = said
        end = self.t >= self.max_cycles
        won = end and (self.x >= 0.5 if self.goal == 1 else self.x <= -0.5)
        obs = self._observations()
        rewards = {a: float(won) for a in self.agents}
        terms = {a: False for a in self.agents}
        truncs = {a: end for a in self.agents}
        if end:
            self.agents = []
        return obs, rewards, terms, truncs, {a: {} for a in obs}

    def state(self) -> np.ndarray:
        return np.array([self.goal == 0, self.goal == 1, self.x], dtype=np.float32)

    def _observations(self) -> dict[str, np.ndarray]:
        heard = np.zeros(2, np.float32)
        if self.word >= 0:
            heard[self.word] = 1.0
        goal = np.zeros(2, np.float32)
        goal[self.goal] = 1.0
        return {"signaller_0": goal, "mover_0": np.concatenate([[self.x], heard]).astype(np.float32)}


@register_env_factory
def signal_world(max_cycles: int = 6) -> SignalWorld:
    return SignalWorld(max_cycles=max_cycles)


@register_scripted
def say_0(obs: np.ndarray) -> np.ndarray:
    return np.zeros(np.shape(obs)[:-1], dtype=np.int64)


@register_scripted
def say_1(obs: np.ndarray) -> np.ndarray:
    return np.ones(np.shape(obs)[:-1], dtype=np.int64)


@register_scripted
def move_left(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1] + (1,), -1.0, dtype=np.float32)


@register_scripted
def move_right(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1] + (1,), 1.0, dtype=np.float32)


for _fn in (say_0, say_1, move_left, move_right):
    _fn.batched = True  # type: ignore[attr-defined]


def signal_libraries(max_steps: int = 2) -> dict[str, list[Option]]:
    """One list of scripted options per role of SignalWorld."""
    return {
        "signaller": [
            Option(say_0, name="say_0", max_steps=max_steps),
            Option(say_1, name="say_1", max_steps=max_steps),
        ],
        "mover": [
            Option(move_left, name="left", max_steps=max_steps),
            Option(move_right, name="right", max_steps=max_steps),
        ],
    }


def save_signal_skills(folder: Path) -> dict[str, Path]:
    """Each role's library of SignalWorld saved in `folder`: {group: path} for --skills."""
    env = SignalWorld()
    paths = {}
    for g, (name, options) in enumerate(signal_libraries().items()):
        agent = env.possible_agents[g]
        library = OptionLibrary(
            options, observation_space=env.observation_space(agent), action_space=env.action_space(agent)
        )
        paths[name] = library.save(Path(folder) / f"{name}.npz")
    return paths
