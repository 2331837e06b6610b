"""The joint buffer of team samples for value mixers (VDN, QMIX)."""

from __future__ import annotations

import numpy as np

from options_rl.learners.data.ring import ring_restore, ring_state


class JointReplayBuffer:
    """Team samples for value mixers: every agent's (observation at its last decision, running
    option) at a decision point, which agents were still in the episode, the global state then,
    and the team's return from there on; with `td`, also the step to the next team point that
    TD targets need (see TeamTransitions: reward, steps, the next point's observations,
    options, deciding and alive agents and state, and whether nothing follows)."""

    MC_ARRAYS = ("observations", "actions", "states", "returns", "alive")
    TD_ARRAYS = (
        "rewards",
        "durations",
        "next_observations",
        "next_options",
        "next_deciding",
        "next_alive",
        "next_states",
        "terminal",
    )

    def __init__(self, capacity: int, n_agents: int, obs_dim: int, state_dim: int, td: bool = False) -> None:
        self.capacity, self.td = capacity, bool(td)
        self.observations = np.zeros((capacity, n_agents, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, n_agents), dtype=np.int64)
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.returns = np.zeros(capacity, dtype=np.float32)
        self.alive = np.ones((capacity, n_agents), dtype=bool)
        if self.td:
            self.rewards = np.zeros(capacity, dtype=np.float32)
            self.durations = np.zeros(capacity, dtype=np.int64)
            self.next_observations = np.zeros((capacity, n_agents, obs_dim), dtype=np.float32)
            self.next_options = np.zeros((capacity, n_agents), dtype=np.int64)
            self.next_deciding = np.zeros((capacity, n_agents), dtype=bool)
            self.next_alive = np.zeros((capacity, n_agents), dtype=bool)
            self.next_states = np.zeros((capacity, state_dim), dtype=np.float32)
            self.terminal = np.ones(capacity, dtype=bool)
        self.ARRAYS = self.MC_ARRAYS + (self.TD_ARRAYS if self.td else ())
        # what a replay log rebuilds (replay_log.py)
        self.REBUILT = ("observations", "states") + (("next_observations", "next_states") if self.td else ())
        self.pos, self.full = 0, False
        self.version = 0  # counts the changes of the contents (extend, restore, adopt)
        self._above_median: tuple[int, np.ndarray] | None = None

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    @property
    def buffer_size(self) -> int:
        """The capacity, under the name SB3's buffers give it."""
        return self.capacity

    def extend(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        states: np.ndarray,
        returns: np.ndarray,
        alive: np.ndarray | None = None,
        td_fields: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Append M samples (obs [M, N, D], actions [M, N], states [M, S], returns [M], alive
        [M, N] bool, None: everyone; with `td`, td_fields: each TD_ARRAYS field [M, ...]); more
        than the capacity go in as consecutive chunks (the ring keeps the newest)."""
        m = len(returns)
        if alive is None:
            alive = np.ones(actions.shape, dtype=bool)
        if self.td and (td_fields is None or set(td_fields) != set(self.TD_ARRAYS)):
            raise ValueError(f"a TD joint buffer stores {list(self.TD_ARRAYS)} too (collect the team's steps)")
        if m > self.capacity:
            for lo in range(0, m, self.capacity):
                hi = lo + self.capacity
                chunk = None if td_fields is None else {k: v[lo:hi] for k, v in td_fields.items()}
                self.extend(obs[lo:hi], actions[lo:hi], states[lo:hi], returns[lo:hi], alive[lo:hi], chunk)
            return
        slots = (self.pos + np.arange(m)) % self.capacity
        self.observations[slots], self.actions[slots] = obs, actions
        self.states[slots], self.returns[slots] = states, returns
        self.alive[slots] = alive
        if self.td:
            assert td_fields is not None
            for key in self.TD_ARRAYS:
                getattr(self, key)[slots] = td_fields[key]
        self.full = self.full or self.pos + m >= self.capacity
        self.pos = int((self.pos + m) % self.capacity)
        self.version += 1

    def above_median_slots(self) -> np.ndarray:
        """The filled slots [K] whose return is above the median of the filled slots' returns
        (ascending; empty where none is), recomputed only after the contents change."""
        if self._above_median is None or self._above_median[0] != self.version:
            returns = self.returns[: self.size()]
            slots = np.flatnonzero(returns > np.median(returns)) if len(returns) else np.zeros(0, np.int64)
            self._above_median = (self.version, slots)
        return self._above_median[1]

    def arrays(self, inds: np.ndarray) -> dict[str, np.ndarray]:
        """The samples at slots inds [M]: observations [M, N, D], actions [M, N], states [M, S],
        returns [M], alive [M, N] (and with `td` the TD_ARRAYS fields)."""
        return {key: getattr(self, key)[inds] for key in self.ARRAYS}

    def adopt(self, arrays: dict[str, np.ndarray]) -> None:
        """Hold the buffer in `arrays` (one per ARRAYS name, views of a larger array, e.g. every
        seed's), which must already hold its contents."""
        for key in self.ARRAYS:
            setattr(self, key, arrays[key])
        self.version += 1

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
        self.version += 1
