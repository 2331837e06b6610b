"""Replay for option selectors: SB3's ReplayBuffer with option durations, per-sample discounts,
batched appends, and proportional prioritized replay; one buffer per agent."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples


class OptionReplayBuffer(ReplayBuffer):
    """SB3 ReplayBuffer whose samples carry `discounts` = gamma ** (option duration).

    SB3's DQN target reads them: r + (1 - done) * discounts * max_a Q'(s', a). A Monte Carlo
    target is the same formula with done = 1 and r = the return to the episode's end.
    `extend` appends many transitions at once.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Discrete,
                 gamma: float = 1.0, device: str = "cpu") -> None:
        super().__init__(buffer_size, observation_space, action_space, device=device, n_envs=1,
                         optimize_memory_usage=False, handle_timeout_termination=False)
        self.gamma = float(gamma)
        self.durations = np.zeros((self.buffer_size, 1), dtype=np.int64)

    def extend(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
               dones: np.ndarray, durations: np.ndarray) -> np.ndarray:
        """Append M transitions (obs [M, D], actions [M], ...); returns the slots written."""
        m = len(actions)
        if m == 0:
            return np.zeros(0, dtype=np.int64)
        if m > self.buffer_size:
            raise ValueError(f"cannot append {m} transitions to a buffer of {self.buffer_size}")
        slots = (self.pos + np.arange(m)) % self.buffer_size
        self.observations[slots, 0] = obs
        self.next_observations[slots, 0] = next_obs
        self.actions[slots, 0, 0] = actions
        self.rewards[slots, 0] = rewards
        self.dones[slots, 0] = dones
        self.durations[slots, 0] = durations
        self.full = self.full or self.pos + m >= self.buffer_size
        self.pos = int((self.pos + m) % self.buffer_size)
        return slots

    BOOTSTRAP_FIELDS = ("next_observations", "dones", "discounts")

    def arrays(self, inds: np.ndarray, bootstrap: bool = True) -> dict[str, np.ndarray]:
        """The transitions at slots `inds` as numpy arrays (for stacking across agents);
        without `bootstrap`, only what a Monte Carlo target needs (obs, actions, rewards)."""
        out = {
            "observations": self.observations[inds, 0],
            "actions": self.actions[inds, 0, 0].astype(np.int64),
            "rewards": self.rewards[inds, 0],
        }
        if bootstrap:
            out["next_observations"] = self.next_observations[inds, 0]
            out["dones"] = self.dones[inds, 0]
            out["discounts"] = (self.gamma ** self.durations[inds, 0]).astype(np.float32)
        return out

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> ReplayBufferSamples:
        a = self.arrays(batch_inds)
        return ReplayBufferSamples(
            observations=self.to_torch(a["observations"]),
            actions=self.to_torch(a["actions"][:, None]),
            next_observations=self.to_torch(a["next_observations"]),
            dones=self.to_torch(a["dones"][:, None]),
            rewards=self.to_torch(a["rewards"][:, None]),
            discounts=self.to_torch(a["discounts"][:, None]),
        )

    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to restore the buffer (for checkpoints): the filled rows only."""
        n = self.size()
        return {"observations": self.observations[:n], "next_observations": self.next_observations[:n],
                "actions": self.actions[:n], "rewards": self.rewards[:n], "dones": self.dones[:n],
                "durations": self.durations[:n], "pos_full": np.array([self.pos, int(self.full)])}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        pos, full = int(state["pos_full"][0]), bool(state["pos_full"][1])
        n = self.buffer_size if full else pos
        for key in ("observations", "next_observations", "actions", "rewards", "dones", "durations"):
            target = getattr(self, key)
            if state[key].shape != (n,) + target.shape[1:]:
                raise ValueError(f"buffer checkpoint: {key} has shape {state[key].shape}, "
                                 f"expected {(n,) + target.shape[1:]}")
            target[:n] = state[key]
        self.pos, self.full = pos, full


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
        """Leaf index holding each prefix mass (vectorised descent)."""
        mass = np.array(mass, dtype=np.float64)
        nodes = np.ones(len(mass), dtype=np.int64)
        while nodes[0] < self.n_leaves:
            left = self.tree[2 * nodes]
            right = mass > left
            mass -= left * right
            nodes = 2 * nodes + right
        return nodes - self.n_leaves


class PrioritizedOptionReplayBuffer(OptionReplayBuffer):
    """Proportional prioritized replay (Schaul et al. 2016): P(i) = p_i^alpha / sum_k p_k^alpha;
    importance weights w_i = (n * P(i))^-beta, divided by the batch's largest weight.
    New transitions get the largest priority seen so far."""

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Discrete,
                 gamma: float = 1.0, alpha: float = 0.6, eps: float = 1e-6, device: str = "cpu") -> None:
        super().__init__(buffer_size, observation_space, action_space, gamma=gamma, device=device)
        if not alpha >= 0:
            raise ValueError(f"alpha={alpha!r}: must be >= 0")
        self.alpha, self.eps = float(alpha), float(eps)
        self.tree = SumTree(self.buffer_size)
        self.max_priority = 1.0

    def extend(self, *args: Any, **kwargs: Any) -> np.ndarray:
        slots = super().extend(*args, **kwargs)
        if len(slots):
            self.tree.update(slots, np.full(len(slots), self.max_priority ** self.alpha))
        return slots

    def probabilities(self, inds: np.ndarray) -> np.ndarray:
        return self.tree.leaves(inds) / self.tree.total

    def sample_indices(self, batch_size: int, beta: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Stratified proportional sampling; returns (slots, importance weights)."""
        n = self.size()
        segment = self.tree.total / batch_size
        mass = (np.arange(batch_size) + rng.random(batch_size)) * segment
        inds = np.minimum(self.tree.find(mass), n - 1)
        weights = (n * self.probabilities(inds)) ** (-beta)
        return inds, (weights / weights.max()).astype(np.float32)

    def update_priorities(self, inds: np.ndarray, td_errors: np.ndarray) -> None:
        priorities = np.abs(td_errors) + self.eps
        self.max_priority = max(self.max_priority, float(priorities.max()))
        self.tree.update(inds, priorities ** self.alpha)

    def state(self) -> dict[str, np.ndarray]:
        return {**super().state(), "tree": self.tree.tree.copy(), "max_priority": np.array([self.max_priority])}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        super().restore(state)
        self.tree.tree[...] = state["tree"]
        self.max_priority = float(state["max_priority"][0])


class JointReplayBuffer:
    """Team samples for value mixers: every agent's (observation at its last decision, running
    option) at a decision point, the global state then, and the team's return from there on."""

    def __init__(self, capacity: int, n_agents: int, obs_dim: int, state_dim: int) -> None:
        self.capacity = capacity
        self.observations = np.zeros((capacity, n_agents, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, n_agents), dtype=np.int64)
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.returns = np.zeros(capacity, dtype=np.float32)
        self.pos, self.full = 0, False

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    def extend(self, obs: np.ndarray, actions: np.ndarray, states: np.ndarray, returns: np.ndarray) -> None:
        m = len(returns)
        if m > self.capacity:
            raise ValueError(f"cannot append {m} samples to a buffer of {self.capacity}")
        slots = (self.pos + np.arange(m)) % self.capacity
        self.observations[slots], self.actions[slots] = obs, actions
        self.states[slots], self.returns[slots] = states, returns
        self.full = self.full or self.pos + m >= self.capacity
        self.pos = int((self.pos + m) % self.capacity)

    def arrays(self, inds: np.ndarray) -> dict[str, np.ndarray]:
        return {"observations": self.observations[inds], "actions": self.actions[inds],
                "states": self.states[inds], "returns": self.returns[inds]}

    def state(self) -> dict[str, np.ndarray]:
        n = self.size()
        return {"observations": self.observations[:n], "actions": self.actions[:n], "states": self.states[:n],
                "returns": self.returns[:n], "pos_full": np.array([self.pos, int(self.full)])}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        pos, full = int(state["pos_full"][0]), bool(state["pos_full"][1])
        n = self.capacity if full else pos
        for key in ("observations", "actions", "states", "returns"):
            target = getattr(self, key)
            if state[key].shape != (n,) + target.shape[1:]:
                raise ValueError(f"joint buffer checkpoint: {key} has shape {state[key].shape}")
            target[:n] = state[key]
        self.pos, self.full = pos, full


class LeniencyTable:
    """Per agent, state-bin and option temperatures for lenient learning (Panait et al. 2006;
    Palmer et al. 2018). A negative TD error (target below Q) is forgiven, i.e. ignored, with
    probability 1 - exp(-k * T(s, o)); T starts at 1 and decays by `decay` at every visit."""

    def __init__(self, n_agents: int, n_options: int, obs_dim: int, k: float = 2.0, decay: float = 0.995,
                 bins: int = 4, table_size: int = 1 << 16, seed: int = 0) -> None:
        self.k, self.decay, self.bins, self.table_size = k, decay, bins, table_size
        self.temperature = np.ones((n_agents, table_size, n_options))
        self._weights = np.random.default_rng(seed).integers(1, 2**31 - 1, size=obs_dim, dtype=np.int64)

    def keys(self, obs: np.ndarray) -> np.ndarray:
        """Hash of the observation rounded to `bins` levels per unit, [..., D] -> [...]."""
        levels = np.floor(np.clip(obs, 0.0, 1.0) * self.bins).astype(np.int64)
        return (levels @ self._weights) % self.table_size

    def visit(self, agents: np.ndarray, obs: np.ndarray, options: np.ndarray) -> None:
        np.multiply.at(self.temperature, (agents, self.keys(obs), options), self.decay)

    def leniency(self, agents: np.ndarray, obs: np.ndarray, options: np.ndarray) -> np.ndarray:
        return 1.0 - np.exp(-self.k * self.temperature[agents, self.keys(obs), options])
