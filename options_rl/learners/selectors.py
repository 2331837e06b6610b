"""OptionSelectors: one DQN-style Q-network per agent choosing options (thesis Algorithm 2).

Training runs `n_parallel_episodes` episodes at a time through a BatchedOptionRunner, stores
every agent's decisions in its own replay buffer, then takes `updates_per_episode` gradient
steps per finished episode. Targets:
- "mc" (the thesis): the return from the decision to the episode's end (gamma = 1: the final
  global reward), stored with done = 1 so the SB3 target r + (1 - done) gamma^k max Q' is just r;
- "smdp": R + gamma^k max_o Q_target(s', o) over the option's duration k, double-DQN optional.
Agents' networks are stacked (StackedQNetwork), but parameters, buffers, losses and Adam
states are per agent, so they learn independently.

With `mixer="vdn"` or `"qmix"` (centralised training, decentralised execution) the agents'
Q-values of the options they run are mixed into a team value regressed on the team's
Monte Carlo return; QMIX's mixer reads the env's global state (`env.state()` [B, S]).
Acting stays per agent, on its own Q-network.
"""

from __future__ import annotations

import copy
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.save_util import load_from_zip_file, save_to_zip_file
from stable_baselines3.common.utils import LinearSchedule

from options_rl.common_io import load_npz_with_meta, save_npz_with_meta
from options_rl.learners.buffers import (JointReplayBuffer, LeniencyTable, OptionReplayBuffer,
                                        PrioritizedOptionReplayBuffer)
from options_rl.learners.config import SelectorConfig
from options_rl.learners.mixers import QMixer, VDNMixer
from options_rl.learners.networks import StackedQNetwork
from options_rl.wrappers.batched_options import BatchedOptionRunner

MODEL_FORMAT = "options-rl/option-selectors"
MODEL_VERSION = 1


class OptionSelectors:
    """Independent per-agent option selectors over a BatchedOptionRunner."""

    def __init__(self, runner: BatchedOptionRunner, config: SelectorConfig | None = None, *, seed: int = 0,
                 observation_space=None, option_names: list[str] | None = None) -> None:
        self.config = config if config is not None else SelectorConfig()
        cfg = self.config
        self.runner = runner
        self.n_agents = runner.env.n_agents
        self.n_options = runner.n_options
        self.obs_dim = int(runner.env.obs_dim) if hasattr(runner.env, "obs_dim") else int(observation_space.shape[0])
        self.option_names = option_names or [o.name for o in runner.options]
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        generator = torch.Generator().manual_seed(seed)
        self.q_net = StackedQNetwork(self.n_agents, self.obs_dim, self.n_options, cfg.hidden_sizes,
                                     cfg.activation, generator=generator)
        self.q_target = copy.deepcopy(self.q_net)
        self.mixer: torch.nn.Module | None = None
        self.joint_buffer: JointReplayBuffer | None = None
        if cfg.mixer != "none":
            state_dim = int(np.asarray(runner.env.state()).shape[-1]) if cfg.mixer == "qmix" else 1
            self.mixer = VDNMixer() if cfg.mixer == "vdn" else QMixer(self.n_agents, state_dim, cfg.mixer_embed,
                                                                      generator=generator)
            self.joint_buffer = JointReplayBuffer(cfg.buffer_size, self.n_agents, self.obs_dim, state_dim)
        params = list(self.q_net.parameters()) + (list(self.mixer.parameters()) if self.mixer is not None else [])
        self.optimizer = torch.optim.Adam(params, lr=cfg.learning_rate, fused=True)
        self.hysteresis_schedule = LinearSchedule(cfg.hysteretic_weight, cfg.hysteretic_weight
                                                  if cfg.hysteretic_weight_final is None else cfg.hysteretic_weight_final, 1.0)
        self.leniency = (LeniencyTable(self.n_agents, self.n_options, self.obs_dim, cfg.leniency_k, cfg.leniency_decay,
                                       seed=seed) if cfg.lenient else None)
        self.epsilon_schedule = LinearSchedule(cfg.exploration_initial_eps, cfg.exploration_final_eps,
                                               cfg.exploration_fraction)
        self.lr_schedule = LinearSchedule(cfg.learning_rate, cfg.learning_rate_final if cfg.learning_rate_final
                                          is not None else cfg.learning_rate, 1.0)
        self.beta_schedule = LinearSchedule(cfg.per_beta_initial, 1.0, 1.0)
        obs_space = observation_space or spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        act_space = spaces.Discrete(self.n_options)
        buffer_cls = PrioritizedOptionReplayBuffer if cfg.replay == "prioritized" else OptionReplayBuffer
        extra = {"alpha": cfg.per_alpha, "eps": cfg.per_eps} if cfg.replay == "prioritized" else {}
        # Independent learners keep one buffer per agent; mixers learn from joint team samples instead.
        self.buffers = [] if cfg.mixer != "none" else [
            buffer_cls(cfg.buffer_size, obs_space, act_space, gamma=cfg.gamma, **extra) for _ in range(self.n_agents)]
        self.episodes_done = 0
        self.batches_done = 0
        self.updates_done = 0
        self.total_episodes = 0
        self.last_loss = float("nan")
        self.episode_rewards: list[float] = []

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values [B, N, K] of every agent's network at obs [B, N, D]."""
        x = torch.as_tensor(np.ascontiguousarray(np.swapaxes(obs, 0, 1)), dtype=torch.float32)
        return self.q_net(x).numpy().swapaxes(0, 1)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Greedy option choices [B, N]."""
        return self.q_values(obs).argmax(axis=-1)

    def _explore(self, q: np.ndarray, epsilon: float, plan: dict[str, np.ndarray] | None, t: int) -> np.ndarray:
        choices = q.argmax(axis=-1)
        random = self.rng.random(choices.shape) < epsilon
        choices = np.where(random, self.rng.integers(0, self.n_options, choices.shape), choices)
        if plan is not None:
            inside = plan["explorer"] & (t >= plan["start"]) & (t < plan["end"])
            choices = np.where(inside, plan["option"], choices)
        return choices

    def _committed_plan(self, shape: tuple[int, int]) -> dict[str, np.ndarray] | None:
        """Committed exploration: with probability p a rover explores this episode by holding one
        random option at every decision inside a random window of primitive steps."""
        p, p_team = self.config.committed_exploration, self.config.team_exploration
        if p <= 0 and p_team <= 0:
            return None
        horizon = int(getattr(self.runner.env, "max_cycles", 60))
        start = self.rng.integers(0, horizon, shape)
        plan = {"explorer": self.rng.random(shape) < p, "option": self.rng.integers(0, self.n_options, shape),
                "start": start, "end": start + 1 + self.rng.integers(0, horizon, shape)}
        if p_team > 0:
            # Team-coordinated exploration: in an env, with probability p_team, a random group of
            # 2..N rovers holds one random option together over one random window.
            n_envs, n_agents = shape
            teams = self.rng.random(n_envs) < p_team
            size = self.rng.integers(2, n_agents + 1, n_envs)
            member = self.rng.random(shape).argsort(axis=1) < size[:, None]
            group = teams[:, None] & member
            t0 = self.rng.integers(0, horizon, n_envs)
            shared = {"option": self.rng.integers(0, self.n_options, n_envs), "start": t0,
                      "end": t0 + 1 + self.rng.integers(0, horizon, n_envs)}
            plan["explorer"] |= group
            for key, value in shared.items():
                plan[key] = np.where(group, value[:, None], plan[key])
        return plan

    # ------------------------------------------------------------------ collecting
    def _batch_seed(self, batch: int) -> int:
        return int(np.random.SeedSequence([self.seed, batch]).generate_state(1)[0])

    def collect(self, epsilon: float) -> np.ndarray:
        """Run one batch of episodes with epsilon-greedy choices; store the transitions.
        Returns each episode's undiscounted return [B]."""
        cfg = self.config
        runner = self.runner
        point = runner.reset(seed=self._batch_seed(self.batches_done))
        shape = point.needs_decision.shape
        plan = self._committed_plan(shape) if epsilon > 0 else None
        pending_obs = np.zeros(point.obs.shape, dtype=np.float32)
        pending_act = np.zeros(shape, dtype=np.int64)
        t = 0
        records = []
        joint = []
        while True:
            nd = point.needs_decision
            choices = self._explore(self.q_values(point.obs), epsilon, plan, t)
            pending_obs[nd] = point.obs[nd]
            pending_act[nd] = choices[nd]
            if self.joint_buffer is not None:
                envs = np.flatnonzero(nd.any(axis=1))
                state = np.asarray(runner.env.state())[envs] if cfg.mixer == "qmix" else np.zeros((len(envs), 1))
                joint.append((envs, pending_obs[envs].copy(), pending_act[envs].copy(), state,
                              point.episode_return[envs].copy()))
            point = runner.step(choices)
            t += point.steps
            b, i = np.nonzero(point.needs_decision)
            records.append((b, i, pending_obs[b, i], pending_act[b, i], point.option_return[b, i],
                            point.option_duration[b, i], point.obs[b, i], point.done[b]))
            if point.done.all():
                break
        if cfg.target == "mc":
            future = np.zeros(shape)
            mc_records = []
            for b, i, obs, act, ret, dur, nxt, done in reversed(records):
                g = ret + (cfg.gamma ** dur) * future[b, i] * ~done
                future[b, i] = g
                mc_records.append((b, i, obs, act, g, dur, obs, np.ones_like(done)))
            records = mc_records
        if self.joint_buffer is not None:
            for envs, obs, act, state, so_far in joint:
                self.joint_buffer.extend(obs, act, state, point.episode_return[envs] - so_far)
            return point.episode_return
        agent = np.concatenate([r[1] for r in records])
        fields = [np.concatenate([r[k] for r in records]) for k in range(2, 8)]
        if self.leniency is not None:
            self.leniency.visit(agent, fields[0], fields[1])
        for a, buffer in enumerate(self.buffers):
            sel = agent == a
            obs, act, ret, dur, nxt, done = (f[sel] for f in fields)
            buffer.extend(obs, act, ret, nxt, done.astype(np.float32), dur)
        return point.episode_return

    # ------------------------------------------------------------------ learning
    def _sample(self, progress_remaining: float) -> dict[str, torch.Tensor] | None:
        cfg = self.config
        if min(b.size() for b in self.buffers) < cfg.batch_size:
            return None
        parts, indices, weights = [], [], []
        beta = self.beta_schedule(progress_remaining)
        for buffer in self.buffers:
            if isinstance(buffer, PrioritizedOptionReplayBuffer):
                inds, w = buffer.sample_indices(cfg.batch_size, beta, self.rng)
            else:
                inds, w = self.rng.integers(0, buffer.size(), cfg.batch_size), np.ones(cfg.batch_size, np.float32)
            parts.append(buffer.arrays(inds, bootstrap=cfg.target == "smdp"))
            indices.append(inds)
            weights.append(w)
        batch = {k: torch.as_tensor(np.stack([p[k] for p in parts])) for k in parts[0]}
        batch["weights"] = torch.as_tensor(np.stack(weights))
        batch["indices"] = np.stack(indices)
        return batch

    def td_targets(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """[N, batch] targets r + (1 - done) * gamma^k * Q_target(s', argmax)."""
        with torch.no_grad():
            if self.config.target == "mc":
                return batch["rewards"]
            next_q = self.q_target(batch["next_observations"])
            if self.config.double_q:
                best = self.q_net(batch["next_observations"]).argmax(dim=-1, keepdim=True)
                next_value = next_q.gather(-1, best).squeeze(-1)
            else:
                next_value = next_q.max(dim=-1).values
            return batch["rewards"] + (1 - batch["dones"]) * batch["discounts"] * next_value

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Sum over agents of each agent's weighted mean loss; also the TD errors [N, batch]."""
        q = self.q_net(batch["observations"]).gather(-1, batch["actions"][..., None]).squeeze(-1)
        td = self.td_targets(batch) - q
        weight = batch["weights"] * hysteretic_weights(td.detach(), self.hysteresis_schedule(progress_remaining))
        if self.leniency is not None:
            agents = np.repeat(np.arange(self.n_agents)[:, None], td.shape[1], axis=1)
            lenient = self.leniency.leniency(agents, batch["observations"].numpy(), batch["actions"].numpy())
            forgiven = (td.detach().numpy() < 0) & (self.rng.random(td.shape) < lenient)
            weight = weight * torch.as_tensor(~forgiven, dtype=weight.dtype)
        return (weight * self._elementwise(td)).mean(dim=1).sum(), td.detach()

    def _elementwise(self, td: torch.Tensor) -> torch.Tensor:
        if self.config.loss == "huber":
            return torch.where(td.abs() <= 1.0, 0.5 * td ** 2, td.abs() - 0.5)
        return td ** 2

    def mixed_loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> torch.Tensor:
        """Team loss: (G - Q_tot)^2 with Q_tot = mixer(Q_i(o_i, a_i), s), hysteretic on the team error."""
        obs = batch["observations"].transpose(0, 1)  # [N, M, D]
        q = self.q_net(obs).gather(-1, batch["actions"].T[..., None]).squeeze(-1).T  # [M, N]
        td = batch["returns"] - self.mixer(q, batch["states"])
        weight = hysteretic_weights(td.detach(), self.hysteresis_schedule(progress_remaining))
        return (weight * self._elementwise(td)).mean()

    def train_step(self, progress_remaining: float) -> float | None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr_schedule(progress_remaining)
        if self.joint_buffer is not None:
            if self.joint_buffer.size() < self.config.batch_size:
                return None
            inds = self.rng.integers(0, self.joint_buffer.size(), self.config.batch_size)
            batch = {k: torch.as_tensor(v) for k, v in self.joint_buffer.arrays(inds).items()}
            loss = self.mixed_loss(batch, progress_remaining)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            self.updates_done += 1
            return loss.item()
        batch = self._sample(progress_remaining)
        if batch is None:
            return None
        loss, td = self.loss(batch, progress_remaining)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.updates_done += 1
        if self.config.replay == "prioritized":
            for a, buffer in enumerate(self.buffers):
                buffer.update_priorities(batch["indices"][a], td[a].numpy())
        if self.config.target == "smdp" and self.updates_done % self.config.target_update_interval == 0:
            self.q_target.load_state_dict(self.q_net.state_dict())
        return loss.item() / self.n_agents

    def learn(self, total_episodes: int, callback: Callable[["OptionSelectors"], bool] | None = None,
              logger: Logger | None = None) -> "OptionSelectors":
        """Train until `total_episodes` episodes are done (whole batches). `callback(self)` runs after
        each batch; returning False stops training (e.g. on Ctrl-C) at a consistent point."""
        if total_episodes < 1:
            raise ValueError(f"total_episodes={total_episodes!r}: must be >= 1")
        self.total_episodes = int(total_episodes)
        cfg = self.config
        per_batch = self.runner.env.n_envs
        while self.episodes_done < total_episodes:
            progress_remaining = 1.0 - self.episodes_done / total_episodes
            epsilon = self.epsilon_schedule(progress_remaining)
            rewards = self.collect(epsilon)
            self.batches_done += 1
            first_episode = self.episodes_done
            self.episodes_done += per_batch
            self.episode_rewards.extend(rewards.tolist())
            if self.episodes_done >= cfg.learning_starts:
                n_updates = int(round(cfg.updates_per_episode * per_batch))
                losses = [loss for _ in range(n_updates) if (loss := self.train_step(progress_remaining)) is not None]
                if losses:
                    self.last_loss = float(np.mean(losses))
            if logger is not None:
                for k, reward in enumerate(rewards):
                    logger.record("episode", first_episode + k + 1)
                    logger.record("train/reward", float(reward))
                    logger.record("train/epsilon", epsilon)
                    logger.record("train/loss", self.last_loss)
                    logger.dump(step=first_episode + k + 1)
            if callback is not None and callback(self) is False:
                break
        return self

    @torch.no_grad()
    def evaluate(self, runner: BatchedOptionRunner, seed: int = 10_000) -> np.ndarray:
        """Greedy episodes on `runner` (one batch of runner.env.n_envs); returns their returns."""
        point = runner.reset(seed=seed)
        while not point.done.all():
            point = runner.step(self.predict(point.obs))
        return point.episode_return

    # ------------------------------------------------------------------ files
    def _model_data(self) -> dict[str, Any]:
        return {"format": MODEL_FORMAT, "version": MODEL_VERSION, "config": self.config.to_dict(),
                "n_agents": self.n_agents, "n_options": self.n_options, "obs_dim": self.obs_dim,
                "option_names": self.option_names, "seed": self.seed, "episodes_done": self.episodes_done}

    def save(self, path: str | Path) -> Path:
        """The model zip (SB3 save_util layout): JSON data + one SB3-QNetwork state dict per agent."""
        params = {f"agent_{a}": self.q_net.agent_state_dict(a) for a in range(self.n_agents)}
        if self.mixer is not None:
            params["mixer"] = self.mixer.state_dict()
        return _atomic_zip(path, self._model_data(), params)

    @staticmethod
    def read_model(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
        """(data, params) of a saved model or checkpoint, loading tensors with weights_only."""
        data = _read_json_data(path)
        if data.get("format") != MODEL_FORMAT:
            raise ValueError(f"{path}: format {data.get('format')!r} is not {MODEL_FORMAT!r}")
        if data.get("version") != MODEL_VERSION:
            raise ValueError(f"{path}: version {data.get('version')!r} is not supported")
        _, params, _ = load_from_zip_file(path, load_data=False, device="cpu")
        return data, params

    @classmethod
    def load(cls, path: str | Path, runner: BatchedOptionRunner, **kwargs: Any) -> "OptionSelectors":
        data, params = cls.read_model(path)
        if data["n_agents"] != runner.env.n_agents or data["n_options"] != runner.n_options:
            raise ValueError(f"{path}: made for {data['n_agents']} agents x {data['n_options']} options, the runner "
                             f"has {runner.env.n_agents} x {runner.n_options}")
        names = [o.name for o in runner.options]
        if data["option_names"] != names:
            raise ValueError(f"{path}: trained with options {data['option_names']}, the runner has {names}")
        model = cls(runner, SelectorConfig.from_dict(data["config"]), seed=data["seed"], **kwargs)
        for a in range(model.n_agents):
            if f"agent_{a}" not in params:
                raise ValueError(f"{path}: parameters of agent {a} are missing")
            model.q_net.load_agent_state_dict(a, params[f"agent_{a}"])
        model.q_target.load_state_dict(model.q_net.state_dict())
        if model.mixer is not None:
            model.mixer.load_state_dict(params["mixer"])
        model.episodes_done = data["episodes_done"]
        return model

    def save_checkpoint(self, folder: str | Path) -> None:
        """Everything needed to resume: networks, optimizer, buffers, counters, RNG state."""
        folder = Path(folder)
        data = {**self._model_data(), "batches_done": self.batches_done, "updates_done": self.updates_done,
                "total_episodes": self.total_episodes, "last_loss": self.last_loss,
                "rng_state": self.rng.bit_generator.state, "episode_rewards": self.episode_rewards}
        arrays = {f"agent{a}/{k}": v for a, b in enumerate(self.buffers) for k, v in b.state().items()}
        if self.joint_buffer is not None:
            arrays.update({f"joint/{k}": v for k, v in self.joint_buffer.state().items()})
        if self.leniency is not None:
            arrays["leniency/temperature"] = self.leniency.temperature
        save_npz_with_meta(folder / "checkpoint_buffers.npz", {"episodes_done": self.episodes_done}, arrays)
        params = {"q_net": self.q_net.state_dict(), "q_target": self.q_target.state_dict(),
                  "optimizer": self.optimizer.state_dict()}
        if self.mixer is not None:
            params["mixer"] = self.mixer.state_dict()
        _atomic_zip(folder / "checkpoint.zip", data, params)

    def load_checkpoint(self, folder: str | Path) -> None:
        folder = Path(folder)
        data, params = self.read_model(folder / "checkpoint.zip")
        meta, arrays = load_npz_with_meta(folder / "checkpoint_buffers.npz", "selector checkpoint buffers")
        if meta["episodes_done"] != data["episodes_done"]:
            raise ValueError(f"{folder}: buffers ({meta['episodes_done']} episodes) and networks "
                             f"({data['episodes_done']}) come from different checkpoints")
        if data["config"] != self.config.to_dict():
            raise ValueError(f"{folder}: the checkpoint was made with another selector config")
        self.q_net.load_state_dict(params["q_net"])
        self.q_target.load_state_dict(params["q_target"])
        self.optimizer.load_state_dict(params["optimizer"])
        if self.mixer is not None:
            self.mixer.load_state_dict(params["mixer"])
            self.joint_buffer.restore({k[6:]: v for k, v in arrays.items() if k.startswith("joint/")})
        else:
            for a, buffer in enumerate(self.buffers):
                prefix = f"agent{a}/"
                buffer.restore({k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)})
        if self.leniency is not None:
            self.leniency.temperature[...] = arrays["leniency/temperature"]
        self.episodes_done, self.batches_done = data["episodes_done"], data["batches_done"]
        self.updates_done, self.total_episodes = data["updates_done"], data["total_episodes"]
        self.last_loss, self.episode_rewards = data["last_loss"], list(data["episode_rewards"])
        self.rng.bit_generator.state = data["rng_state"]


def hysteretic_weights(td: torch.Tensor, weight_when_over: float) -> torch.Tensor:
    """1 where the target is at or above Q (td >= 0), `weight_when_over` where Q over-estimates it."""
    if weight_when_over == 1.0:
        return torch.ones_like(td)
    return torch.where(td < 0, torch.full_like(td, weight_when_over), torch.ones_like(td))


def _atomic_zip(path: str | Path, data: dict[str, Any], params: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".zip")
    os.close(fd)
    try:
        save_to_zip_file(tmp, data=data, params=params)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _read_json_data(path: str | Path) -> dict[str, Any]:
    """The zip's JSON `data` entry, refusing SB3's cloudpickled (':serialized:') items."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, OSError) as err:
        raise ValueError(f"{path} is not a readable selector model ({type(err).__name__}: {err})") from err
    pickled = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    if pickled:
        raise ValueError(f"{path}: entries {pickled} hold pickled code; refusing to load them")
    return data
