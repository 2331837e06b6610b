"""SeedBatch: S training seeds of one selector configuration trained as one computation.

The seeds stay independent: each is an ordinary `OptionSelectors` with its own networks,
optimiser state, replay buffers, random generator and schedules, and saves, loads and
checkpoints as before. What is shared is the arithmetic: one batched env holds every seed's
episodes (block s of B envs is seed s's batch, reset from its own start seed), the agents'
Q-networks are stacked over seeds x agents for acting and for the updates, the QMIX mixers over
seeds, and one fused Adam step updates every seed's parameters (Adam is elementwise, each
tensor keeps its own moments and step count). Each seed's loss is its own, and the total's
gradient with respect to seed s's parameters is seed s's gradient exactly.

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
from torch import nn

from options_rl.learners.callbacks import SelectorCallback, as_callback
from options_rl.learners.exploration import epsilon_greedy
from options_rl.learners.independent import IndependentLearner, weighted_td
from options_rl.learners.learner_base import NonFiniteTrainingError
from options_rl.learners.losses import elementwise_loss, hysteretic_weights
from options_rl.learners.mixers import QMixer
from options_rl.learners.mixing import MixingLearner
from options_rl.learners.networks import StackedQNetwork, stacked_mlp
from options_rl.learners.selectors import OptionSelectors
from options_rl.wrappers.batched_options import BatchedOptionRunner

__all__ = ["SeedBatch"]


class SeedStackedQNetwork(nn.Module):
    """S seeds' StackedQNetworks (N agents each) as one: obs [S * N, M, D] -> Q [S * N, M, K].
    The parameters stay the seeds' own (concatenated at each call, so gradients reach them)."""

    def __init__(self, nets: Sequence[StackedQNetwork]) -> None:
        super().__init__()
        self.nets = list(nets)  # a plain list: the parameters belong to the seeds' modules
        self.n_agents = sum(n.n_agents for n in self.nets)
        self.n_options, self.obs_dim = self.nets[0].n_options, self.nets[0].obs_dim
        self._act = self.nets[0]._act

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        layers = range(len(self.nets[0].weights))
        weights = [torch.cat([n.weights[layer] for n in self.nets]) for layer in layers]
        biases = [torch.cat([n.biases[layer] for n in self.nets]) for layer in layers]
        return stacked_mlp(obs, weights, biases, self._act)


def _stacked_linear(layers: Sequence[nn.Module], x: torch.Tensor) -> torch.Tensor:
    """S seeds' Linear layers on x [S, M, in] -> [S, M, out] (one batched product)."""
    linear = [layer for layer in layers if isinstance(layer, nn.Linear)]
    if len(linear) != len(layers):
        raise TypeError("SeedBatch: a QMixer hypernetwork layer is not an nn.Linear")
    weight = torch.stack([layer.weight for layer in linear]).transpose(1, 2)
    bias = torch.stack([layer.bias for layer in linear])[:, None]
    return torch.baddbmm(bias, x, weight)


def seed_stacked_qmix(mixers: Sequence[QMixer], agent_qs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
    """S seeds' QMixers: agent_qs [S, M, N], states [S, M, S_dim] -> Q_tot [S, M], as each
    QMixer.forward computes it. The hypernetworks' one-output layer runs per seed: a batched
    matrix-vector product rounds differently from the unbatched one."""
    n_seeds, m, n = agent_qs.shape
    embed = mixers[0].embed_dim
    hidden_w1 = torch.relu(_stacked_linear([mx.hyper_w1[0] for mx in mixers], states))
    w1 = torch.abs(_stacked_linear([mx.hyper_w1[2] for mx in mixers], hidden_w1)).view(n_seeds * m, n, embed)
    hidden_w2 = torch.relu(_stacked_linear([mx.hyper_w2[0] for mx in mixers], states))
    w2 = torch.abs(_stacked_linear([mx.hyper_w2[2] for mx in mixers], hidden_w2))
    b1 = _stacked_linear([mx.hyper_b1 for mx in mixers], states)
    hidden_b2 = torch.relu(_stacked_linear([mx.hyper_b2[0] for mx in mixers], states))
    b2 = torch.stack([mx.hyper_b2[2](hidden_b2[s]) for s, mx in enumerate(mixers)])
    mixed = torch.bmm(agent_qs.reshape(n_seeds * m, 1, n), w1).squeeze(1).view(n_seeds, m, embed)
    return (nn.functional.elu(mixed + b1) * w2).sum(dim=-1) + b2.squeeze(-1)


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
        self.q_net = SeedStackedQNetwork([m.q_net for m in self.models])
        self.q_target = SeedStackedQNetwork([m.q_target for m in self.models])
        self.parameters = [p for m in self.models for p in m.learner.parameters]
        self.optimizer = torch.optim.Adam(self.parameters, lr=cfg.learning_rate, fused=True)
        self.link_optimizer_states()

    def link_optimizer_states(self) -> None:
        """Let the fused optimiser hold each seed's own Adam state (the same dicts), so that each
        seed's optimizer.state_dict() and checkpoint see the fused steps. Called again after a
        seed's optimiser state was loaded (which replaces its state dicts)."""
        for m in self.models:
            for p in m.learner.parameters:
                self.optimizer.state[p] = m.learner.optimizer.state[p]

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
        """One batch for every seed (its B envs, its exploration draws, its start seed); stores
        each seed's transitions in its learner and returns each seed's episode returns [B].

        Seed s makes its draws at the decision points of its own envs: those where one of its
        agents' options ended, as when it runs alone; the team return between two of its points
        is the sum of the shorter segments that other seeds' points cut it into."""
        runner, models, n_seeds = self.runner, self.models, self.n_seeds
        n_agents = models[0].n_agents
        shape = (self.block, n_agents)
        plans = [m.exploration_plan(shape, progress_remaining) if epsilon > 0 else None for m in models]
        point = runner.reset(seed=[m._batch_seed(m.batches_done) for m in models])
        pending_obs = np.zeros((n_seeds, *shape, point.obs.shape[-1]), dtype=np.float32)
        pending_act = np.zeros((n_seeds, *shape), dtype=np.int64)
        decisions: list[list[tuple[np.ndarray, ...]]] = [[] for _ in models]
        team_points: list[list[tuple[np.ndarray, ...]]] = [[] for _ in models]
        segments: list[list[tuple[np.ndarray, int]]] = [[] for _ in models]
        open_segment: list[tuple[np.ndarray, int] | None] = [None] * n_seeds
        deciding = [True] * n_seeds  # at a decision point of the seed's own run
        team = models[0].collector.team
        gamma = models[0].collector.gamma
        t = 0
        while True:
            q = self.q_values(point.obs)
            mask = runner.initiation_mask(point.obs)
            states = runner.state() if team and models[0].collector.team_state else None
            choices = np.zeros(point.needs_decision.shape, dtype=np.int64)
            for s, m in enumerate(models):
                if not deciding[s]:
                    continue
                block = self._block(s)
                nd = point.needs_decision[block]
                c = epsilon_greedy(q[s], epsilon, m.rng, plans[s], t, None if mask is None else mask[block])
                pending_obs[s][nd] = point.obs[block][nd]
                pending_act[s][nd] = c[nd]
                if team:
                    envs = np.flatnonzero(nd.any(axis=1))
                    state = states[block][envs] if states is not None else np.zeros((len(envs), 1))
                    team_points[s].append((envs, pending_obs[s][envs].copy(), pending_act[s][envs].copy(), state))
                choices[block] = c
            point = runner.step(choices)
            t += point.steps
            for s in range(n_seeds):
                block = self._block(s)
                seg = open_segment[s]
                ret = point.team_return[block]
                open_segment[s] = (
                    (ret, point.steps) if seg is None else (seg[0] + gamma ** seg[1] * ret, seg[1] + point.steps)
                )
                ended = point.ended[block]
                deciding[s] = False
                if not ended.any():
                    continue
                segments[s].append(open_segment[s])  # type: ignore[arg-type]
                open_segment[s] = None
                b, i = np.nonzero(ended)
                decisions[s].append(
                    (
                        b,
                        i,
                        pending_obs[s][b, i],
                        pending_act[s][b, i],
                        point.option_return[block][b, i],
                        point.option_duration[block][b, i],
                        point.next_obs[block][b, i],
                        point.agent_terminal[block][b, i],
                    )
                )
                deciding[s] = not point.done[block].all()
            if point.done.all():
                break
        returns = []
        for s, m in enumerate(models):
            learner = m.learner
            value_fn = (
                learner.bootstrap_values if isinstance(learner, IndependentLearner) and self._lambda_targets else None
            )
            batch = m.collector.batch(
                decisions[s], team_points[s], segments[s], shape, point.episode_return[self._block(s)], value_fn
            )
            m.learner.store(batch.agents, batch.team)
            returns.append(batch.episode_returns)
        return returns

    @property
    def _lambda_targets(self) -> bool:
        return self.config.target == "lambda" and self.independent

    # ------------------------------------------------------------------ updates
    def train_step(self, progress_remaining: float) -> list[float | None]:
        """One update of every seed (each on its own sampled batch); each seed's loss, None for
        a seed whose buffer is still too small."""
        for m in self.models:
            m.learner.set_learning_rate(progress_remaining)
        batches = [m.learner.sample(progress_remaining) for m in self.models]
        if any(b is None for b in batches):  # the first batches: the ready seeds one by one
            return [
                None if b is None else m.learner.update(b, progress_remaining) for m, b in zip(self.models, batches)
            ]
        ready: list[dict[str, torch.Tensor]] = batches  # type: ignore[assignment]
        losses, td = self._losses(ready, progress_remaining)
        values = losses.detach().cpu().tolist()
        for m, value in zip(self.models, values):
            if not np.isfinite(value):
                raise NonFiniteTrainingError(
                    f"seed {m.seed}: the loss is {value} at update {m.learner.updates_done + 1}; the "
                    "parameters are left at their last finite values"
                )
        for group in self.optimizer.param_groups:
            group["lr"] = self.models[0].learner.optimizer.param_groups[0]["lr"]
        self.optimizer.zero_grad()
        losses.sum().backward()
        self.optimizer.step()
        out: list[float | None] = []
        n = self.models[0].n_agents
        for s, (m, b, value) in enumerate(zip(self.models, ready, values)):
            m.learner.updates_done += 1
            if isinstance(m.learner, IndependentLearner):
                out.append(m.learner.after_update(value, b, td[s * n : (s + 1) * n]))
            else:
                out.append(value)
        return out

    def _losses(
        self, batches: list[dict[str, torch.Tensor]], progress_remaining: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each seed's loss [S] (as its learner's `loss` computes it) and the TD errors."""
        cfg = self.config
        hysteresis = self.models[0].learner.hysteresis_schedule(progress_remaining)
        if self.independent:
            batch = {k: torch.cat([b[k] for b in batches]) for k in batches[0] if k != "indices"}
            first = self.models[0].learner
            assert isinstance(first, IndependentLearner)
            td, weight = weighted_td(self.q_net, self.q_target, batch, cfg, hysteresis, first.mask_fn)
            per_agent = (weight * elementwise_loss(td, cfg.loss)).mean(dim=1)
            return per_agent.view(self.n_seeds, -1).sum(dim=1), td.detach()
        n_seeds, n = self.n_seeds, self.models[0].n_agents
        obs = torch.stack([b["observations"] for b in batches])  # [S, M, N, D]
        m = obs.shape[1]
        per_agent_obs = obs.transpose(1, 2).reshape(n_seeds * n, m, -1)  # [S * N, M, D]
        actions = torch.stack([b["actions"] for b in batches]).transpose(1, 2).reshape(n_seeds * n, m)
        q = self.q_net(per_agent_obs).gather(-1, actions[..., None]).squeeze(-1)  # [S * N, M]
        agent_qs = q.view(n_seeds, n, m).transpose(1, 2)  # [S, M, N]
        returns = torch.stack([b["returns"] for b in batches])
        mixers = [mdl.learner.mixer for mdl in self.models if isinstance(mdl.learner, MixingLearner)]
        if isinstance(mixers[0], QMixer):
            q_tot = seed_stacked_qmix(mixers, agent_qs, torch.stack([b["states"] for b in batches]))  # type: ignore[arg-type]
        else:
            q_tot = agent_qs.sum(dim=-1)  # VDN
        td = returns - q_tot
        weight = hysteretic_weights(td.detach(), hysteresis)
        return (weight * elementwise_loss(td, cfg.loss)).mean(dim=1), td.detach()

    # ------------------------------------------------------------------ training
    def learn(
        self,
        total_episodes: int,
        callbacks: Sequence[SelectorCallback | Callable[[OptionSelectors], Any] | None] | None = None,
        loggers: Sequence[Logger | None] | None = None,
    ) -> SeedBatch:
        """Train every seed to `total_episodes`, as each model's `learn(total_episodes,
        callbacks[s], loggers[s])` would. A callback that returns False stops every seed at that
        batch's end (the seeds stay in lockstep)."""
        n_seeds = self.n_seeds
        hooks = [as_callback(c) for c in (callbacks or [None] * n_seeds)]
        logs = list(loggers or [None] * n_seeds)
        if len(hooks) != n_seeds or len(logs) != n_seeds:
            raise ValueError(f"SeedBatch.learn: give one callback and one logger per seed ({n_seeds})")
        for m in self.models:
            m.set_total_episodes(total_episodes)
        done = {m.episodes_done for m in self.models}
        if len(done) != 1:
            raise ValueError(f"SeedBatch.learn: the seeds are at different episodes {sorted(done)}")
        self.link_optimizer_states()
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
