"""Parameters of S seeds held stacked, for training the seeds as one computation (SeedBatch).

Each stacked tensor is a leaf of its own: the Q-networks' weights of S seeds x N agents
concatenated over agents ([S * N, in, out], a StackedQNetwork of S * N agents), each QMIX
hypernetwork layer's weights stacked over seeds ([S, out, in], nn.Linear's layout, so the
batched product reads them with the same strides as the seed's own Linear). `ParameterStack`
copies parameters and Adam moments between the seeds' modules and the stacked leaves, so each
seed's model, optimiser state and checkpoint are exactly its own whenever they are read.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from options_rl.learners.mixers import QMixer
from options_rl.learners.networks import StackedQNetwork

ADAM_MOMENTS = ("exp_avg", "exp_avg_sq")


def stack_q_networks(nets: Sequence[StackedQNetwork]) -> StackedQNetwork:
    """One StackedQNetwork of S * N agents whose agents s * N ... s * N + N - 1 are seed s's."""
    first = nets[0]
    out = StackedQNetwork(
        first.n_agents * len(nets), first.obs_dim, first.n_options, first.hidden_sizes, first.activation
    ).to(first.weights[0].device)
    with torch.no_grad():
        for layer in range(len(first.weights)):
            out.weights[layer].copy_(torch.cat([n.weights[layer] for n in nets]))
            out.biases[layer].copy_(torch.cat([n.biases[layer] for n in nets]))
    return out


class StackedQMixer(nn.Module):
    """S seeds' QMixers as stacked leaves: agent_qs [S, M, N], states [S, M, S_dim] -> [S, M],
    computing for each seed what its QMixer.forward computes, bit for bit. The hypernetwork's
    one-output layer runs per seed: a batched matrix-vector product rounds differently."""

    NAMES = ("w1_hidden", "w1_out", "w2_hidden", "w2_out", "b1", "b2_hidden", "b2_out")

    def __init__(self, mixers: Sequence[QMixer]) -> None:
        super().__init__()
        self.n_agents, self.embed_dim = mixers[0].n_agents, mixers[0].embed_dim
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for layers in zip(*(self.linear_layers(m) for m in mixers)):
            self.weights.append(nn.Parameter(torch.stack([layer.weight.detach() for layer in layers]).clone()))
            self.biases.append(nn.Parameter(torch.stack([layer.bias.detach() for layer in layers]).clone()))

    @staticmethod
    def linear_layers(mixer: QMixer) -> list[nn.Linear]:
        """The mixer's Linear layers in NAMES order."""
        layers = [
            mixer.hyper_w1[0],
            mixer.hyper_w1[2],
            mixer.hyper_w2[0],
            mixer.hyper_w2[2],
            mixer.hyper_b1,
            mixer.hyper_b2[0],
            mixer.hyper_b2[2],
        ]
        if not all(isinstance(layer, nn.Linear) for layer in layers):
            raise TypeError("StackedQMixer: a QMixer hypernetwork layer is not an nn.Linear")
        return layers  # type: ignore[return-value]

    def _linear(self, k: int, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.biases[k][:, None], x, self.weights[k].transpose(1, 2))

    def forward(self, agent_qs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        n_seeds, m, n = agent_qs.shape
        w1 = torch.abs(self._linear(1, torch.relu(self._linear(0, states)))).view(n_seeds * m, n, self.embed_dim)
        w2 = torch.abs(self._linear(3, torch.relu(self._linear(2, states))))
        b1 = self._linear(4, states)
        hidden_b2 = torch.relu(self._linear(5, states))
        b2 = torch.stack(
            [nn.functional.linear(hidden_b2[s], self.weights[6][s], self.biases[6][s]) for s in range(n_seeds)]
        )
        mixed = torch.bmm(agent_qs.reshape(n_seeds * m, 1, n), w1).squeeze(1).view(n_seeds, m, self.embed_dim)
        return (nn.functional.elu(mixed + b1) * w2).sum(dim=-1) + b2.squeeze(-1)


class ParameterStack:
    """The correspondence between stacked leaves and the seeds' own parameters.

    pairs: (stacked leaf, the seeds' parameters in seed order, how they stack: "cat" along
    dim 0, or "stack" as a new dim 0)."""

    def __init__(self, pairs: list[tuple[torch.Tensor, list[torch.Tensor], str]]) -> None:
        self.pairs = pairs

    @staticmethod
    def _parts(stacked: torch.Tensor, n: int, how: str) -> list[torch.Tensor]:
        return list(torch.chunk(stacked, n)) if how == "cat" else list(stacked.unbind(0))

    @staticmethod
    def _join(parts: list[torch.Tensor], how: str) -> torch.Tensor:
        return torch.cat(parts) if how == "cat" else torch.stack(parts)

    @torch.no_grad()
    def load_parameters(self) -> None:
        """Seeds -> stacked leaves."""
        for stacked, own, how in self.pairs:
            stacked.copy_(self._join([p.detach() for p in own], how))

    @torch.no_grad()
    def store_parameters(self) -> None:
        """Stacked leaves -> the seeds' parameters."""
        for stacked, own, how in self.pairs:
            for p, part in zip(own, self._parts(stacked, len(own), how)):
                p.copy_(part)

    def adam_steps(self, optimizers: Sequence[torch.optim.Optimizer]) -> set[float]:
        """The distinct Adam step counts of the seeds' parameters (0 where a parameter has no state)."""
        steps = set()
        for _, own, _ in self.pairs:
            for opt, p in zip(optimizers, own):
                state = opt.state.get(p, {})
                steps.add(float(state["step"]) if "step" in state else 0.0)
        return steps

    @torch.no_grad()
    def load_adam_state(self, stacked_opt: torch.optim.Optimizer, optimizers: Sequence[torch.optim.Optimizer]) -> None:
        """The seeds' Adam moments and step (equal across seeds) -> the stacked optimiser's state."""
        for stacked, own, how in self.pairs:
            states = [opt.state.get(p, {}) for opt, p in zip(optimizers, own)]
            if not all("step" in s for s in states):
                stacked_opt.state.pop(stacked, None)
                continue
            stacked_opt.state[stacked] = {
                "step": states[0]["step"].clone(),
                **{k: self._join([s[k] for s in states], how).clone() for k in ADAM_MOMENTS},
            }

    @torch.no_grad()
    def store_adam_state(self, stacked_opt: torch.optim.Optimizer, optimizers: Sequence[torch.optim.Optimizer]) -> None:
        """The stacked optimiser's moments and step -> each seed's optimiser state."""
        for stacked, own, how in self.pairs:
            state = stacked_opt.state.get(stacked, {})
            if "step" not in state:
                continue
            parts = {k: self._parts(state[k], len(own), how) for k in ADAM_MOMENTS}
            for s, (opt, p) in enumerate(zip(optimizers, own)):
                opt.state[p] = {"step": state["step"].clone(), **{k: parts[k][s].clone() for k in ADAM_MOMENTS}}
