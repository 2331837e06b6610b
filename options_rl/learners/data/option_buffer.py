"""Replay for option selectors: SB3's ReplayBuffer with option durations, per-sample discounts
and batched appends (one buffer per agent)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

from options_rl.learners.data.ring import ring_restore, ring_state


class OptionReplayBufferSamples(NamedTuple):
    """SB3's ReplayBufferSamples, plus the options allowed at each next observation."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor | None = None
    next_action_masks: th.Tensor | None = None  # [batch, K] bool; None: every option allowed


class OptionReplayBuffer(ReplayBuffer):
    """SB3 ReplayBuffer whose samples carry `discounts` = gamma ** (option duration).

    SB3's DQN target reads them: r + (1 - done) * discounts * max_a Q'(s', a). A Monte Carlo
    target is the same formula with done = 1 and r = the return to the episode's end.
    `extend` appends many transitions at once (the library's learners); `add` is SB3's form,
    and reads each option's duration from OptionWrapper's `info["option_duration"]` and the
    options allowed where it ended from `info["action_mask"]` (then samples carry
    `next_action_masks`, which OptionDQN's target max respects).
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
        `replay_buffer_class`), plus `gamma`.

        Args:
            buffer_size: the transitions kept (per env).
            observation_space: the observations' space.
            action_space: Discrete(K), the options.
            gamma: the algorithm's discount (required: the samples' discounts are gamma ** k).
                OptionDQN passes its own.
            device: where sampled tensors go.
            n_envs: the envs of the VecEnv.
            optimize_memory_usage: refused (True): next observations are kept.
            handle_timeout_termination: SB3's: a time limit's end is bootstrapped through.
        """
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
        # [buffer, n_envs, K] bool, made at the first `add` whose infos carry `action_mask`.
        self.next_action_masks: np.ndarray | None = None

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
        if any("action_mask" in info for info in infos):
            n_options = int(self.action_space.n)  # type: ignore[attr-defined]
            if self.next_action_masks is None:
                self.next_action_masks = np.ones((self.buffer_size, self.n_envs, n_options), dtype=bool)
            for env_index, info in enumerate(infos):
                mask = np.asarray(info.get("action_mask", np.ones(n_options)), dtype=bool)
                if mask.shape != (n_options,):
                    raise ValueError(
                        f"OptionReplayBuffer: info['action_mask'] of env {env_index} has shape {mask.shape}, "
                        f"expected ({n_options},)"
                    )
                self.next_action_masks[pos, env_index] = mask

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

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> OptionReplayBufferSamples:  # type: ignore[override]
        """SB3's sampling (ReplayBuffer._get_samples, written out to read each sample's own
        duration and next mask at the env index it draws), with discounts = gamma ** k."""
        env_inds = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        dones = self.dones[batch_inds, env_inds] * (1 - self.timeouts[batch_inds, env_inds])
        masks = None
        if self.next_action_masks is not None:
            masks = th.as_tensor(self.next_action_masks[batch_inds, env_inds], device=self.device)
        return OptionReplayBufferSamples(
            observations=self.to_torch(self._normalize_obs(self.observations[batch_inds, env_inds, :], env)),  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_inds, :]),
            next_observations=self.to_torch(self._normalize_obs(self.next_observations[batch_inds, env_inds, :], env)),  # type: ignore[arg-type]
            dones=self.to_torch(dones.reshape(-1, 1)),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_inds].reshape(-1, 1), env)),
            discounts=self.to_torch((self.gamma ** self.durations[batch_inds, env_inds]).reshape(-1, 1)),
            next_action_masks=masks,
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
