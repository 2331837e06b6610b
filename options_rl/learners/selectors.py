"""OptionSelectors: per-agent Q-networks choosing options (thesis Algorithm 2), and its
coordinated variants; the user's one entry, SB3-style (`learn`, `predict`, `save`, `load`).

The parts, each in its own module:
- controller (`MultiAgentController`): the stacked Q-networks and how agents choose;
- exploration: epsilon-greedy and committed / team exploration plans;
- collector (`SemiMDPCollector`): one batch of episodes through a BatchedOptionRunner,
  turned into typed transitions (MC returns to the end, or SMDP option rewards);
- learners: `IndependentLearner` (a buffer, loss and Adam state per agent; hysteretic,
  lenient, PER, SMDP + double-DQN) or `MixingLearner` (VDN / QMIX team value);
- persistence: model zips and checkpoints.
Training runs `n_parallel_episodes` episodes at a time, stores every decision, then takes
`updates_per_episode` gradient steps per finished episode.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import LinearSchedule, get_device

from options_rl.learners.callbacks import SelectorCallback, as_callback
from options_rl.learners.collector import CollectedBatch, SemiMDPCollector, ValueFunction
from options_rl.learners.config import SelectorConfig
from options_rl.learners.controller import MultiAgentController
from options_rl.learners.exploration import ExplorationPlan, committed_plan
from options_rl.learners.independent import IndependentLearner
from options_rl.learners.mixing import MixingLearner
from options_rl.learners.networks import make_q_network
from options_rl.learners.persistence import (
    MODEL_FORMAT,
    MODEL_VERSION,
    load_checkpoint_unit,
    read_model,
    save_checkpoint_unit,
    write_zip,
)
from options_rl.learners.replay_log import ReplayLog, observation_digest, replay_into
from options_rl.wrappers.batched_options import BatchedOptionRunner

__all__ = ["OptionSelectors", "MODEL_FORMAT", "MODEL_VERSION"]


def resolve_device(device: str | torch.device) -> torch.device:
    """SB3's device choice ("auto": CUDA when available, else the CPU); an explicit "cuda" where
    there is none is refused (SB3 would fall back to the CPU without a word)."""
    if isinstance(device, str) and device not in ("cpu", "auto") and not device.startswith("cuda"):
        raise ValueError(f"device={device!r}: expected 'cpu', 'cuda', 'cuda:N' or 'auto'")
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device={device!r}: no CUDA device is available here (use 'cpu' or 'auto')")
    return get_device(device)


class OptionSelectors:
    """Option selectors for N agents over a BatchedOptionRunner (B envs at a time).

    runner: the semi-MDP over the env; its gamma must equal `config.gamma`.
    config: every hyperparameter (SelectorConfig); seed: all randomness (networks,
    exploration, replay sampling) derives from it.
    """

    def __init__(
        self,
        runner: BatchedOptionRunner,
        config: SelectorConfig | None = None,
        *,
        seed: int = 0,
        observation_space: spaces.Space | None = None,
        option_names: list[str] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        """`device` ("cpu", "cuda", "auto" as in SB3): where the networks, the sampled batches and
        the mixer live; acting, the env and the buffers stay in numpy on the CPU."""
        self.config = cfg = config if config is not None else SelectorConfig()
        self.device = resolve_device(device)
        if not np.isclose(runner.gamma, cfg.gamma, rtol=0, atol=1e-12):
            raise ValueError(
                f"SelectorConfig.gamma={cfg.gamma!r} differs from the runner's gamma={runner.gamma!r}: "
                "build the BatchedOptionRunner with the selector's gamma"
            )
        self.runner = runner
        self.n_agents, self.n_options, self.obs_dim = runner.n_agents, runner.n_options, runner.obs_dim
        self.option_names = option_names or [o.name for o in runner.options]
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        generator = torch.Generator().manual_seed(seed)
        self.q_net = make_q_network(
            self.n_agents,
            self.obs_dim,
            self.n_options,
            cfg.hidden_sizes,
            cfg.activation,
            generator,
            cfg.parameter_sharing,
        ).to(self.device)
        self.q_target = copy.deepcopy(self.q_net)
        self.controller = MultiAgentController(self.q_net, self.device)
        mask_fn = runner.action_mask if runner.has_initiation_sets else None
        self.learner: IndependentLearner | MixingLearner
        if cfg.mixer == "none":
            obs_space = observation_space or spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)  # flat [D]
            self.learner = IndependentLearner(
                cfg, self.q_net, self.q_target, obs_space, self.rng, seed, mask_fn, device=self.device
            )
        else:
            state_dim = runner.state_dim if cfg.mixer == "qmix" else 1
            self.learner = MixingLearner(cfg, self.q_net, state_dim, self.rng, generator, device=self.device)
        self.collector = SemiMDPCollector(
            runner,
            cfg.gamma,
            cfg.target,
            team=cfg.mixer != "none",
            team_state=cfg.mixer == "qmix",
            td_lambda=cfg.td_lambda,
        )
        self.epsilon_schedule = LinearSchedule(
            cfg.exploration_initial_eps, cfg.exploration_final_eps, cfg.exploration_fraction
        )
        final = cfg.committed_exploration_final
        self.committed_schedule = LinearSchedule(
            cfg.committed_exploration, cfg.committed_exploration if final is None else final, cfg.exploration_fraction
        )
        final = cfg.team_exploration_final
        self.team_schedule = LinearSchedule(
            cfg.team_exploration, cfg.team_exploration if final is None else final, cfg.exploration_fraction
        )
        # Where the env's episodes can be replayed, checkpoints store the choices, not the observations.
        self.replay_log = self._new_replay_log()
        self.episodes_done = 0
        self.batches_done = 0
        self.total_episodes = 0
        self.last_loss = float("nan")
        self.episode_rewards: list[float] = []

    # ------------------------------------------------------------------ parts, for inspection
    @property
    def mixer(self) -> torch.nn.Module | None:
        return self.learner.mixer if isinstance(self.learner, MixingLearner) else None

    @property
    def joint_buffer(self):
        return self.learner.joint_buffer if isinstance(self.learner, MixingLearner) else None

    @property
    def buffers(self) -> list:
        return self.learner.buffers if isinstance(self.learner, IndependentLearner) else []

    @property
    def leniency(self):
        return self.learner.leniency if isinstance(self.learner, IndependentLearner) else None

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        return self.learner.optimizer

    @property
    def updates_done(self) -> int:
        return self.learner.updates_done

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0):
        """The learner's loss on a batch (see IndependentLearner.loss / MixingLearner.loss)."""
        return self.learner.loss(batch, progress_remaining)

    # ------------------------------------------------------------------ acting
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values [B, N, K] of every agent's network at obs [B, N, D]."""
        return self.controller.q_values(obs)

    def predict(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Greedy option choices [B, N] at obs [B, N, D], among those the mask [B, N, K] allows."""
        return self.controller.greedy(obs, mask)

    def exploration_probabilities(self, progress_remaining: float = 1.0) -> tuple[float, float]:
        """(committed, team) exploration probabilities at this point of training (1: the start),
        constant or linear to their final values over exploration_fraction, as epsilon."""
        return float(self.committed_schedule(progress_remaining)), float(self.team_schedule(progress_remaining))

    def exploration_plan(self, shape: tuple[int, int], progress_remaining: float = 1.0) -> ExplorationPlan | None:
        """This batch's committed / team exploration plan for [B, N] agents (None: none)."""
        p, p_team = self.exploration_probabilities(progress_remaining)
        if p <= 0 and p_team <= 0:
            return None
        horizon = self.runner.horizon
        if horizon is None:
            raise ValueError(
                "committed and team exploration need the env's horizon: give the env `horizon` or "
                "`max_cycles` (primitive steps per episode)"
            )
        return committed_plan(self.rng, shape, self.n_options, horizon, p, p_team)

    # ------------------------------------------------------------------ training
    def _batch_seed(self, batch: int) -> int:
        return int(np.random.SeedSequence([self.seed, batch]).generate_state(1)[0])

    def collect(self, epsilon: float, progress_remaining: float = 1.0) -> np.ndarray:
        """Run one batch of episodes with exploring choices and store the transitions;
        returns each episode's undiscounted team return [B]."""
        shape = (self.runner.n_envs, self.n_agents)
        plan = self.exploration_plan(shape, progress_remaining) if epsilon > 0 else None
        batch = self.collector.collect(
            self.controller, epsilon, self.rng, self._batch_seed(self.batches_done), plan, self.bootstrap_value_fn()
        )
        self.store(batch)
        return batch.episode_returns

    def store(self, batch: CollectedBatch) -> None:
        """Put the next batch (number `batches_done`) into the learner's buffers, and log it for
        compact checkpoints."""
        self.learner.store(batch.agents, batch.team)
        if self.replay_log is not None:
            rows = self.learner.rows_stored(batch.agents, batch.team)
            self.replay_log.append(self.batches_done, batch.choices, rows, observation_digest(batch))

    def _new_replay_log(self) -> ReplayLog | None:
        if not self.runner.replayable:
            return None
        return ReplayLog([b.buffer_size for b in self.learner.ring_buffers()])

    def bootstrap_value_fn(self) -> ValueFunction | None:
        """What lambda-returns bootstrap from at collection (the learner's target values); None
        for targets that need none."""
        if self.config.target == "lambda" and isinstance(self.learner, IndependentLearner):
            return self.learner.bootstrap_values
        return None

    def train_step(self, progress_remaining: float) -> float | None:
        return self.learner.train_step(progress_remaining)

    def learn(
        self,
        total_episodes: int,
        callback: SelectorCallback | Callable[[OptionSelectors], Any] | None = None,
        logger: Logger | None = None,
    ) -> OptionSelectors:
        """Train until `total_episodes` episodes are done (whole batches of runner.n_envs).
        The callback's `on_batch_end` (or a plain `callback(model)`) runs after each batch;
        False stops training at that consistent point. `logger` (SB3's) gets one dump per batch:
        episodes done, the batch's mean and std training reward, epsilon and the last loss."""
        self.set_total_episodes(total_episodes)
        hooks = as_callback(callback)
        if hooks is not None:
            hooks.init_callback(self)
            hooks.on_training_start()
        try:
            while self.episodes_done < self.total_episodes:
                progress_remaining, epsilon = self.schedule_point()
                rewards = self.collect(epsilon, progress_remaining)
                self.record_batch(rewards)
                losses = [
                    loss for _ in range(self.updates_due()) if (loss := self.train_step(progress_remaining)) is not None
                ]
                self.record_losses(losses)
                self.log_batch(logger, rewards, epsilon)
                if hooks is not None and hooks.on_batch_end() is False:
                    break
        finally:
            if hooks is not None:
                hooks.on_training_end()
        return self

    # The steps of one training batch, shared with SeedBatch (which runs them for several seeds).
    def set_total_episodes(self, total_episodes: int) -> None:
        if isinstance(total_episodes, bool) or not isinstance(total_episodes, (int, np.integer)) or total_episodes < 1:
            raise ValueError(f"total_episodes={total_episodes!r}: must be an integer >= 1")
        self.total_episodes = int(total_episodes)

    def schedule_point(self) -> tuple[float, float]:
        """(progress remaining, epsilon) for the next batch."""
        progress_remaining = 1.0 - self.episodes_done / self.total_episodes
        return progress_remaining, float(self.epsilon_schedule(progress_remaining))

    def record_batch(self, rewards: np.ndarray) -> None:
        """Count a collected batch and keep its episodes' training rewards [B]."""
        self.batches_done += 1
        self.episodes_done += self.runner.n_envs
        self.episode_rewards.extend(rewards.tolist())

    def updates_due(self) -> int:
        """Gradient steps after this batch: updates_per_episode per episode once learning_starts is reached."""
        if self.episodes_done < self.config.learning_starts:
            return 0
        return int(round(self.config.updates_per_episode * self.runner.n_envs))

    def record_losses(self, losses: list[float]) -> None:
        """Keep the batch's mean loss and check that the parameters stayed finite."""
        if losses:
            self.last_loss = float(np.mean(losses))
            self.learner.check_parameters()

    def log_batch(self, logger: Logger | None, rewards: np.ndarray, epsilon: float) -> None:
        """One dump per batch (SB3's rollout-level logging)."""
        if logger is None:
            return
        logger.record("episode", self.episodes_done)
        logger.record("train/reward_mean", float(rewards.mean()))
        logger.record("train/reward_std", float(rewards.std()))
        logger.record("train/epsilon", epsilon)
        logger.record("train/loss", self.last_loss)
        logger.dump(step=self.episodes_done)

    @torch.no_grad()
    def evaluate(self, runner: BatchedOptionRunner, seed: int = 10_000) -> np.ndarray:
        """Greedy episodes on `runner` (one batch of runner.n_envs); returns their team returns [B]."""
        point = runner.reset(seed=seed)
        while not point.done.all():
            point = runner.step(self.predict(point.obs, runner.initiation_mask(point.obs)))
        return point.episode_return

    # ------------------------------------------------------------------ files
    def _model_data(self) -> dict[str, Any]:
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "config": self.config.to_dict(),
            "n_agents": self.n_agents,
            "n_options": self.n_options,
            "obs_dim": self.obs_dim,
            "option_names": self.option_names,
            "seed": self.seed,
            "episodes_done": self.episodes_done,
        }

    def save(self, path: str | Path) -> Path:
        """The model zip (SB3 save_util layout): JSON data + one SB3-QNetwork state dict per agent
        (and, for a shared network, its own state dict, which loading uses)."""
        params = {f"agent_{a}": self.q_net.agent_state_dict(a) for a in range(self.n_agents)}
        if self.config.parameter_sharing != "none":
            params["shared_q_net"] = self.q_net.state_dict()
        params.update({name: module.state_dict() for name, module in self.learner.modules().items()})
        return write_zip(path, self._model_data(), params)

    @staticmethod
    def read_model(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
        """(data, params) of a saved model or checkpoint zip, loading tensors with weights_only."""
        return read_model(path)

    @classmethod
    def load(cls, path: str | Path, runner: BatchedOptionRunner, **kwargs: Any) -> OptionSelectors:
        """A model saved by `save`, for acting (and further training) over `runner`."""
        data, params = read_model(path)
        if data["n_agents"] != runner.n_agents or data["n_options"] != runner.n_options:
            raise ValueError(
                f"{path}: made for {data['n_agents']!r} agents x {data['n_options']!r} options, the "
                f"runner has {runner.n_agents} agents x {runner.n_options} options"
            )
        names = [o.name for o in runner.options]
        if data["option_names"] != names:
            raise ValueError(f"{path}: trained with options {data['option_names']}, the runner has {names}")
        model = cls(runner, SelectorConfig.from_dict(data["config"]), seed=data["seed"], **kwargs)
        if model.config.parameter_sharing != "none":
            if "shared_q_net" not in params:
                raise ValueError(f"{path}: the shared Q-network's parameters are missing")
            model.q_net.load_state_dict(params["shared_q_net"])
        for a in range(model.n_agents):
            if f"agent_{a}" not in params:
                raise ValueError(f"{path}: parameters of agent {a} are missing")
            if model.config.parameter_sharing == "none":
                model.q_net.load_agent_state_dict(a, params[f"agent_{a}"])
        model.q_target.load_state_dict(model.q_net.state_dict())
        for name, module in model.learner.modules().items():
            if name not in params:
                raise ValueError(f"{path}: parameters of the {name} are missing")
            module.load_state_dict(params[name])
        model.episodes_done = data["episodes_done"]
        return model

    def save_checkpoint(self, folder: str | Path, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        """Everything needed to resume (networks, optimiser, buffers, counters, RNG state), as one
        consistent unit, with the caller's JSON `metadata`; returns the checkpoint pointer (file
        names, sha256 and sizes in bytes). Where the replay log covers the buffers, it stands in
        for their observations (replay_log.py)."""
        log = self.replay_log
        compact = log is not None and log.covers(self.learner.ring_buffers())
        arrays = self.learner.buffer_arrays(rebuilt=compact)
        if log is not None and compact:
            arrays.update(log.arrays())
        data = {
            **self._model_data(),
            "metadata": metadata or {},
            "batches_done": self.batches_done,
            "updates_done": self.updates_done,
            "total_episodes": self.total_episodes,
            "last_loss": self.last_loss,
            "rng_state": self.rng.bit_generator.state,
            "episode_rewards": self.episode_rewards,
            "replay_log": compact,
        }
        params = {
            "q_net": self.q_net.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
        }
        params.update({name: module.state_dict() for name, module in self.learner.modules().items()})
        return save_checkpoint_unit(folder, self.episodes_done, data, params, arrays)

    def load_checkpoint(self, folder: str | Path) -> dict[str, Any]:
        """Restore the folder's newest complete checkpoint; refuses one of another config or seed.
        Returns the metadata saved with it."""
        data, params, arrays = load_checkpoint_unit(folder)
        if data["config"] != self.config.to_dict():
            changed = sorted(k for k in self.config.to_dict() if data["config"].get(k) != self.config.to_dict()[k])
            raise ValueError(f"{folder}: the checkpoint was made with another selector config (differs in {changed})")
        if data["seed"] != self.seed:
            raise ValueError(f"{folder}: the checkpoint is of seed {data['seed']}, this run has seed {self.seed}")
        self.q_net.load_state_dict(params["q_net"])
        self.q_target.load_state_dict(params["q_target"])
        self.optimizer.load_state_dict(params["optimizer"])
        for name, module in self.learner.modules().items():
            module.load_state_dict(params[name])
        self._restore_buffers(arrays, compact=bool(data.get("replay_log", False)))
        self.episodes_done, self.batches_done = data["episodes_done"], data["batches_done"]
        self.learner.updates_done, self.total_episodes = data["updates_done"], data["total_episodes"]
        self.last_loss, self.episode_rewards = data["last_loss"], list(data["episode_rewards"])
        self.rng.bit_generator.state = data["rng_state"]
        return dict(data.get("metadata", {}))

    def _restore_buffers(self, arrays: dict[str, np.ndarray], compact: bool) -> None:
        """The checkpoint's buffers; a compact one's observations replayed from its log (the
        stored fields are put back over the replayed ones)."""
        self.learner.restore_buffers(arrays, rebuilt=compact)
        self.replay_log = self._new_replay_log()  # a log that starts here covers the buffers once they refill
        if not compact:
            return
        if self.replay_log is None:
            raise ValueError(
                "this checkpoint rebuilds its replay by replaying episodes, and this runner's env is not replayable"
            )
        capacities = [b.buffer_size for b in self.learner.ring_buffers()]
        self.replay_log = ReplayLog.from_arrays(capacities, arrays)
        replay_into(self.learner, self.collector, self.replay_log, self._batch_seed)
        self.learner.restore_buffers(arrays, rebuilt=True)
