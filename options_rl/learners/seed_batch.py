"""SeedBatch: S training seeds of one selector configuration trained as one computation.

The seeds stay independent: each is an ordinary `OptionSelectors` with its own networks,
optimiser state, replay buffers, random generator and schedules, and saves, loads and
checkpoints as before. What is shared is the arithmetic: one batched env holds every seed's
episodes (block s of B envs is seed s's batch, reset from its own start seed), the agents'
Q-networks are stacked over seeds x agents for acting and for the updates, the QMIX mixers over
seeds, and one call of torch's fused Adam kernel steps every seed's slice of them as a tensor
of its own (its own moments and step count; see SeedSlicedAdam for why slices). Each seed's
loss is its own, and the total's gradient with respect to seed s's parameters is seed s's
gradient exactly.

A seed trained here makes the same random draws in the same order as when trained alone, and
its arithmetic is the same per seed (stacked matrix products compute each seed's block as the
unstacked product does; the mixers' one-output layer runs per seed for that reason), so it gives
bit-identical results (tested). The one exception: with gamma < 1 the team return of a segment
that another seed's decision split in two is summed in another order (rounding only).

This module validates the seeds, acts and collects for all of them and runs the training loop;
the shared tensors are a `SeedStack` (algorithms/seed_stack.py) and each update is the
learner's own (`train_independent`, `train_mixing`), run over the stack of S seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.logger import Logger

from options_rl.learners.acting.callbacks import SelectorCallback, as_callback
from options_rl.learners.algorithms.independent import IndependentLearner, train_independent
from options_rl.learners.algorithms.mixing import MixingLearner, train_mixing
from options_rl.learners.algorithms.seed_stack import SeedStack
from options_rl.learners.selectors import OptionSelectors
from options_rl.learners.training_loop import collect_seeds, learn_seeds, seed_q_values
from options_rl.wrappers.batched_options import BatchedOptionRunner

__all__ = ["SeedBatch", "not_batched_reason"]


def not_batched_reason(config: Any) -> str | None:
    """Why the seeds of `config` (a SelectorConfig) cannot train as one SeedBatch, or None."""
    if config.parameter_sharing != "none":
        return f"parameter_sharing={config.parameter_sharing!r} is not batched over seeds"
    if config.lenient:
        return "lenient learners are not batched over seeds"
    if config.learner != "auto":
        return f"learner={config.learner!r}: only the built-in learners are batched over seeds"
    if config.mixer not in ("none", "vdn", "qmix"):
        return f"mixer={config.mixer!r}: only the vdn and qmix mixers are batched over seeds"
    if config.mixer != "none" and config.target != "mc":
        return f"mixers with target={config.target!r} are not batched over seeds (their target mixer)"
    return None


class SeedBatch:
    """S OptionSelectors with one config (different seeds) trained together over `runner`, whose
    env holds S * B envs (B = each model's runner.n_envs) and resets block seeds (see
    options_rl.wrappers.protocol). `learn` is each model's `learn`, for all at once."""

    def __init__(self, models: Sequence[OptionSelectors], runner: BatchedOptionRunner) -> None:
        self.models = list(models)
        if not self.models:
            raise ValueError("SeedBatch needs at least one model")
        first = self.models[0]
        cfg = first.config
        seeds = [m.seed for m in self.models]
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"SeedBatch: seeds {seeds} repeat (each seed is one independent run)")
        for m in self.models[1:]:
            if m.config.to_dict() != cfg.to_dict():
                raise ValueError(f"SeedBatch: seed {m.seed}'s selector config differs from seed {first.seed}'s")
            if (m.n_agents, m.n_options, m.obs_dim, m.runner.n_envs) != (
                first.n_agents,
                first.n_options,
                first.obs_dim,
                first.runner.n_envs,
            ):
                raise ValueError(f"SeedBatch: seed {m.seed}'s agents, options or batch differ from seed {first.seed}'s")
            if m.device != first.device:
                raise ValueError(f"SeedBatch: seed {m.seed} is on {m.device}, seed {first.seed} on {first.device}")
        why = not_batched_reason(cfg)
        if why is not None:
            raise ValueError(f"SeedBatch: {why} (train those seeds one by one)")
        self.n_seeds, self.block = len(self.models), first.runner.n_envs
        if runner.n_envs != self.n_seeds * self.block or runner.n_agents != first.n_agents:
            raise ValueError(
                f"SeedBatch: the runner holds {runner.n_envs} envs x {runner.n_agents} agents, expected "
                f"{self.n_seeds} seeds x {self.block} envs x {first.n_agents} agents"
            )
        if [o.name for o in runner.options] != [o.name for o in first.runner.options]:
            raise ValueError("SeedBatch: the runner's options differ from the models'")
        self.runner, self.config, self.device = runner, cfg, first.device
        learners = [m.learner for m in self.models]
        if not all(isinstance(lr, (IndependentLearner, MixingLearner)) for lr in learners):
            raise ValueError("SeedBatch: only the built-in learners are batched over seeds")
        self.independent = isinstance(first.learner, IndependentLearner)
        # The stacked leaves that acting and the updates use; the seeds' modules get copies
        # after every batch (before the callbacks read them).
        self.stack = SeedStack(learners, self.independent)

    # ------------------------------------------------------------------ acting
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values [S, B, N, K] of each seed's agents at obs [S * B, N, D] (block s: seed s)."""
        return seed_q_values(self.stack.q_net, obs, self.n_seeds, self.device)

    # ------------------------------------------------------------------ collection
    def collect(self, epsilon: float, progress_remaining: float) -> list[np.ndarray]:
        """One batch for every seed, stored in its learner (training_loop.collect_seeds); per
        seed, [B] its episodes' returns.

        Args:
            epsilon: the exploration rate of this batch (the same for every seed).
            progress_remaining: 1 at the start of training, 0 at its end.
        """
        return collect_seeds(self.models, self.runner, self.stack.q_net, epsilon, progress_remaining, self.device)

    # ------------------------------------------------------------------ training
    def train_step(self, progress_remaining: float) -> list[float | None]:
        """One update of every seed whose buffer holds a batch (each on its own sampled batch,
        the learner's own update over the seeds' stack); each seed's loss, None for a seed whose
        buffer is still too small."""
        train = train_independent if self.independent else train_mixing
        return train(self.stack, progress_remaining)

    def learn(
        self,
        total_episodes: int,
        callbacks: Sequence[SelectorCallback | Callable[[OptionSelectors], Any] | None] | None = None,
        loggers: Sequence[Logger | None] | None = None,
        reset_num_episodes: bool = True,
    ) -> SeedBatch:
        """Train every seed on `total_episodes` more episodes, as each model's own `learn` would
        (training_loop.learn_seeds).

        A callback that returns False stops every seed at that batch's end (the seeds stay in
        lockstep).

        Args:
            total_episodes: episodes per seed.
            callbacks: per seed, a SelectorCallback, a function of the model, or None.
            loggers: per seed, an SB3 Logger or None.
            reset_num_episodes: as SB3's reset_num_timesteps (False: go on counting, for a resume).

        Returns:
            This batch.

        Training runs with one torch thread unless the user chose (as OptionSelectors.learn).
        """
        n_seeds = self.n_seeds
        hooks = [as_callback(c) for c in (callbacks or [None] * n_seeds)]
        logs = list(loggers or [None] * n_seeds)
        if len(hooks) != n_seeds or len(logs) != n_seeds:
            raise ValueError(f"SeedBatch.learn: give one callback and one logger per seed ({n_seeds})")
        done = {m.episodes_done for m in self.models}
        if len(done) != 1 and not reset_num_episodes:
            raise ValueError(f"SeedBatch.learn: the seeds are at different episodes {sorted(done)}")
        learn_seeds(
            self.models,
            self.runner,
            self.stack,
            self.train_step,
            total_episodes,
            hooks,
            logs,
            reset_num_episodes,
            self.device,
        )
        return self
