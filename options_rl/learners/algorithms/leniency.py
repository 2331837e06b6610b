"""Lenient learning's temperatures (Panait et al. 2006; Palmer et al. 2018)."""

from __future__ import annotations

import numpy as np


class LeniencyTable:
    """Per agent, state-bin and option temperatures for lenient learning (Panait et al. 2006;
    Palmer et al. 2018). A negative TD error (target below Q) is forgiven, i.e. ignored, with
    probability 1 - exp(-k * T(s, o)); T starts at 1 and decays by `decay` at every visit."""

    def __init__(
        self,
        n_agents: int,
        n_options: int,
        obs_dim: int,
        k: float = 2.0,
        decay: float = 0.995,
        bins: int = 4,
        table_size: int = 1 << 16,
        seed: int = 0,
    ) -> None:
        self.k, self.decay, self.bins, self.table_size = k, decay, bins, table_size
        self.temperature = np.ones((n_agents, table_size, n_options))
        self._weights = np.random.default_rng(seed).integers(1, 2**31 - 1, size=obs_dim, dtype=np.int64)

    def keys(self, obs: np.ndarray) -> np.ndarray:
        """Hash of the observation rounded to `bins` levels per unit (any range), [..., D] -> [...]."""
        levels = np.floor(np.asarray(obs) * self.bins).astype(np.int64)  # any range: the hash takes any ints
        return (levels @ self._weights) % self.table_size

    def visit(self, agents: np.ndarray, obs: np.ndarray, options: np.ndarray) -> None:
        np.multiply.at(self.temperature, (agents, self.keys(obs), options), self.decay)

    def leniency(self, agents: np.ndarray, obs: np.ndarray, options: np.ndarray) -> np.ndarray:
        return 1.0 - np.exp(-self.k * self.temperature[agents, self.keys(obs), options])
