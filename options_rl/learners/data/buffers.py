"""Replay for option selectors: SB3's ReplayBuffer with option durations, per-sample discounts,
batched appends, and proportional prioritized replay (one buffer per agent); and the joint
buffer of team samples for value mixers."""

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
    `extend` appends many transitions at once (the library's learners); `add` is SB3's form,
    and reads each option's duration from OptionWrapper's `info["option_duration"]`.
    """

    ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "durations")

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        gamma: float | None = None,
        device: Any = "cpu",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
    ) -> None:
        """SB3's ReplayBuffer arguments (so that it serves as an SB3 algorithm's
        `replay_buffer_class`), plus `gamma`, the algorithm's discount (required: the samples'
        discounts are gamma ** k). OptionDQN passes its own."""
        if gamma is None or not 0.0 <= float(gamma) <= 1.0:
            raise ValueError(
                f"OptionReplayBuffer: gamma={gamma!r}: give the algorithm's discount in [0, 1] "
                "(with SB3: replay_buffer_kwargs={'gamma': ...}, or use OptionDQN, which passes its own)"
            )
        if optimize_memory_usage:
            raise ValueError(
                "OptionReplayBuffer: optimize_memory_usage=True is not supported (next observations are kept)"
            )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.gamma = float(gamma)
        self.durations = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        duration: int | np.ndarray | list[int] | None = None,
    ) -> None:
        """SB3's add for one step of its n_envs envs (what DQN.learn calls on an OptionWrapper).

        An option's reward discounted with another gamma than this buffer's (OptionWrapper's
        `info["option_gamma"]`) is refused: its target would mix two discounts.

        Args:
            obs: [n_envs, D] observations where the options started.
            next_obs: [n_envs, D] observations where they ended.
            action: [n_envs] (or [n_envs, 1]) the options chosen.
            reward: [n_envs] each option's discounted reward sum_j gamma^j r_j.
            done: [n_envs] episode ends.
            infos: SB3's per-env infos.
            duration: each option's duration k; else `info["option_duration"]` (what OptionWrapper
                reports), else 1 (a primitive action).
        """
        for info in infos:
            wrapped = info.get("option_gamma")
            if wrapped is not None and not np.isclose(float(wrapped), self.gamma, rtol=0, atol=1e-12):
                raise ValueError(
                    f"OptionReplayBuffer: the option wrapper discounts with gamma={wrapped!r}, the algorithm "
                    f"with gamma={self.gamma!r}: give OptionWrapper(..., gamma={self.gamma!r})"
                )
        pos = self.pos
        super().add(obs, next_obs, action, reward, done, infos)
        if duration is None:
            duration = [int(info.get("option_duration", 1)) for info in infos]
        self.durations[pos] = np.asarray(duration, dtype=np.int64).reshape(self.n_envs)

    def extend(  # type: ignore[override]  # batched: M transitions at once, returns their slots
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        dones: np.ndarray,
        durations: np.ndarray,
    ) -> np.ndarray:
        """Append M transitions at once (the selectors' collector).

        Args:
            obs: [M, D] where the options started.
            actions: [M] the options chosen.
            rewards: [M] discounted option rewards (or Monte Carlo returns).
            next_obs: [M, D] where they ended.
            dones: [M] whether no bootstrap follows (the agent's episode ended).
            durations: [M] each option's duration k (the target discounts by gamma^k).

        Returns:
            [M] the slots written.
        """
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
    REBUILT = ("observations", "next_observations")  # what a replay log rebuilds (replay_log.py)

    def arrays(self, inds: np.ndarray, bootstrap: bool = True) -> dict[str, np.ndarray]:
        """The transitions at some slots, as numpy arrays (for stacking across agents).

        Args:
            inds: [M] slots.
            bootstrap: False for a Monte Carlo target: only obs, actions and rewards.

        Returns:
            Arrays by field, each [M, ...].
        """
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
        """SB3's sampling (ReplayBuffer._get_samples, written out to read each sample's own
        duration at the env index it draws), with discounts = gamma ** k."""
        env_inds = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        dones = self.dones[batch_inds, env_inds] * (1 - self.timeouts[batch_inds, env_inds])
        return ReplayBufferSamples(
            observations=self.to_torch(self._normalize_obs(self.observations[batch_inds, env_inds, :], env)),  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_inds, :]),
            next_observations=self.to_torch(self._normalize_obs(self.next_observations[batch_inds, env_inds, :], env)),  # type: ignore[arg-type]
            dones=self.to_torch(dones.reshape(-1, 1)),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_inds].reshape(-1, 1), env)),
            discounts=self.to_torch((self.gamma ** self.durations[batch_inds, env_inds]).reshape(-1, 1)),
        )

    def state(self, bootstrap: bool = True, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """Everything needed to restore the buffer (for checkpoints): the filled rows only.

        Args:
            bootstrap: False for Monte Carlo targets: no next observations, which nothing reads.
            rebuilt: leave out the REBUILT fields (a replay log rebuilds them).

        Returns:
            Arrays by field.
        """
        skip = set(self.REBUILT if rebuilt else ()) | (set() if bootstrap else {"next_observations"})
        return ring_state(self, tuple(k for k in self.ARRAYS if k not in skip), self.size())

    def restore(self, state: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        """Inverse of `state`.

        Args:
            state: what `state` returned.
            rebuilt: the REBUILT fields were left out (and are left as they are).
        """
        optional = {"next_observations"} | set(self.REBUILT if rebuilt else ())
        keys = tuple(k for k in self.ARRAYS if k in state or k not in optional)
        ring_restore(self, keys, state, self.buffer_size, "replay buffer")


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


class JointReplayBuffer:
    """Team samples for value mixers: every agent's (observation at its last decision, running
    option) at a decision point, which agents were still in the episode, the global state then,
    and the team's return from there on."""

    def __init__(self, capacity: int, n_agents: int, obs_dim: int, state_dim: int) -> None:
        self.capacity = capacity
        self.observations = np.zeros((capacity, n_agents, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, n_agents), dtype=np.int64)
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.returns = np.zeros(capacity, dtype=np.float32)
        self.alive = np.ones((capacity, n_agents), dtype=bool)
        self.pos, self.full = 0, False

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    @property
    def buffer_size(self) -> int:
        """The capacity, under the name SB3's buffers give it."""
        return self.capacity

    ARRAYS = ("observations", "actions", "states", "returns", "alive")
    REBUILT = ("observations", "states")  # what a replay log rebuilds (replay_log.py)

    def extend(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        states: np.ndarray,
        returns: np.ndarray,
        alive: np.ndarray | None = None,
    ) -> None:
        """Append M samples (obs [M, N, D], actions [M, N], states [M, S], returns [M], alive
        [M, N] bool, None: everyone); more than the capacity go in as consecutive chunks (the
        ring keeps the newest)."""
        m = len(returns)
        if alive is None:
            alive = np.ones(actions.shape, dtype=bool)
        if m > self.capacity:
            for lo in range(0, m, self.capacity):
                hi = lo + self.capacity
                self.extend(obs[lo:hi], actions[lo:hi], states[lo:hi], returns[lo:hi], alive[lo:hi])
            return
        slots = (self.pos + np.arange(m)) % self.capacity
        self.observations[slots], self.actions[slots] = obs, actions
        self.states[slots], self.returns[slots] = states, returns
        self.alive[slots] = alive
        self.full = self.full or self.pos + m >= self.capacity
        self.pos = int((self.pos + m) % self.capacity)

    def arrays(self, inds: np.ndarray) -> dict[str, np.ndarray]:
        """The samples at slots inds [M]: observations [M, N, D], actions [M, N], states [M, S],
        returns [M], alive [M, N]."""
        return {key: getattr(self, key)[inds] for key in self.ARRAYS}

    def adopt(self, arrays: dict[str, np.ndarray]) -> None:
        """Hold the buffer in `arrays` (one per ARRAYS name, views of a larger array, e.g. every
        seed's), which must already hold its contents."""
        for key in self.ARRAYS:
            setattr(self, key, arrays[key])

    def state(self, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """The filled rows (with `rebuilt`, none of the REBUILT fields) and the ring position."""
        skip = self.REBUILT if rebuilt else ()
        return ring_state(self, tuple(k for k in self.ARRAYS if k not in skip), self.size())

    def restore(self, state: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        """Inverse of `state` (the REBUILT fields, with `rebuilt`, are left as they are). A
        checkpoint from before the alive mask was kept restores as everyone alive, as it trained."""
        skip = self.REBUILT if rebuilt else ()
        if "alive" not in state and "returns" in state:
            state = {**state, "alive": np.ones((len(state["returns"]), self.alive.shape[1]), dtype=bool)}
        ring_restore(self, tuple(k for k in self.ARRAYS if k not in skip), state, self.capacity, "joint buffer")


def stacked_rows(storage: dict[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
    """G stacked buffers' rows at their slots indices [G, M], from storage {name: [G, capacity,
    ...]} (views are fine), one flat take per array: {name: [G, M, ...]}."""
    g, m = indices.shape
    capacity = next(iter(storage.values())).shape[1]
    rows = (indices + capacity * np.arange(g)[:, None]).ravel()
    return {
        key: array.reshape((g * capacity,) + array.shape[2:]).take(rows, axis=0).reshape((g, m) + array.shape[2:])
        for key, array in storage.items()
    }


def ring_state(buffer: Any, keys: tuple[str, ...], n: int) -> dict[str, np.ndarray]:
    """The first n rows of each named array of a ring buffer, plus its write position and fill."""
    return {**{key: getattr(buffer, key)[:n] for key in keys}, "pos_full": np.array([buffer.pos, int(buffer.full)])}


def ring_restore(buffer: Any, keys: tuple[str, ...], state: dict[str, np.ndarray], capacity: int, what: str) -> None:
    """Inverse of ring_state; every array's shape is checked before anything is written."""
    if "pos_full" not in state:
        raise ValueError(f"{what} checkpoint: 'pos_full' is missing")
    pos, full = int(state["pos_full"][0]), bool(state["pos_full"][1])
    if not 0 <= pos < max(capacity, 1) + (0 if full else 1):
        raise ValueError(f"{what} checkpoint: position {pos} is outside a buffer of {capacity}")
    n = capacity if full else pos
    for key in keys:
        if key not in state:
            raise ValueError(f"{what} checkpoint: array {key!r} is missing")
        expected = (n,) + getattr(buffer, key).shape[1:]
        if state[key].shape != expected:
            raise ValueError(f"{what} checkpoint: {key} has shape {state[key].shape}, expected {expected}")
    for key in keys:
        getattr(buffer, key)[:n] = state[key]
    buffer.pos, buffer.full = pos, full
