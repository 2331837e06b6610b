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
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.logger import Logger

from options_rl.learners.acting.callbacks import SelectorCallback, as_callback
from options_rl.learners.acting.exploration import epsilon_greedy
from options_rl.learners.algorithms.independent import IndependentLearner, gather_rows, weighted_td
from options_rl.learners.algorithms.learner_base import check_finite_loss
from options_rl.learners.algorithms.losses import mean_weighted_loss, target_copy_due
from options_rl.learners.algorithms.mixing import MixingLearner, team_losses, team_td
from options_rl.learners.data.collector import BatchRecord
from options_rl.learners.data.joint_buffer import JointReplayBuffer
from options_rl.learners.data.ring import stacked_rows
from options_rl.learners.networks.mixers import QMixer, VDNMixer
from options_rl.learners.networks.q_networks import StackedQNetwork
from options_rl.learners.seed_batching.seed_stacking import (
    ParameterStack,
    SeedSlicedAdam,
    StackedQMixer,
    stack_q_networks,
)
from options_rl.learners.selectors import OptionSelectors
from options_rl.wrappers.batched_options import BatchedOptionRunner

__all__ = ["SeedBatch"]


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
        if cfg.parameter_sharing != "none":
            raise ValueError(
                f"SeedBatch: parameter_sharing={cfg.parameter_sharing!r} is not batched over seeds "
                "(train those seeds one by one)"
            )
        if cfg.lenient:
            raise ValueError("SeedBatch: lenient learners are not batched over seeds (train them one by one)")
        self.n_seeds, self.block = len(self.models), first.runner.n_envs
        if runner.n_envs != self.n_seeds * self.block or runner.n_agents != first.n_agents:
            raise ValueError(
                f"SeedBatch: the runner holds {runner.n_envs} envs x {runner.n_agents} agents, expected "
                f"{self.n_seeds} seeds x {self.block} envs x {first.n_agents} agents"
            )
        if [o.name for o in runner.options] != [o.name for o in first.runner.options]:
            raise ValueError("SeedBatch: the runner's options differ from the models'")
        self.runner, self.config, self.device = runner, cfg, first.device
        self.independent = isinstance(first.learner, IndependentLearner)
        # The stacked leaves that acting and the updates use; the seeds' modules get copies
        # after every batch (before the callbacks read them).
        self.q_net = stack_q_networks([m.q_net for m in self.models])
        self.q_target = stack_q_networks([m.q_target for m in self.models])
        pairs = self._network_pairs(self.q_net, [m.q_net for m in self.models])
        self.mixer: StackedQMixer | None = None
        mixers = [m.learner.mixer for m in self.models if isinstance(m.learner, MixingLearner)]
        if mixers and isinstance(mixers[0], QMixer):
            self.mixer = StackedQMixer(mixers).to(self.device)  # type: ignore[arg-type]
            own = [StackedQMixer.linear_layers(mx) for mx in mixers]  # type: ignore[arg-type]
            for k in range(len(self.mixer.weights)):
                pairs.append((self.mixer.weights[k], [layers[k].weight for layers in own], self.mixer.layouts[k]))
                pairs.append((self.mixer.biases[k], [layers[k].bias for layers in own], "stack"))
        self.parameters = ParameterStack(pairs)
        self.targets = ParameterStack(self._network_pairs(self.q_target, [m.q_target for m in self.models]))
        self.optimizer = SeedSlicedAdam(self.parameters, self.n_seeds, first.learner.optimizer.param_groups[0])
        self.storage = self._join_buffers()

    def _join_buffers(self) -> dict[str, np.ndarray]:
        """Every seed's replay arrays moved into one array per field, [S, ...] (mixing:
        [S, capacity, ...]; independent: [S * N, capacity, ...], seed-major), each seed's buffers
        working on their own slices of it from here on: a batch for every seed is then one
        gather per field."""
        if self.independent:
            learners = [m.learner for m in self.models]
            joint = {k: np.stack([lr.storage[k] for lr in learners]) for k in learners[0].storage}  # type: ignore[union-attr]
            for s, learner in enumerate(learners):
                learner.adopt_storage({k: v[s] for k, v in joint.items()})  # type: ignore[union-attr]
            return {k: v.reshape((-1,) + v.shape[2:]) for k, v in joint.items()}
        buffers = [m.learner.joint_buffer for m in self.models]  # type: ignore[union-attr]
        joint = {k: np.stack([getattr(b, k) for b in buffers]) for k in JointReplayBuffer.ARRAYS}
        for s, buffer in enumerate(buffers):
            buffer.adopt({k: v[s] for k, v in joint.items()})
        return joint

    @staticmethod
    def _network_pairs(
        stacked: StackedQNetwork, nets: list[StackedQNetwork]
    ) -> list[tuple[torch.Tensor, list[torch.Tensor], str]]:
        pairs: list[tuple[torch.Tensor, list[torch.Tensor], str]] = []
        for layer in range(len(stacked.weights)):
            pairs.append((stacked.weights[layer], [n.weights[layer] for n in nets], "cat"))
            pairs.append((stacked.biases[layer], [n.biases[layer] for n in nets], "cat"))
        return pairs

    @property
    def _optimizers(self) -> list[torch.optim.Optimizer]:
        return [m.learner.optimizer for m in self.models]

    def load_from_seeds(self) -> None:
        """The seeds' parameters (and, where already stacked, Adam moments) -> the stacked ones."""
        self.parameters.load_parameters()
        self.targets.load_parameters()
        self.optimizer.load_state(self._optimizers)

    def store_into_seeds(self) -> None:
        """The stacked parameters, targets and Adam moments -> each seed's modules and optimiser."""
        self.parameters.store_parameters()
        self.targets.store_parameters()
        self.optimizer.store_state(self._optimizers)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values [S, B, N, K] of each seed's agents at obs [S * B, N, D] (block s: seed s)."""
        s, b, n = self.n_seeds, self.block, self.models[0].n_agents
        per_agent = np.swapaxes(obs.reshape(s, b, n, -1), 1, 2).reshape(s * n, b, -1)
        x = torch.as_tensor(np.ascontiguousarray(per_agent), dtype=torch.float32, device=self.device)
        q = self.q_net(x).cpu().numpy()
        return np.swapaxes(q.reshape(s, n, b, -1), 1, 2)

    def _block(self, s: int) -> slice:
        return slice(s * self.block, (s + 1) * self.block)

    # ------------------------------------------------------------------ collection
    def collect(self, epsilon: float, progress_remaining: float) -> list[np.ndarray]:
        """One batch for every seed (its B envs, its exploration draws, its start seed); stores each
        seed's transitions in its learner.

        Seed s makes its draws at the decision points of its own envs: those where one of its
        agents' options ended, as when it runs alone; the team return between two of its points
        is the sum of the shorter segments that other seeds' points cut it into.

        Args:
            epsilon: the exploration rate of this batch (the same for every seed).
            progress_remaining: 1 at the start of training, 0 at its end.

        Returns:
            Per seed, [B] its episodes' returns.
        """
        runner, models = self.runner, self.models
        shape = (self.block, models[0].n_agents)
        plans = [m.exploration_plan(shape, progress_remaining) for m in models]  # also with epsilon 0
        point = runner.reset(seed=[m.batch_seed(m.batches_done) for m in models])
        collectors = [m.collector for m in models]
        records = [BatchRecord(shape, point.obs.shape[-1], c.gamma, c.team, c.bootstrap_truncation) for c in collectors]
        deciding = [True] * self.n_seeds  # at a decision point of the seed's own run
        t = 0
        while True:
            q = self.q_values(point.obs)
            mask = runner.initiation_mask(point.obs)
            states = collectors[0].states(runner)
            choices = np.zeros(point.needs_decision.shape, dtype=np.int64)
            for s, (m, record) in enumerate(zip(models, records)):
                if not deciding[s]:
                    continue
                block = self._block(s)
                c = epsilon_greedy(
                    q[s],
                    epsilon,
                    m.rng,
                    plans[s],
                    t,
                    None if mask is None else mask[block],
                    point.needs_decision[block],
                )
                record.choose(
                    point.obs[block],
                    point.needs_decision[block],
                    c,
                    None if states is None else states[block],
                    point.alive[block],
                )
                choices[block] = c
            point = runner.step(choices)
            t += point.steps
            final_states = collectors[0].final_states(runner, point)
            for s, record in enumerate(records):
                block = self._block(s)
                finals = None if final_states is None else final_states[block]
                deciding[s] = record.advance(point, block, finals) and not point.done[block].all()
            if point.done.all():
                break
        returns = []
        for s, (m, record) in enumerate(zip(models, records)):
            batch = m.collector.transitions(
                record, point.episode_return[self._block(s)], m.bootstrap_value_fn(), m.team_value_fn()
            )
            m.store(batch)
            returns.append(batch.episode_returns)
        return returns

    # ------------------------------------------------------------------ updates
    def train_step(self, progress_remaining: float) -> list[float | None]:
        """One update of every seed (each on its own sampled batch); each seed's loss, None for
        a seed whose buffer is still too small. The seeds update together once every buffer
        holds a batch; before that, each ready seed updates on its own modules."""
        for m in self.models:
            m.learner.set_learning_rate(progress_remaining)
        drawn = [self._draw(m, progress_remaining) for m in self.models]
        if any(d is None for d in drawn):  # the first batches: the ready seeds one by one
            return self._seed_by_seed(drawn, progress_remaining)
        if self.independent:
            return self._independent_step(drawn, progress_remaining)
        return self._fused_step(self._mixing_losses(self._team_batch(drawn), progress_remaining))

    def _draw(self, model: OptionSelectors, progress_remaining: float) -> Any:
        """The seed's sampled slots and weights (independent) or slots (mixing); None: not ready."""
        learner = model.learner
        if isinstance(learner, IndependentLearner):
            return learner.sample_indices(progress_remaining)
        assert isinstance(learner, MixingLearner)
        return learner.sample_indices()

    def _seed_by_seed(self, drawn: list[Any], progress_remaining: float) -> list[float | None]:
        """Each ready seed's update on its own modules and optimiser (exactly its own train_step)."""
        self.store_into_seeds()
        out: list[float | None] = []
        for m, d in zip(self.models, drawn):
            learner = m.learner
            if d is None:
                out.append(None)
            elif isinstance(learner, IndependentLearner):
                out.append(learner.update(learner.batch_at(*d), progress_remaining))
            else:
                assert isinstance(learner, MixingLearner)
                out.append(learner.update(learner.batch_at(d), progress_remaining))
        self.load_from_seeds()
        return out

    def _independent_step(
        self, drawn: list[tuple[np.ndarray, np.ndarray]], progress_remaining: float
    ) -> list[float | None]:
        indices = [d[0] for d in drawn]
        rows = gather_rows(self.storage, np.concatenate(indices), self.config.target, self.config.gamma)
        batch = {k: torch.as_tensor(v, device=self.device) for k, v in rows.items()}
        batch["weights"] = torch.as_tensor(np.concatenate([d[1] for d in drawn]), device=self.device)
        per_seed = [{"indices": torch.as_tensor(inds)} for inds in indices]
        return self._fused_step(self._independent_losses(batch, progress_remaining), per_seed)

    def _fused_step(
        self, losses_td: tuple[torch.Tensor, torch.Tensor], slots: list[dict[str, torch.Tensor]] | None = None
    ) -> list[float | None]:
        """One Adam step on the sum of the seeds' losses [S]; then each seed's bookkeeping
        (independent learners: PER priorities at each seed's sampled `slots`)."""
        losses, td = losses_td
        values = losses.detach().cpu().tolist()
        for m, value in zip(self.models, values):
            check_finite_loss(value, m.learner.updates_done + 1, f"seed {m.seed}: ")
        self.optimizer.zero_grad()
        losses.sum().backward()
        self.optimizer.step(self.models[0].learner.optimizer.param_groups[0]["lr"])
        out: list[float | None] = []
        n = self.models[0].n_agents
        for s, (m, value) in enumerate(zip(self.models, values)):
            learner = m.learner
            learner.updates_done += 1
            if isinstance(learner, IndependentLearner) and slots is not None:
                out.append(learner.after_update(value, slots[s], td[s * n : (s + 1) * n], copy_target=False))
            else:
                out.append(value)
        cfg = self.config
        if target_copy_due(cfg.target, self.models[0].learner.updates_done, cfg.target_update_interval):
            self.q_target.load_state_dict(self.q_net.state_dict())
        return out

    def _independent_losses(
        self, batch: dict[str, torch.Tensor], progress_remaining: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each seed's loss [S] (the sum of its agents' mean losses, as IndependentLearner.loss)
        and the TD errors [S * N, M], from the seeds' batches stacked over seeds x agents."""
        cfg = self.config
        first = self.models[0].learner
        assert isinstance(first, IndependentLearner)
        hysteresis = first.hysteresis_schedule(progress_remaining)
        td, weight = weighted_td(self.q_net, self.q_target, batch, cfg, hysteresis, first.mask_fn)
        per_agent = mean_weighted_loss(td, weight, cfg.loss)
        return per_agent.view(self.n_seeds, -1).sum(dim=1), td.detach()

    def _team_batch(self, indices: list[np.ndarray]) -> dict[str, torch.Tensor]:
        """Every seed's joint decisions at its slots indices[s] [M], stacked over seeds:
        observations [S, M, N, D], actions [S, M, N], states [S, M, S_dim], returns [S, M],
        alive [S, M, N]."""
        rows = stacked_rows(self.storage, np.stack(indices))
        return {k: torch.as_tensor(v, device=self.device) for k, v in rows.items()}

    def _mixing_losses(
        self, batch: dict[str, torch.Tensor], progress_remaining: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each seed's team loss [S] (as MixingLearner.loss) and the team TD errors [S, M], from
        the seeds' batches stacked over seeds (see _team_batch)."""
        cfg = self.config
        hysteresis = self.models[0].learner.hysteresis_schedule(progress_remaining)
        n_seeds, n = self.n_seeds, self.models[0].n_agents
        obs = batch["observations"]  # [S, M, N, D]
        m = obs.shape[1]
        per_agent_obs = obs.transpose(1, 2).reshape(n_seeds * n, m, -1)  # [S * N, M, D]
        actions = batch["actions"].transpose(1, 2).reshape(n_seeds * n, m)
        q = self.q_net(per_agent_obs).gather(-1, actions[..., None]).squeeze(-1)  # [S * N, M]
        agent_qs = q.view(n_seeds, n, m).transpose(1, 2)  # [S, M, N]
        mix = self.mixer if self.mixer is not None else VDNMixer()
        td = team_td(agent_qs, batch["alive"], batch["states"], batch["returns"], mix)
        return team_losses(td, hysteresis, cfg.loss), td.detach()

    # ------------------------------------------------------------------ training
    def learn(
        self,
        total_episodes: int,
        callbacks: Sequence[SelectorCallback | Callable[[OptionSelectors], Any] | None] | None = None,
        loggers: Sequence[Logger | None] | None = None,
        reset_num_episodes: bool = True,
    ) -> SeedBatch:
        """Train every seed on `total_episodes` more episodes, as each model's own `learn` would.

        A callback that returns False stops every seed at that batch's end (the seeds stay in
        lockstep).

        Args:
            total_episodes: episodes per seed.
            callbacks: per seed, a SelectorCallback, a function of the model, or None.
            loggers: per seed, an SB3 Logger or None.
            reset_num_episodes: as SB3's reset_num_timesteps (False: go on counting, for a resume).

        Returns:
            This batch.
        """
        n_seeds = self.n_seeds
        hooks = [as_callback(c) for c in (callbacks or [None] * n_seeds)]
        logs = list(loggers or [None] * n_seeds)
        if len(hooks) != n_seeds or len(logs) != n_seeds:
            raise ValueError(f"SeedBatch.learn: give one callback and one logger per seed ({n_seeds})")
        done = {m.episodes_done for m in self.models}
        if len(done) != 1 and not reset_num_episodes:
            raise ValueError(f"SeedBatch.learn: the seeds are at different episodes {sorted(done)}")
        for m in self.models:
            m.set_total_episodes(total_episodes, reset_num_episodes)
        self.load_from_seeds()
        for m, h in zip(self.models, hooks):
            if h is not None:
                h.init_callback(m)
                h.on_training_start()
        try:
            first = self.models[0]
            while first.episodes_done < first.total_episodes:
                progress_remaining, epsilon = first.schedule_point()
                rewards = self.collect(epsilon, progress_remaining)
                for m, r in zip(self.models, rewards):
                    m.record_batch(r)
                losses: list[list[float]] = [[] for _ in self.models]
                for _ in range(first.updates_due()):
                    for s, loss in enumerate(self.train_step(progress_remaining)):
                        if loss is not None:
                            losses[s].append(loss)
                self.store_into_seeds()
                go_on = True
                for m, r, lo, log, h in zip(self.models, rewards, losses, logs, hooks):
                    m.record_losses(lo)
                    m.log_batch(log, r, epsilon)
                    if h is not None and h.on_batch_end() is False:
                        go_on = False
                if not go_on:
                    break
        finally:
            for h in hooks:
                if h is not None:
                    h.on_training_end()
        return self
