"""Team-value mixers for centralised training with decentralised execution (VDN, QMIX).

Both are monotonic in every agent's Q-value, so each agent's greedy option under its own
Q-network is also greedy for the team value: execution stays per agent.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn


class _WeightedAgentSum(torch.autograd.Function):
    """agent_qs [M, N], w1 [M, N, E] -> [M, E] = torch.bmm(q[:, None], w1), with the weights'
    gradient computed the cheap way. For these shapes (one row per sample) torch's CPU bmm runs
    a scalar loop, and in bmm's backward the weights' gradient is such a bmm with one term per
    element (an outer product): the elementwise product gives the same values at a tenth of the
    cost. The forward and the agents' gradient (sums whose order a rewrite would change) stay bmm."""

    @staticmethod
    def forward(ctx, agent_qs: torch.Tensor, w1: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(agent_qs, w1)
        return torch.bmm(agent_qs.unsqueeze(1), w1).squeeze(1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        agent_qs, w1 = ctx.saved_tensors
        grad_qs = torch.bmm(grad.unsqueeze(1), w1.transpose(1, 2)).squeeze(1)
        return grad_qs, agent_qs.unsqueeze(2) * grad.unsqueeze(1)


def weighted_agent_sum(agent_qs: torch.Tensor, w1: torch.Tensor) -> torch.Tensor:
    """agent_qs [M, N], w1 [M, N, E] -> [M, E]: QMIX's first mixing layer before its bias,
    sum_i agent_qs[:, i] * w1[:, i], with torch.bmm's values and gradients."""
    return _WeightedAgentSum.apply(agent_qs, w1)


class VDNMixer(nn.Module):
    """Q_tot = sum_i Q_i (Sunehag et al. 2018)."""

    def forward(self, agent_qs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        return agent_qs.sum(dim=-1)


class QMixer(nn.Module):
    """QMIX (Rashid et al. 2018): Q_tot = w2(s)^T elu(W1(s)^T q + b1(s)) + b2(s), with W1, w2 >= 0
    (absolute values of hypernetwork outputs), so dQ_tot / dQ_i >= 0."""

    def __init__(
        self,
        n_agents: int,
        state_dim: int,
        embed_dim: int = 32,
        hyper_hidden: int = 64,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.n_agents, self.embed_dim = n_agents, embed_dim
        # nn.Linear initialises from torch's global RNG: seed it from `generator` inside a fork,
        # so the mixer is reproducible without touching the caller's global RNG state.
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator)) if generator is not None else None
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            self._build(state_dim, embed_dim, hyper_hidden)

    def _build(self, state_dim: int, embed_dim: int, hyper_hidden: int) -> None:
        n_agents = self.n_agents
        self.hyper_w1 = nn.Sequential(
            nn.Linear(state_dim, hyper_hidden), nn.ReLU(), nn.Linear(hyper_hidden, n_agents * embed_dim)
        )
        self.hyper_b1 = nn.Linear(state_dim, embed_dim)
        self.hyper_w2 = nn.Sequential(nn.Linear(state_dim, hyper_hidden), nn.ReLU(), nn.Linear(hyper_hidden, embed_dim))
        self.hyper_b2 = nn.Sequential(nn.Linear(state_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, 1))

    def mixing_weights(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The non-negative weights (W1 [M, N, E], w2 [M, E]) for states [M, S]."""
        w1 = torch.abs(self.hyper_w1(state)).view(-1, self.n_agents, self.embed_dim)
        w2 = torch.abs(self.hyper_w2(state))
        return w1, w2

    def forward(self, agent_qs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """agent_qs [M, N], state [M, S] -> Q_tot [M]."""
        if state is None:
            raise ValueError("QMixer needs the global state [M, S]")
        w1, w2 = self.mixing_weights(state)
        hidden = nn.functional.elu(weighted_agent_sum(agent_qs, w1) + self.hyper_b1(state))
        return (hidden * w2).sum(dim=-1) + self.hyper_b2(state).squeeze(-1)


@dataclass(frozen=True)
class MixerSpec:
    """What a mixer is built from.

    Attributes:
        n_agents: N, the agents whose Q-values it mixes.
        state_dim: S, the global state's size (1 where the mixer takes no state).
        embed_dim: the config's mixer_embed (a mixing network's width).
        generator: the model's torch generator: draw initial weights from it (or seed a fork
            of torch's global RNG from it, as QMixer does), so the model stays reproducible.
    """

    n_agents: int
    state_dim: int
    embed_dim: int
    generator: torch.Generator


@dataclass(frozen=True)
class MixerEntry:
    """A registered mixer: `factory(spec)` builds the module (agent_qs [M, N], states [M, S]
    -> Q_tot [M], monotonic in every agent's Q-value so execution stays per agent), and
    `needs_state` says whether it reads the env's global state (else states are zeros [M, 1])."""

    factory: Callable[[MixerSpec], nn.Module]
    needs_state: bool


# EPyMARL's mixer REGISTRY: a new mixer is a module and one entry (register_mixer).
MIXERS: dict[str, MixerEntry] = {
    "vdn": MixerEntry(lambda spec: VDNMixer(), needs_state=False),
    "qmix": MixerEntry(
        lambda spec: QMixer(spec.n_agents, spec.state_dim, spec.embed_dim, generator=spec.generator), needs_state=True
    ),
}


def register_mixer(
    name: str, factory: Callable[[MixerSpec], nn.Module], needs_state: bool = False, replace: bool = False
) -> None:
    """Make `SelectorConfig(mixer=name)` build `factory(spec)` (see MixerEntry).

    Args:
        name: the config's value; "none" means independent learners and cannot be taken.
        factory: MixerSpec -> the mixer module.
        needs_state: whether the mixer reads the global state (the env's `state()`).
        replace: allow replacing a registered mixer (else a repeated name is refused).
    """
    if not isinstance(name, str) or not name or name == "none":
        raise ValueError(f"register_mixer: name={name!r} must be a non-empty string other than 'none'")
    if name in MIXERS and not replace:
        raise ValueError(f"register_mixer: {name!r} is already registered (replace=True replaces it)")
    if not callable(factory):
        raise TypeError(f"register_mixer({name!r}): factory {factory!r} is not callable")
    MIXERS[name] = MixerEntry(factory, bool(needs_state))


def make_mixer(name: str, spec: MixerSpec) -> nn.Module:
    """The registered mixer `name` built for `spec`; ValueError naming the known ones."""
    if name not in MIXERS:
        raise ValueError(f"mixer={name!r} is not registered: one of {sorted(MIXERS)} (register_mixer adds one)")
    mixer = MIXERS[name].factory(spec)
    if not isinstance(mixer, nn.Module):
        raise TypeError(f"mixer {name!r}: its factory returned {type(mixer).__name__}, not a torch.nn.Module")
    return mixer
