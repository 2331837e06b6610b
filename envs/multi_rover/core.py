"""BatchedRoverCore: B multi-rover episodes stepped in lockstep (the batched protocol).

    reset(seed) -> obs [B, N, D]
    step(actions [B, N, 2]) -> obs [B, N, D], reward [B], terminated [B], truncated [B], info

All B episodes share the time step, so they end together after `max_cycles` steps; the
episode's end is part of the task (the reward is paid there), so it is reported as
`terminated`, never `truncated`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from options_rl.envs.multi_rover import kernels
from options_rl.envs.multi_rover.config import RoverConfig

ACTION_DIM = 2


def global_state(config: RoverConfig, positions: np.ndarray, headings: np.ndarray, progress: np.ndarray) -> np.ndarray:
    """Global state [B, 4N + L + 1]: per rover (x, y) scaled to [-1, 1], cos and sin of heading, then
    a one-hot of the sequence progress (0 ... L)."""
    scale = np.array([config.world_width / 2, config.world_height / 2])
    per_rover = np.concatenate([positions / scale, np.cos(headings)[..., None], np.sin(headings)[..., None]], axis=-1)
    onehot = np.eye(len(config.sequence) + 1)[progress]
    return np.concatenate([per_rover.reshape(len(progress), -1), onehot], axis=-1).astype(np.float32)


class BatchedRoverCore:
    """The one source of the multi-rover dynamics, vectorised over envs and rovers."""

    replayable = True  # no randomness inside step: an episode follows from its reset seed and the actions

    def __init__(self, config: RoverConfig | None = None, n_envs: int = 1) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r}: must be an integer >= 1")
        self.config = config if config is not None else RoverConfig()
        self.n_envs = int(n_envs)
        self.n_agents = self.config.n_rovers
        self.obs_dim = self.config.obs_dim
        self.action_dim = ACTION_DIM
        cfg = self.config
        self.poi_positions = np.asarray(cfg.poi_positions, dtype=np.float64)
        self.poi_types = np.asarray(cfg.poi_types, dtype=np.int64)
        self.sequence = np.asarray(cfg.sequence, dtype=np.int64)
        self._half_w = cfg.world_width / 2
        self._half_h = cfg.world_height / 2
        self._density = cfg.sensor_model == "density"
        self._rng = np.random.default_rng()
        self.positions = np.zeros((self.n_envs, self.n_agents, 2))
        self.headings = np.zeros((self.n_envs, self.n_agents))
        self._heading_cos = np.ones((self.n_envs, self.n_agents))
        self._heading_sin = np.zeros((self.n_envs, self.n_agents))
        self.progress = np.zeros(self.n_envs, dtype=np.int64)
        self.observed = np.zeros((self.n_envs, len(self.poi_types)), dtype=np.bool_)
        self.t = 0
        self._needs_reset = True

    @property
    def max_cycles(self) -> int:
        """Episode length T (all B episodes end together)."""
        return self.config.max_cycles

    # ------------------------------------------------------------------ protocol
    def reset(
        self,
        seed: int | Sequence[int] | None = None,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start B new episodes; random starts unless `positions` [B, N, 2] / `headings` [B, N] given.
        A sequence of K seeds starts K equal blocks of envs, block k as a B/K-env core would
        start with seed k (several training seeds in one batch)."""
        shape = (self.n_envs, self.n_agents)
        if seed is not None and not isinstance(seed, (int, np.integer)):
            start_pos, start_head = self._block_starts([int(s) for s in seed])
        else:
            if seed is not None:
                self._rng = np.random.default_rng(seed)
            start_pos, start_head = self._random_starts(self._rng, self.n_envs)
        if positions is not None:
            start_pos = self._checked_state("positions", positions, shape + (2,))
            if np.any(np.abs(start_pos[..., 0]) > self._half_w) or np.any(np.abs(start_pos[..., 1]) > self._half_h):
                raise ValueError("reset: positions lie outside the world")
        if headings is not None:
            start_head = self._checked_state("headings", headings, shape)
        self.positions[...] = start_pos
        self.headings[...] = start_head
        np.cos(self.headings, out=self._heading_cos)
        np.sin(self.headings, out=self._heading_sin)
        self.progress[...] = 0
        self.observed[...] = False
        self.t = 0
        self._needs_reset = False
        return self.observe()

    def _random_starts(self, rng: np.random.Generator, n_envs: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform start positions [n_envs, N, 2] in the start square and headings [n_envs, N]."""
        ext = self.config.start_half_extent
        shape = (n_envs, self.n_agents)
        return rng.uniform(-ext, ext, size=shape + (2,)), rng.uniform(-np.pi, np.pi, size=shape)

    def _block_starts(self, seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
        if not seeds or self.n_envs % len(seeds):
            raise ValueError(f"reset: {len(seeds)} block seeds do not split {self.n_envs} envs into equal blocks")
        size = self.n_envs // len(seeds)
        blocks = [self._random_starts(np.random.default_rng(s), size) for s in seeds]
        self._rng = np.random.default_rng(seeds)
        return np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every episode one step. Actions [B, N, 2] in [-1, 1]: (speed, turn)."""
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode ended")
        actions = self.check_actions(actions)
        cfg = self.config
        kernels.move_rovers(
            self.positions,
            self.headings,
            self._heading_cos,
            self._heading_sin,
            actions,
            cfg.max_speed,
            cfg.max_turn,
            self._half_w,
            self._half_h,
        )
        kernels.observe_pois(self.positions, self.poi_positions, cfg.obs_radius, cfg.coupling, self.observed)
        advanced = np.empty(self.n_envs, dtype=np.bool_)
        kernels.advance_sequence(self.observed, self.poi_types, self.sequence, self.progress, advanced)
        self.t += 1
        done = self.t >= cfg.max_cycles
        reward = np.zeros(self.n_envs)
        if done:
            reward[:] = self.progress / len(self.sequence)
            self._needs_reset = True
        terminated = np.full(self.n_envs, done)
        truncated = np.zeros(self.n_envs, dtype=np.bool_)
        info = {
            "positions": self.positions.copy(),
            "headings": self.headings.copy(),
            "progress": self.progress.copy(),
            "observed": self.observed.copy(),
            "advanced": advanced,
            "t": self.t,
        }
        return self.observe(), reward, terminated, truncated, info

    def state(self) -> np.ndarray:
        """Global state [B, 4N + L + 1] (positions, headings, progress one-hot): for centralised critics."""
        return global_state(self.config, self.positions, self.headings, self.progress)

    def observe(self) -> np.ndarray:
        """Observations [B, N, D] (float32) of the current state."""
        obs = np.zeros((self.n_envs, self.n_agents, self.obs_dim), dtype=np.float32)
        time_left = (self.config.max_cycles - self.t) / self.config.max_cycles
        kernels.build_observations(
            self.positions,
            self._heading_cos,
            self._heading_sin,
            self.poi_positions,
            self.poi_types,
            self.config.n_poi_types,
            self.progress,
            self.sequence,
            self._density,
            time_left,
            self.config.time_feature,
            obs,
        )
        return obs

    # ------------------------------------------------------------------ checks
    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        """Return actions as float64 [B, N, 2]; ValueError naming the rover if any is bad."""
        a = np.asarray(actions, dtype=np.float64)
        expected = (self.n_envs, self.n_agents, ACTION_DIM)
        if a.shape != expected:
            raise ValueError(f"actions: expected shape {expected} (envs, rovers, [speed, turn]), got {a.shape}")
        if not np.abs(a).max() <= 1.0:  # one pass; False for NaN too
            b, i, _ = np.argwhere(~(np.abs(a) <= 1.0))[0]
            raise ValueError(
                f"action of rover_{i} (env {b}) is {a[b, i].tolist()}: each component must be finite and in [-1, 1]"
            )
        return a

    def _checked_state(self, name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != shape:
            raise ValueError(f"reset: {name} must have shape {shape}, got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"reset: {name} contains NaN or inf")
        return arr
