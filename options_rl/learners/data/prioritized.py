"""Proportional prioritized replay over option transitions: a sum tree and the buffer on top."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.learners.data.option_buffer import OptionReplayBuffer


class SumTree:
    """Binary sum tree over `capacity` leaves: O(log n) priority updates and prefix-sum sampling."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.n_leaves = 1 << max(1, int(np.ceil(np.log2(capacity))))
        self.tree = np.zeros(2 * self.n_leaves)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def leaves(self, inds: np.ndarray) -> np.ndarray:
        return self.tree[self.n_leaves + np.asarray(inds)]

    def update(self, inds: np.ndarray, values: np.ndarray) -> None:
        nodes = self.n_leaves + np.asarray(inds, dtype=np.int64)
        self.tree[nodes] = values
        nodes = np.unique(nodes // 2)
        while nodes[0] >= 1:
            self.tree[nodes] = self.tree[2 * nodes] + self.tree[2 * nodes + 1]
            if nodes[0] == 1:
                break
            nodes = np.unique(nodes // 2)

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index holding each prefix mass (vectorised descent). A descent goes right only
        into a subtree with mass, so rounding at the boundary never lands on an empty leaf."""
        mass = np.array(mass, dtype=np.float64)
        nodes = np.ones(len(mass), dtype=np.int64)
        while nodes[0] < self.n_leaves:
            left = self.tree[2 * nodes]
            right = (mass > left) & (self.tree[2 * nodes + 1] > 0)
            mass -= left * right
            nodes = 2 * nodes + right
        return nodes - self.n_leaves


class PrioritizedOptionReplayBuffer(OptionReplayBuffer):
    """Proportional prioritized replay (Schaul et al. 2016): P(i) = p_i^alpha / sum_k p_k^alpha;
    importance weights w_i = (n * P(i))^-beta, divided by the batch's largest weight.
    New transitions get the largest priority seen so far."""

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        gamma: float = 1.0,
        alpha: float = 0.6,
        eps: float = 1e-6,
        device: str = "cpu",
    ) -> None:
        super().__init__(
            buffer_size, observation_space, action_space, gamma=gamma, device=device, handle_timeout_termination=False
        )
        if not alpha >= 0:
            raise ValueError(f"alpha={alpha!r}: must be >= 0")
        self.alpha, self.eps = float(alpha), float(eps)
        self.tree = SumTree(self.buffer_size)
        self.max_priority = 1.0

    def extend(self, *args: Any, **kwargs: Any) -> np.ndarray:  # type: ignore[override]
        """OptionReplayBuffer.extend, each new slot at the highest priority seen so far.

        Args:
            *args: OptionReplayBuffer.extend's arguments (obs, actions, rewards, next_obs, dones, durations).
            **kwargs: the same, by name.

        Returns:
            [M] the slots written.
        """
        slots = super().extend(*args, **kwargs)
        if len(slots):
            self.tree.update(slots, np.full(len(slots), self.max_priority**self.alpha))
        return slots

    def probabilities(self, inds: np.ndarray) -> np.ndarray:
        """[M] the sampling probability of slots inds [M] (priority^alpha over the total)."""
        return self.tree.leaves(inds) / self.tree.total

    def sample_indices(self, batch_size: int, beta: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Stratified proportional sampling (Schaul et al. 2016).

        Args:
            batch_size: M, the slots drawn (one per equal segment of the priority mass).
            beta: the importance-sampling exponent.
            rng: the generator to draw with.

        Returns:
            (slots [M], importance weights [M] float32, normalised to a maximum of 1).
        """
        n = self.size()
        segment = self.tree.total / batch_size
        mass = (np.arange(batch_size) + rng.random(batch_size)) * segment
        inds = self.tree.find(mass)
        if inds.max(initial=0) >= n:
            raise RuntimeError(
                f"prioritized replay sampled slot {int(inds.max())} of a buffer holding {n}: "
                "the sum tree has priority mass on empty slots"
            )
        weights = (n * self.probabilities(inds)) ** (-beta)
        return inds, (weights / weights.max()).astype(np.float32)

    def update_priorities(self, inds: np.ndarray, td_errors: np.ndarray) -> None:
        """Set the priorities of sampled slots from their TD errors.

        Args:
            inds: [M] slots.
            td_errors: [M] their TD errors; priority |td| + eps.
        """
        priorities = np.abs(td_errors) + self.eps
        self.max_priority = max(self.max_priority, float(priorities.max()))
        self.tree.update(inds, priorities**self.alpha)

    def state(self, bootstrap: bool = True, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """OptionReplayBuffer.state plus the sum tree and the highest priority.

        Args:
            bootstrap: False for Monte Carlo targets (no next observations).
            rebuilt: leave out the REBUILT fields.

        Returns:
            Arrays by field.
        """
        return {
            **super().state(bootstrap, rebuilt),
            "tree": self.tree.tree.copy(),
            "max_priority": np.array([self.max_priority]),
        }

    def restore(self, state: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        """Inverse of `state`.

        Args:
            state: what `state` returned.
            rebuilt: the REBUILT fields were left out.
        """
        super().restore(state, rebuilt)
        self.tree.tree[...] = state["tree"]
        self.max_priority = float(state["max_priority"][0])
