"""SeedStacks: the tensors S seeds of one selector configuration share while trained together.

The seeds' Q-networks and targets stacked over seeds x agents, their QMIX mixers stacked over
seeds, one seed-sliced Adam over all of it, and their replay arrays joined into one array per
field. Each seed's own modules, optimiser and buffers stay the seed's: `store_into_seeds` copies
the stacked leaves back into them (before callbacks, saves and checkpoints read them) and
`load_from_seeds` the other way (after a seed-by-seed update or a resume).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from options_rl.learners.algorithms.independent import IndependentLearner
from options_rl.learners.algorithms.learner_base import clip_grad_norms_
from options_rl.learners.algorithms.mixing import MixingLearner
from options_rl.learners.networks.mixers import QMixer
from options_rl.learners.networks.q_networks import StackedQNetwork
from options_rl.learners.seed_batching.seed_stacking import (
    ParameterStack,
    SeedSlicedAdam,
    StackedQMixer,
    stack_q_networks,
)
from options_rl.learners.selectors import OptionSelectors

__all__ = ["SeedStacks"]

Pairs = list[tuple[torch.Tensor, list[torch.Tensor], str]]


def builtin_learner(model: OptionSelectors) -> IndependentLearner | MixingLearner:
    """The model's learner, one of the two built-in ones (SeedBatch refuses registered others)."""
    learner = model.learner
    if not isinstance(learner, (IndependentLearner, MixingLearner)):
        raise TypeError(f"SeedBatch: seed {model.seed}'s learner {type(learner).__name__} is not batched over seeds")
    return learner


class SeedStacks:
    """The stacked leaves of `models` (S seeds, one config, already checked alike by SeedBatch).

    Attributes:
        q_net, q_target: the seeds' agent networks stacked over seeds x agents (S * N stacks).
        mixer: the seeds' QMIX mixers stacked over seeds, or None (VDN or independent learners).
        parameters, targets: the stacked leaves paired with each seed's own tensors.
        optimizer: one Adam step for every seed's slice, each with its own moments and count.
        storage: the replay arrays, one per field ([S, capacity, ...] for mixing learners,
            [S * N, capacity, ...] seed-major for independent ones).
    """

    def __init__(self, models: Sequence[OptionSelectors], independent: bool, device: torch.device) -> None:
        self.models, self.independent = list(models), independent
        self.q_net = stack_q_networks([m.q_net for m in self.models])
        self.q_target = stack_q_networks([m.q_target for m in self.models])
        pairs = self._network_pairs(self.q_net, [m.q_net for m in self.models])
        self.mixer: StackedQMixer | None = None
        learners = [builtin_learner(m) for m in self.models]
        mixers = [lr.mixer for lr in learners if isinstance(lr, MixingLearner) and isinstance(lr.mixer, QMixer)]
        if mixers:
            self.mixer = StackedQMixer(mixers).to(device)
            own = [StackedQMixer.linear_layers(mx) for mx in mixers]
            for k in range(len(self.mixer.weights)):
                pairs.append((self.mixer.weights[k], [layers[k].weight for layers in own], self.mixer.layouts[k]))
                pairs.append((self.mixer.biases[k], [layers[k].bias for layers in own], "stack"))
        self.parameters = ParameterStack(pairs)
        self.targets = ParameterStack(self._network_pairs(self.q_target, [m.q_target for m in self.models]))
        first_group = self.models[0].learner.optimizer.param_groups[0]
        self.optimizer = SeedSlicedAdam(self.parameters, len(self.models), first_group)
        self.storage = self._join_independent_buffers() if independent else self._join_joint_buffers()

    def _join_independent_buffers(self) -> dict[str, np.ndarray]:
        """Every seed's per-agent replay arrays as one array per field, [S * N, capacity, ...]
        (seed-major), each seed's learner working on its own slices of it from here on: a batch
        for every seed is then one gather per field."""
        learners = [builtin_learner(m) for m in self.models]
        assert all(isinstance(lr, IndependentLearner) for lr in learners)
        joint = {k: np.stack([lr.storage[k] for lr in learners]) for k in learners[0].storage}  # type: ignore[union-attr]
        for s, learner in enumerate(learners):
            assert isinstance(learner, IndependentLearner)
            learner.adopt_storage({k: v[s] for k, v in joint.items()})
        return {k: v.reshape((-1,) + v.shape[2:]) for k, v in joint.items()}

    def _join_joint_buffers(self) -> dict[str, np.ndarray]:
        """Every seed's joint replay arrays as one array per field, [S, capacity, ...], each
        seed's buffer working on its own slice from here on."""
        buffers = [builtin_learner(m).joint_buffer for m in self.models]  # type: ignore[union-attr]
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

    def clip_grad_norms(self, max_norm: float | None) -> None:
        """Clip each seed's gradient as its own learner clips it: per (seed, agent) for
        independent learners, per seed over its Q-networks and its mixer for mixing ones."""
        leaves = [stacked for stacked, _, _ in self.parameters.pairs]
        n_groups = len(self.models) * (self.models[0].n_agents if self.independent else 1)
        clip_grad_norms_(leaves, n_groups, max_norm)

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
