"""SeedStack: what one update of S seeds of one selector configuration works on, with S = 1
the ordinary learner's own modules.

The update functions (`train_independent`, `train_mixing`) take a SeedStack and step every
ready seed: a lone learner's stack is its own Q-networks, mixer, buffers and Adam (nothing is
copied); a SeedBatch's stack joins S seeds' learners: their Q-networks and targets stacked over
seeds x agents, their QMIX mixers stacked over seeds, one seed-sliced Adam over all of it, and
their replay arrays joined into one array per field. Each seed's own modules, optimiser and
buffers stay the seed's: `store_into_seeds` copies the stacked leaves back into them (before
callbacks, saves and checkpoints read them) and `load_from_seeds` the other way (after a
resume).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from options_rl.learners.algorithms.learner_base import check_finite_loss, clip_grad_norms_
from options_rl.learners.algorithms.losses import target_copy_due
from options_rl.learners.networks.mixers import QMixer, VDNMixer
from options_rl.learners.networks.q_networks import StackedQNetwork
from options_rl.learners.networks.seed_stacking import ParameterStack, SeedSlicedAdam, StackedQMixer, stack_q_networks

__all__ = ["SeedStack", "SeedMix"]

# agent Q-values [S, M, N], states [S, M, S_dim] -> team values [S, M]
SeedMix = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
Pairs = list[tuple[torch.Tensor, list[torch.Tensor], str]]


def _one_seed(mixer: torch.nn.Module) -> SeedMix:
    """A mixer of [M, N] Q-values as a stack of one seed: [1, M, N], [1, M, S] -> [1, M]."""

    def mix(agent_qs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        return mixer(agent_qs[0], states[0])[None]

    return mix


class SeedStack:
    """The leaves, buffers and optimiser of S seeds' learners (one config) for one update.

    Attributes:
        learners: the seeds' own learners (their generators, buffers, schedules, counters).
        q_net, q_target: the agents' Q-networks of every seed, a StackedQNetwork of S * N.
        mix, target_mix: the team value of every seed's agent Q-values [S, M, N] (mixing
            learners; target_mix for TD targets only), else None.
        parameters: what the optimiser steps.
        storage: the replay arrays, one per field ([S * N, capacity, ...] seed-major for
            independent learners, [S, capacity, ...] for mixing ones).
        clip_groups: how many gradient norms are clipped apart (per seed and agent for
            per-agent networks, per seed otherwise), see clip_grad_norms_.
    """

    def __init__(self, learners: Sequence[Any], independent: bool) -> None:
        self.learners = list(learners)
        self.independent = independent
        self.n_seeds = len(self.learners)
        first = self.learners[0]
        per_agent = independent and first.config.parameter_sharing == "none"
        self.clip_groups = self.n_seeds * (first.q_net.n_agents if per_agent else 1)
        self.mix: SeedMix | None = None
        self.target_mix: SeedMix | None = None
        self._stacked: ParameterStack | None = None  # set where seeds are joined
        self._targets: ParameterStack | None = None
        self.optimizer: torch.optim.Optimizer | SeedSlicedAdam
        if self.n_seeds == 1:
            self._own(first)
        else:
            self._join(first.q_net.weights[0].device)

    # ------------------------------------------------------------------ building
    def _own(self, learner: Any) -> None:
        """A lone learner: its own modules, buffers and optimiser, as they are."""
        self.q_net: StackedQNetwork = learner.q_net
        self.q_target: StackedQNetwork = learner.q_target
        self.parameters = learner.parameters
        self.optimizer = learner.optimizer
        if not self.independent:
            self.mix = _one_seed(learner.mixer)
            self.target_mix = None if learner.target_mixer is None else _one_seed(learner.target_mixer)

    def _join(self, device: torch.device) -> None:
        """S learners: stacked copies of their leaves, a seed-sliced Adam, joined buffers."""
        learners = self.learners
        self.q_net = stack_q_networks([lr.q_net for lr in learners])
        self.q_target = stack_q_networks([lr.q_target for lr in learners])
        pairs = self._network_pairs(self.q_net, [lr.q_net for lr in learners])
        if not self.independent:
            mixers = [lr.mixer for lr in learners]
            if isinstance(mixers[0], QMixer):
                stacked = StackedQMixer(mixers).to(device)
                own = [StackedQMixer.linear_layers(mx) for mx in mixers]
                for k in range(len(stacked.weights)):
                    pairs.append((stacked.weights[k], [layers[k].weight for layers in own], stacked.layouts[k]))
                    pairs.append((stacked.biases[k], [layers[k].bias for layers in own], "stack"))
                self.mix = stacked
            else:
                assert isinstance(mixers[0], VDNMixer)
                self.mix = VDNMixer()
        self._stacked = ParameterStack(pairs)
        self._targets = ParameterStack(self._network_pairs(self.q_target, [lr.q_target for lr in learners]))
        self.parameters = [stacked for stacked, _, _ in pairs]
        self.optimizer = SeedSlicedAdam(self._stacked, self.n_seeds, learners[0].optimizer.param_groups[0])
        self._storage = self._join_independent_buffers() if self.independent else self._join_joint_buffers()

    def _join_independent_buffers(self) -> dict[str, np.ndarray]:
        """Every seed's per-agent replay arrays as one array per field, [S * N, capacity, ...]
        (seed-major), each seed's learner working on its own slices of it from here on: a batch
        for every seed is then one gather per field."""
        learners = self.learners
        joint = {k: np.stack([lr.storage[k] for lr in learners]) for k in learners[0].storage}
        for s, learner in enumerate(learners):
            learner.adopt_storage({k: v[s] for k, v in joint.items()})
        return {k: v.reshape((-1,) + v.shape[2:]) for k, v in joint.items()}

    def _join_joint_buffers(self) -> dict[str, np.ndarray]:
        """Every seed's joint replay arrays as one array per field, [S, capacity, ...], each
        seed's buffer working on its own slice from here on."""
        buffers = [lr.joint_buffer for lr in self.learners]
        joint = {k: np.stack([getattr(b, k) for b in buffers]) for k in buffers[0].ARRAYS}
        for s, buffer in enumerate(buffers):
            buffer.adopt({k: v[s] for k, v in joint.items()})
        return joint

    @staticmethod
    def _network_pairs(stacked: StackedQNetwork, nets: list[StackedQNetwork]) -> Pairs:
        pairs: Pairs = []
        for layer in range(len(stacked.weights)):
            pairs.append((stacked.weights[layer], [n.weights[layer] for n in nets], "cat"))
            pairs.append((stacked.biases[layer], [n.biases[layer] for n in nets], "cat"))
        return pairs

    @property
    def storage(self) -> dict[str, np.ndarray]:
        """The replay arrays the update gathers from (a lone learner's own, as they are now)."""
        if self.n_seeds > 1:
            return self._storage
        learner = self.learners[0]
        if self.independent:
            return learner.storage
        buffer = learner.joint_buffer
        return {k: getattr(buffer, k)[None] for k in buffer.ARRAYS}  # views [1, capacity, ...]

    # ------------------------------------------------------------------ one update
    def zero_grad(self) -> None:
        self.optimizer.zero_grad()

    def gradient_step(self, losses: torch.Tensor, ready: list[bool], max_grad_norm: float | None) -> list[float]:
        """One gradient step on the ready seeds' losses [S]: refuse a non-finite loss before
        anything changes, backward, clip (clip_groups norms) and Adam; then count each ready
        seed's update and copy its targets every target_update_interval of its own updates
        (never for MC targets). Returns every seed's loss value (an idle seed's is not
        meaningful)."""
        values = losses.detach().cpu().tolist()
        for learner, value, is_ready in zip(self.learners, values, ready):
            if is_ready:
                who = "" if self.n_seeds == 1 else f"seed {learner.seed}: "
                check_finite_loss(value, learner.updates_done + 1, who)
        self.zero_grad()
        total = losses.sum() if all(ready) else losses[torch.as_tensor(ready, device=losses.device)].sum()
        total.backward()
        clip_grad_norms_(self.parameters, self.clip_groups, max_grad_norm)
        self.step(ready)
        due = []
        for s, (learner, is_ready) in enumerate(zip(self.learners, ready)):
            if is_ready:
                learner.updates_done += 1
                cfg = learner.config
                if target_copy_due(cfg.target, learner.updates_done, cfg.target_update_interval):
                    due.append(s)
        self.copy_targets(due)
        return values

    def step(self, ready: list[bool]) -> None:
        """One Adam step of the ready seeds (each with its own moments and step count)."""
        if isinstance(self.optimizer, SeedSlicedAdam):
            self.optimizer.step(self.learners[0].optimizer.param_groups[0]["lr"], ready)
        else:
            fused_adam_step(self.optimizer)

    @torch.no_grad()
    def copy_targets(self, seeds: list[int]) -> None:
        """Copy the online networks (and a TD mixer) into the targets of these seeds."""
        if not seeds:
            return
        if self.n_seeds == 1:
            learner = self.learners[0]
            learner.q_target.load_state_dict(learner.q_net.state_dict())
            if getattr(learner, "target_mixer", None) is not None:
                learner.target_mixer.load_state_dict(learner.mixer.state_dict())
            return
        n = self.learners[0].q_net.n_agents
        for target, online in zip(self.q_target.parameters(), self.q_net.parameters()):
            for s in seeds:
                target[s * n : (s + 1) * n] = online[s * n : (s + 1) * n]

    # ------------------------------------------------------------------ the seeds' own copies
    def load_from_seeds(self) -> None:
        """The seeds' parameters (and, where already stacked, Adam moments) -> the stacked ones."""
        if self._stacked is None or self._targets is None:
            return
        assert isinstance(self.optimizer, SeedSlicedAdam)
        self._stacked.load_parameters()
        self._targets.load_parameters()
        self.optimizer.load_state([lr.optimizer for lr in self.learners])

    def store_into_seeds(self) -> None:
        """The stacked parameters, targets and Adam moments -> each seed's modules and optimiser."""
        if self._stacked is None or self._targets is None:
            return
        assert isinstance(self.optimizer, SeedSlicedAdam)
        self._stacked.store_parameters()
        self._targets.store_parameters()
        self.optimizer.store_state([lr.optimizer for lr in self.learners])


def fused_adam_step(optimizer: torch.optim.Optimizer) -> None:
    """`optimizer.step()` of a fused torch Adam with one parameter group, on its own state:
    the kernel call that torch's fused path makes after grouping its lists by device and dtype,
    without the Python bookkeeping around it (which cost more than the kernel on these small
    networks). The first step, a parameter without a gradient, or anything but plain Adam on one
    device goes through `optimizer.step()` itself."""
    groups = optimizer.param_groups
    group = groups[0]
    params = group["params"]
    state = optimizer.state
    plain = (
        len(groups) == 1
        and group.get("fused")
        and not (group["amsgrad"] or group["weight_decay"] or group["maximize"])
        and not group.get("capturable")
        and not group.get("differentiable")
    )
    if not plain or any(p.grad is None or p not in state for p in params):
        optimizer.step()
        return
    if len({(p.device, p.dtype) for p in params}) != 1:
        optimizer.step()
        return
    states = [state[p] for p in params]
    steps = [s["step"] for s in states]
    beta1, beta2 = group["betas"]
    with torch.no_grad():
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            params,
            [p.grad for p in params],
            [s["exp_avg"] for s in states],
            [s["exp_avg_sq"] for s in states],
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=0.0,
            eps=group["eps"],
            maximize=False,
        )
