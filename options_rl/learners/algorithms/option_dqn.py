"""SB3's DQN on an option wrapper: semi-MDP targets, initiation sets respected, budgets in env steps.

SB3's DQN discounts every transition by gamma; a transition of OptionWrapper is an option that
ran k primitive steps, and its value is discounted by gamma^k. `OptionReplayBuffer` (SB3's
`replay_buffer_class`) records each option's k from `info["option_duration"]` and hands DQN
`discounts` = gamma^k, which SB3's DQN uses in place of gamma.

`OptionDQN` adds what a DQN over options needs and SB3's DQN does not have:
- initiation sets (the env's `action_masks()`, as sb3-contrib's MaskablePPO reads them) in the
  exploration, in the greedy choice and in the target's max over next options;
- `predict(obs, action_masks=...)`;
- `timestep_unit="env_step"`: every SB3 counter that reads `num_timesteps` counts primitive
  env steps instead of decisions (below).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer

TIMESTEP_UNITS = ("decision", "env_step")


class OptionDQN(DQN):
    """`DQN(policy, env, gamma=...)` over options: targets discounted by gamma^k, initiation sets
    respected, and optionally every budget in primitive env steps.

    What SB3's counters count, with `timestep_unit`:

    | counter | "decision" (SB3's own) | "env_step" |
    |---|---|---|
    | `learn(total_timesteps)`, `num_timesteps` | option choices | primitive env steps |
    | `learning_starts`, `exploration_fraction` | option choices | primitive env steps |
    | `target_update_interval` | option choices | primitive env steps |
    | `train_freq`, `gradient_steps`, `buffer_size` | option choices | option choices |
    | Monitor's `ep_len_mean` | option choices | option choices |
    | `rollout/ep_env_steps_mean` (logged) | primitive env steps | primitive env steps |

    In env steps, as in decisions, SB3 ends a run after the rollout (`train_freq` decisions)
    that reaches `total_timesteps`: it may run up to `train_freq` options beyond it
    (`num_timesteps` says how far; `EnvStepBudget` stops at the first decision past a budget).

    Args:
        policy: as SB3's DQN ("MlpPolicy", "CnnPolicy", ...).
        env: an OptionWrapper (or a VecEnv of them); its gamma must equal `gamma`.
        gamma: the discount per primitive step.
        replay_buffer_kwargs: passed to OptionReplayBuffer (its gamma is this one).
        timestep_unit: "decision" (SB3's counting: one timestep per option choice) or "env_step"
            (one per primitive step: the table above).
        **kwargs: SB3 DQN's other arguments.
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        gamma: float = 0.99,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        timestep_unit: str = "decision",
        **kwargs: Any,
    ) -> None:
        if timestep_unit not in TIMESTEP_UNITS:
            raise ValueError(f"OptionDQN: timestep_unit={timestep_unit!r}: must be one of {TIMESTEP_UNITS}")
        self.timestep_unit = timestep_unit
        buffer_kwargs = dict(replay_buffer_kwargs or {})
        if buffer_kwargs.get("gamma", gamma) != gamma:
            raise ValueError(
                f"OptionDQN: replay_buffer_kwargs gamma={buffer_kwargs['gamma']!r} differs from gamma={gamma!r}"
            )
        buffer_kwargs["gamma"] = gamma
        kwargs.setdefault("replay_buffer_class", OptionReplayBuffer)
        buffer_class = kwargs["replay_buffer_class"]
        if not isinstance(buffer_class, type) or not issubclass(buffer_class, OptionReplayBuffer):
            raise ValueError("OptionDQN: replay_buffer_class must be an OptionReplayBuffer (it records the durations)")
        if issubclass(buffer_class, PrioritizedOptionReplayBuffer):
            raise ValueError(
                "OptionDQN: replay_buffer_class=PrioritizedOptionReplayBuffer is the selectors' prioritized replay "
                "(SelectorConfig(replay='prioritized')); SB3's DQN neither weights its samples nor updates their "
                "priorities, so it is refused here: use OptionReplayBuffer"
            )
        self.decisions = 0  # option choices made, whatever timestep_unit counts
        self._last_target_update = 0
        self.ep_env_steps_buffer: deque[int] = deque(maxlen=100)
        self._masks_env: Any = None  # the env whose `action_masks` support was last looked up
        self._env_has_masks = False
        super().__init__(policy, env, gamma=gamma, replay_buffer_kwargs=buffer_kwargs, **kwargs)
        wrapper_gammas = (
            set(self.env.get_attr("gamma")) if self.env is not None and self.env.has_attr("gamma") else set()
        )
        if wrapper_gammas and wrapper_gammas != {gamma}:
            raise ValueError(
                f"OptionDQN: gamma={gamma!r}, but the option wrapper discounts inside options by {sorted(wrapper_gammas)}: "
                "give both the same gamma"
            )

    # ------------------------------------------------------------------ acting
    def _env_action_masks(self) -> np.ndarray | None:
        """[n_envs, K] bool: the options each env's agent may start now, or None where the env
        has no `action_masks()`."""
        if self.env is None:
            return None
        if self._masks_env is not self.env:  # has_attr asks every env (a pipe each, in workers): once per env
            self._masks_env, self._env_has_masks = self.env, self.env.has_attr("action_masks")
        if not self._env_has_masks:
            return None
        return np.stack([np.asarray(m, dtype=bool) for m in self.env.env_method("action_masks")])

    def _sample_masked(self, masks: np.ndarray) -> np.ndarray:
        """[n] options drawn uniformly among those each mask row [n, K] allows (the action space's
        seeded RNG, as SB3's own exploration)."""
        return np.array([self.action_space.sample(mask=row.astype(np.int8)) for row in masks])

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's exploration (uniform during warm-up, then epsilon-greedy), over the options
        the env's initiation sets allow."""
        masks = self._env_action_masks()
        if masks is None:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        if self.num_timesteps < learning_starts:
            action = self._sample_masked(masks)
        else:
            action, _ = self.predict(self._last_obs, deterministic=False, action_masks=masks)  # type: ignore[arg-type]
        return action, action

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's DQN.predict (epsilon-greedy unless `deterministic`), within `action_masks`.

        Args:
            observation: one observation or a batch [n, *obs shape].
            state: unused (SB3's recurrent state), returned as given.
            episode_start: unused (SB3's recurrent episode starts).
            deterministic: the greedy choice, without exploration.
            action_masks: [K] or [n, K] bool, the options that may start (the env's
                `action_masks()`); None: every option.

        Returns:
            (the options chosen [n] or a scalar for one observation, state).
        """
        if action_masks is None:
            return super().predict(observation, state, episode_start, deterministic)
        vectorized = self.policy.is_vectorized_observation(observation)
        masks = np.asarray(action_masks, dtype=bool).reshape(-1, int(self.action_space.n))  # type: ignore[attr-defined]
        if not masks.any(axis=1).all():
            raise ValueError(f"OptionDQN.predict: a row of action_masks allows no option: {masks.astype(int).tolist()}")
        if not deterministic and np.random.rand() < self.exploration_rate:
            action = self._sample_masked(masks)
        else:
            self.policy.set_training_mode(False)
            obs_tensor, _ = self.policy.obs_to_tensor(observation)
            with th.no_grad():
                q_values = self.q_net(obs_tensor)
            allowed = th.as_tensor(masks, device=q_values.device)
            action = q_values.masked_fill(~allowed, -th.inf).argmax(dim=1).cpu().numpy()
        if len(action) != len(masks):
            raise ValueError(f"OptionDQN.predict: {len(masks)} mask rows for {len(action)} observations")
        return (action if vectorized else action[0]), state

    # ------------------------------------------------------------------ learning
    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's DQN.train, with the target's max taken over the options allowed at the next
        observation (the replay's `next_action_masks`, where the env reports masks):
        r + (1 - done) * gamma^k * max_{o' allowed at s'} Q_target(s', o'), with 0 for the max
        where no option may start at s'.

        Args:
            gradient_steps: the gradient steps to take.
            batch_size: the transitions of each.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_q_values = self.q_net_target(replay_data.next_observations)
                next_masks = getattr(replay_data, "next_action_masks", None)
                if next_masks is not None:
                    # where no option may start (as at a terminal) the next value is 0
                    best = next_q_values.masked_fill(~next_masks, -th.inf).max(dim=1).values
                    next_q_values = th.where(next_masks.any(dim=1), best, th.zeros_like(best)).reshape(-1, 1)
                else:
                    next_q_values = next_q_values.max(dim=1).values.reshape(-1, 1)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            current_q_values = th.gather(self.q_net(replay_data.observations), dim=1, index=replay_data.actions.long())
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    # ------------------------------------------------------------------ counting
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        """SB3's set-up; a fresh count also restarts the decisions and the target copy's clock."""
        if reset_num_timesteps:
            self.decisions = 0
            self._last_target_update = 0
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """SB3's episode statistics, plus the options' env steps. SB3's collect_rollouts calls it
        right after adding one timestep per env and before anything reads `num_timesteps`
        again (progress, exploration, learning_starts, the loop's end): in env-step counting,
        the rest of each option's k steps is added here."""
        super()._update_info_buffer(infos, dones)
        durations = [int(info.get("option_duration", 1)) for info in infos]
        self.decisions += len(infos)
        if self.timestep_unit == "env_step":
            self.num_timesteps += sum(durations) - len(infos)
        if dones is not None:
            for info, done in zip(infos, dones):
                if done and "episode_env_steps" in info:
                    self.ep_env_steps_buffer.append(int(info["episode_env_steps"]))

    def _on_step(self) -> None:
        """SB3's DQN._on_step; in env-step counting the target network is copied every
        `target_update_interval` env steps."""
        if self.timestep_unit == "decision":
            super()._on_step()
            return
        self._n_calls += 1
        if self.num_timesteps - self._last_target_update >= self.target_update_interval:
            self._last_target_update = self.num_timesteps
            polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def dump_logs(self) -> None:
        """SB3's logs, plus `rollout/ep_env_steps_mean` and `time/decisions`."""
        if self.ep_env_steps_buffer:
            self.logger.record("rollout/ep_env_steps_mean", float(np.mean(self.ep_env_steps_buffer)))
        self.logger.record("time/decisions", self.decisions)
        super().dump_logs()
