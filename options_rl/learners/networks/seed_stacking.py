"""Parameters of S seeds held stacked, for training the seeds as one computation (SeedBatch).

Each stacked tensor is a leaf of its own: the Q-networks' weights of S seeds x N agents
concatenated over agents ([S * N, in, out], a StackedQNetwork of S * N agents), each QMIX
hypernetwork layer's weights stacked over seeds ([S, out, in], nn.Linear's layout, so the
batched product reads them with the same strides as the seed's own Linear). `ParameterStack`
copies parameters between the seeds' modules and the stacked leaves, `SeedSlicedAdam` the Adam
moments and steps, so each seed's model, optimiser state and checkpoint are exactly its own
whenever they are read.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from options_rl.learners.networks.mixers import QMixer, weighted_agent_sum
from options_rl.learners.networks.q_networks import StackedQNetwork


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
    PER_SEED = 6  # b2_out, run per seed on the seeds' own layout
    # A layer's weights are held transposed ([S, in, out], "stack_t") where each seed's block is
    # a whole number of 64-float vectors: the batched product and its weight gradient then run on
    # contiguous operands (about a quarter faster for the largest layer) and give the same values,
    # and every element of a seed's block stays in the Adam kernel's vector lanes, whatever the
    # order (see SeedSlicedAdam). Other layers keep nn.Linear's layout ([S, out, in], "stack").
    TRANSPOSE_MULTIPLE = 64

    def __init__(self, mixers: Sequence[QMixer]) -> None:
        super().__init__()
        self.n_agents, self.embed_dim = mixers[0].n_agents, mixers[0].embed_dim
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.layouts: list[str] = []
        for k, layers in enumerate(zip(*(self.linear_layers(m) for m in mixers))):
            how = (
                "stack_t" if k != self.PER_SEED and layers[0].weight.numel() % self.TRANSPOSE_MULTIPLE == 0 else "stack"
            )
            own = [layer.weight.detach() for layer in layers]
            self.weights.append(nn.Parameter(ParameterStack.join(own, how).clone()))
            self.biases.append(nn.Parameter(torch.stack([layer.bias.detach() for layer in layers]).clone()))
            self.layouts.append(how)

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
        weight = self.weights[k] if self.layouts[k] == "stack_t" else self.weights[k].transpose(1, 2)
        return torch.baddbmm(self.biases[k][:, None], x, weight)

    def forward(self, agent_qs: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        n_seeds, m, n = agent_qs.shape
        w1 = torch.abs(self._linear(1, torch.relu(self._linear(0, states)))).view(n_seeds * m, n, self.embed_dim)
        w2 = torch.abs(self._linear(3, torch.relu(self._linear(2, states))))
        b1 = self._linear(4, states)
        hidden_b2 = torch.relu(self._linear(5, states))
        # unbind, not indexing per seed: its backward is one stack, not S scatters into zeros.
        per_seed = zip(hidden_b2.unbind(0), self.weights[self.PER_SEED].unbind(0), self.biases[self.PER_SEED].unbind(0))
        b2 = torch.stack([nn.functional.linear(h, w, b) for h, w, b in per_seed])
        mixed = weighted_agent_sum(agent_qs.reshape(n_seeds * m, n), w1).view(n_seeds, m, self.embed_dim)
        return (nn.functional.elu(mixed + b1) * w2).sum(dim=-1) + b2.squeeze(-1)


class ParameterStack:
    """The correspondence between stacked leaves and the seeds' own parameters.

    pairs: (stacked leaf, the seeds' parameters in seed order, how they stack: "cat" along
    dim 0, "stack" as a new dim 0, or "stack_t" as a new dim 0 of their transposes)."""

    def __init__(self, pairs: list[tuple[torch.Tensor, list[torch.Tensor], str]]) -> None:
        self.pairs = pairs

    @staticmethod
    def seed_views(stacked: torch.Tensor, n: int, how: str) -> list[torch.Tensor]:
        """Views of `stacked`'s n seed blocks, each in its seed's own layout."""
        blocks = ParameterStack.blocks(stacked, n, how)
        return [b.t() for b in blocks] if how == "stack_t" else blocks

    @staticmethod
    def blocks(stacked: torch.Tensor, n: int, how: str) -> list[torch.Tensor]:
        """The n contiguous seed blocks of `stacked` (views, in the stacked layout)."""
        return list(torch.chunk(stacked, n)) if how == "cat" else list(stacked.unbind(0))

    @staticmethod
    def join(parts: list[torch.Tensor], how: str) -> torch.Tensor:
        """The seeds' tensors (each in its own layout) as one stacked tensor (inverse of seed_views)."""
        if how == "cat":
            return torch.cat(parts)
        return torch.stack([p.t() for p in parts] if how == "stack_t" else parts)

    @torch.no_grad()
    def load_parameters(self) -> None:
        """Seeds -> stacked leaves."""
        for stacked, own, how in self.pairs:
            stacked.copy_(self.join([p.detach() for p in own], how))

    @torch.no_grad()
    def store_parameters(self) -> None:
        """Stacked leaves -> the seeds' parameters."""
        for stacked, own, how in self.pairs:
            for p, part in zip(own, self.seed_views(stacked, len(own), how)):
                p.copy_(part)


class SeedSlicedAdam:
    """Adam (torch's fused kernel) over stacked leaves, stepping each seed's slice as a tensor of
    its own, with its own step count. The fused kernel splits a tensor into vector lanes and a
    scalar tail by the tensor's size, and the two round differently: a stacked tensor stepped
    whole would put a seed's tail elements (e.g. QMIX's one-element output bias) in vector
    lanes and round them unlike the seed's own optimiser does.

    Every parameter of a seed shares the seed's step count (its parameters are stepped
    together; a seed whose buffer is still too small is not stepped). The
    slices are views made once; the gradients stay allocated between updates (zeroed in place,
    so backward accumulates into the same storage) and their slices are made again only when a
    leaf's gradient tensor changes. Re-slicing and regrouping some 300 tensors at every step
    cost about as much as the kernel itself."""

    def __init__(self, stack: ParameterStack, n_seeds: int, group: dict) -> None:
        self.stack, self.n_seeds = stack, n_seeds
        self.betas, self.eps = group["betas"], group["eps"]
        self.weight_decay, self.amsgrad, self.maximize = group["weight_decay"], group["amsgrad"], group["maximize"]
        if self.amsgrad or self.weight_decay or self.maximize:
            raise ValueError("SeedSlicedAdam: only plain Adam (no amsgrad, weight decay or maximize) is sliced")
        leaves = [stacked for stacked, _, _ in stack.pairs]
        self.exp_avg = [torch.zeros_like(stacked) for stacked in leaves]
        self.exp_avg_sq = [torch.zeros_like(stacked) for stacked in leaves]
        self.seed_steps = [torch.zeros((), dtype=torch.float32, device=leaves[0].device) for _ in range(n_seeds)]
        # Flat lists in (leaf, seed) order: what the fused kernel takes.
        self._param_slices = self._flat([stacked.detach() for stacked in leaves])
        self._avg_slices = self._flat(self.exp_avg)
        self._avg_sq_slices = self._flat(self.exp_avg_sq)
        self._step_list = self.seed_steps * len(leaves)
        self._grads: list[torch.Tensor | None] = [None] * len(leaves)
        self._grad_slices: list[torch.Tensor] = []

    def _flat(self, tensors: list[torch.Tensor]) -> list[torch.Tensor]:
        """Each seed's slice of each of the leaves' tensors (one per pair), in (leaf, seed) order."""
        return [part for tensor, (_, _, how) in zip(tensors, self.stack.pairs) for part in self._slices(tensor, how)]

    def _slices(self, tensor: torch.Tensor, how: str) -> list[torch.Tensor]:
        return ParameterStack.blocks(tensor, self.n_seeds, how)

    def zero_grad(self) -> None:
        """Zero the leaves' gradients in place (backward then accumulates into them)."""
        grads = [stacked.grad for stacked, _, _ in self.stack.pairs if stacked.grad is not None]
        if grads:
            torch._foreach_zero_(grads)

    @torch.no_grad()
    def step(self, lr: float, ready: Sequence[bool] | None = None) -> None:
        """One Adam step of the seeds that are `ready` (None: every seed); the others' slices,
        moments and step counts stay as they are, as their own optimisers would leave them."""
        grads = [stacked.grad for stacked, _, _ in self.stack.pairs]
        if any(g is None for g in grads):
            # A seed's own Adam would leave such a parameter (and its step count) alone.
            raise RuntimeError("SeedSlicedAdam.step: a stacked parameter has no gradient (it is not in the loss)")
        if any(g is not mine for g, mine in zip(grads, self._grads)):
            self._grads = grads
            self._grad_slices = self._flat(grads)  # type: ignore[arg-type]
        lists = (self._param_slices, self._grad_slices, self._avg_slices, self._avg_sq_slices, self._step_list)
        steps = self.seed_steps
        if ready is not None and not all(ready):
            # The flat lists run over (leaf, seed): keep the ready seeds' slices of every leaf.
            keep = [k for k in range(len(self._param_slices)) if ready[k % self.n_seeds]]
            lists = tuple([items[k] for k in keep] for items in lists)  # type: ignore[assignment]
            steps = [step for step, r in zip(self.seed_steps, ready) if r]
        params, grad_slices, avg, avg_sq, step_list = lists
        beta1, beta2 = self.betas
        # What torch.optim.adam's fused path runs after regrouping the lists by device and dtype
        # (they are all on one device, in float32): count the step, then the fused kernel.
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(
            params,
            grad_slices,
            avg,
            avg_sq,
            [],
            step_list,
            amsgrad=False,
            lr=lr,
            beta1=beta1,
            beta2=beta2,
            weight_decay=0.0,
            eps=self.eps,
            maximize=False,
        )

    @torch.no_grad()
    def load_state(self, optimizers: Sequence[torch.optim.Optimizer]) -> None:
        """The seeds' Adam moments and steps (zeros where a seed has none yet) -> the slices."""
        steps: list[set[float]] = [set() for _ in range(self.n_seeds)]
        for k, (_, own, how) in enumerate(self.stack.pairs):
            for s, (opt, p) in enumerate(zip(optimizers, own)):
                state = opt.state.get(p, {})
                fresh = "step" not in state
                for mine, name in ((self.exp_avg[k], "exp_avg"), (self.exp_avg_sq[k], "exp_avg_sq")):
                    part = ParameterStack.seed_views(mine, self.n_seeds, how)[s]
                    if fresh:
                        part.zero_()
                    else:
                        part.copy_(state[name])
                steps[s].add(0.0 if fresh else float(state["step"]))
        for s, seen in enumerate(steps):
            if len(seen) != 1:
                raise ValueError(f"SeedSlicedAdam: seed {s}'s parameters were stepped {sorted(seen)} times")
            self.seed_steps[s].fill_(seen.pop())

    @torch.no_grad()
    def store_state(self, optimizers: Sequence[torch.optim.Optimizer]) -> None:
        """The slices' moments and steps -> each seed's optimiser state (left empty at step 0)."""
        for k, (_, own, how) in enumerate(self.stack.pairs):
            avg = ParameterStack.seed_views(self.exp_avg[k], self.n_seeds, how)
            avg_sq = ParameterStack.seed_views(self.exp_avg_sq[k], self.n_seeds, how)
            for s, (opt, p) in enumerate(zip(optimizers, own)):
                if float(self.seed_steps[s]) == 0.0:
                    continue
                opt.state[p] = {
                    "step": self.seed_steps[s].clone(),
                    "exp_avg": avg[s].clone(memory_format=torch.contiguous_format),
                    "exp_avg_sq": avg_sq[s].clone(memory_format=torch.contiguous_format),
                }
