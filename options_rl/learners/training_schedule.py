"""TrainingSchedule: where a model's training stands (an object the model holds): its schedules
(epsilon, committed and team exploration, over exploration_fraction), its counters (episodes,
batches, env steps, the last loss, every episode's training reward), and the bookkeeping steps
of one training batch, which OptionSelectors.learn and SeedBatch.learn both run."""

from __future__ import annotations

import warnings

import numpy as np
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.acting.exploration import ExplorationPlan, committed_plan
from options_rl.learners.config import SelectorConfig
from options_rl.learners.files.formats import TrainingState

HORIZON_NEEDED = (
    "committed and team exploration need the env's horizon: give the env `horizon` or "
    "`max_cycles` (primitive steps per episode)"
)


class TrainingSchedule:
    """The schedules and counters of one model's training.

    Args:
        config: the selector's hyperparameters.
        n_envs: B, the episodes of one batch.
        horizon: the env's primitive steps per episode, or None (committed and team
            exploration need it).
        n_options: K, the options the agents choose among.
    """

    def __init__(self, config: SelectorConfig, n_envs: int, horizon: int | None, n_options: int) -> None:
        cfg = self.config = config
        self.n_envs, self.horizon, self.n_options = int(n_envs), horizon, int(n_options)
        self.epsilon_schedule = LinearSchedule(
            cfg.exploration_initial_eps, cfg.exploration_final_eps, cfg.exploration_fraction
        )

        def over_exploration_fraction(initial: float, final: float | None) -> LinearSchedule:
            # A probability that is constant (final None) or linear to `final`, on epsilon's span.
            return LinearSchedule(initial, initial if final is None else final, cfg.exploration_fraction)

        self.committed_schedule = over_exploration_fraction(cfg.committed_exploration, cfg.committed_exploration_final)
        self.team_schedule = over_exploration_fraction(cfg.team_exploration, cfg.team_exploration_final)
        self.sub_team_schedule = over_exploration_fraction(cfg.sub_team_exploration, cfg.sub_team_exploration_final)
        self.episodes_done = 0
        self.batches_done = 0
        self.env_steps_done = 0  # primitive env steps of the training episodes, over every copy
        self.total_episodes = 0
        self.last_loss = float("nan")
        self.episode_rewards: list[float] = []

    def training_state(self, updates_done: int, rng: np.random.Generator) -> TrainingState:
        """The counters, rewards and RNG state a checkpoint keeps (with the learner's update count)."""
        return TrainingState(
            batches_done=int(self.batches_done),
            updates_done=int(updates_done),
            total_episodes=int(self.total_episodes),
            last_loss=float(self.last_loss),
            episode_rewards=list(self.episode_rewards),
            rng_state=dict(rng.bit_generator.state),
            env_steps=int(self.env_steps_done),
        )

    def restore(self, state: TrainingState, episodes_done: int, rng: np.random.Generator) -> None:
        """Go on from a checkpoint's state (the learner's update count is the caller's).

        Args:
            state: the counters, rewards and RNG state the checkpoint kept.
            episodes_done: the episodes trained when it was written.
            rng: the model's generator, set to the checkpoint's state.
        """
        self.episodes_done, self.batches_done = int(episodes_done), state.batches_done
        self.total_episodes = state.total_episodes
        self.last_loss, self.episode_rewards = state.last_loss, list(state.episode_rewards)
        rng.bit_generator.state = state.rng_state
        self.env_steps_done = state.env_steps

    def exploration_probabilities(self, progress_remaining: float = 1.0) -> tuple[float, float, float]:
        """(committed, team, sub-team) exploration probabilities at this point of training (1: the
        start), constant or linear to their final values over exploration_fraction, as epsilon."""
        schedules = (self.committed_schedule, self.team_schedule, self.sub_team_schedule)
        committed, team, sub_team = (float(schedule(progress_remaining)) for schedule in schedules)
        return committed, team, sub_team

    def exploration_plan(
        self, rng: np.random.Generator, shape: tuple[int, int], progress_remaining: float = 1.0
    ) -> ExplorationPlan | None:
        """This batch's committed / team exploration plan (None: none).

        Args:
            rng: the model's generator (the plan's draws).
            shape: (B, N), the batch's envs and agents.
            progress_remaining: 1 at the start of training, 0 at its end.
        """
        p, p_team, p_sub_team = self.exploration_probabilities(progress_remaining)
        if p <= 0 and p_team <= 0 and p_sub_team <= 0:
            return None
        horizon = self.horizon
        if horizon is None:
            raise ValueError(HORIZON_NEEDED)
        timing = self.config.team_exploration_timing
        return committed_plan(rng, shape, self.n_options, horizon, p, p_team, timing, p_sub_team)

    # The bookkeeping of one training batch, shared with SeedBatch (which runs it for several seeds).
    def set_total_episodes(self, total_episodes: int, reset_num_episodes: bool = True) -> None:
        """Where this `learn` ends.

        Args:
            total_episodes: episodes to train on from now (whole batches; a remainder warns).
            reset_num_episodes: count from 0 again (SB3's reset_num_timesteps); False goes on.
        """
        if isinstance(total_episodes, bool) or not isinstance(total_episodes, (int, np.integer)) or total_episodes < 0:
            raise ValueError(f"total_episodes={total_episodes!r}: must be an integer >= 0")
        batch = self.n_envs
        if total_episodes % batch:
            warnings.warn(
                f"learn({total_episodes}): training runs whole batches of {batch} episodes, so "
                f"{-(-total_episodes // batch) * batch} episodes",
                stacklevel=3,
            )
        if reset_num_episodes:
            self.episodes_done = 0
        self.total_episodes = self.episodes_done + int(total_episodes)

    def schedule_point(self) -> tuple[float, float]:
        """(progress remaining, epsilon) for the next batch."""
        progress_remaining = 1.0 - self.episodes_done / self.total_episodes
        return progress_remaining, float(self.epsilon_schedule(progress_remaining))

    def record_batch(self, rewards: np.ndarray, env_steps: int) -> None:
        """Count a collected batch and keep its episodes' training rewards.

        Args:
            rewards: [B] the batch's episode returns.
            env_steps: the primitive steps of its episodes, over its env copies.
        """
        self.batches_done += 1
        self.episodes_done += self.n_envs
        self.env_steps_done += int(env_steps)
        self.episode_rewards.extend(rewards.tolist())

    def updates_due(self) -> int:
        """Gradient steps after this batch: updates_per_episode per episode once learning_starts
        is reached. A fractional rate accumulates over batches (0.4 with 1-episode batches: a step
        after every 2nd or 3rd batch, 2 in 5), so that U(e) = floor(rate * e) steps follow e
        episodes; a rate whose product with the batch is whole gives that product every batch."""
        if self.episodes_done < self.config.learning_starts:
            return 0
        return updates_between(self.config.updates_per_episode, self.episodes_done - self.n_envs, self.episodes_done)

    def check_trains(self, total_episodes: int) -> None:
        """Refuse a `learn(total_episodes)` that would take no gradient step at all."""
        if total_episodes <= 0:
            return
        batch = self.n_envs
        first = max(self.episodes_done + batch, -(-self.config.learning_starts // batch) * batch)
        end = self.episodes_done + -(-total_episodes // batch) * batch
        if first > end or updates_between(self.config.updates_per_episode, first - batch, end) == 0:
            raise ValueError(
                f"learn({total_episodes}): with updates_per_episode={self.config.updates_per_episode}, "
                f"learning_starts={self.config.learning_starts} and batches of {batch} episodes, no gradient "
                "step would be taken: train longer, or raise updates_per_episode"
            )

    def record_losses(self, losses: list[float]) -> None:
        """Keep the batch's mean loss (the caller checks that the parameters stayed finite)."""
        if losses:
            self.last_loss = float(np.mean(losses))

    def log_batch(self, logger: Logger | None, rewards: np.ndarray, epsilon: float) -> None:
        """One dump per batch (SB3's rollout-level logging).

        Args:
            logger: SB3's Logger, or None (nothing logged).
            rewards: [B] the batch's training returns.
            epsilon: the batch's exploration rate.
        """
        if logger is None:
            return
        logger.record("episode", self.episodes_done)
        logger.record("env_steps", self.env_steps_done)
        logger.record("train/reward_mean", float(rewards.mean()))
        logger.record("train/reward_std", float(rewards.std()))
        logger.record("train/epsilon", epsilon)
        logger.record("train/loss", self.last_loss)
        logger.dump(step=self.episodes_done)


def updates_between(rate: float, before: int, after: int) -> int:
    """Gradient steps due for the episodes (before, after]: floor(rate * after) - floor(rate *
    before), with a tolerance so that a rate such as 0.1 is not one short at whole products."""
    return int(np.floor(rate * after + 1e-9)) - int(np.floor(rate * max(before, 0) + 1e-9))
