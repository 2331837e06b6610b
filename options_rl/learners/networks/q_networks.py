"""Per-agent Q-networks stacked into one module, so N independent learners train in one bmm.

Agent i's slice is an ordinary MLP; `agent_state_dict(i)` gives it in the layout of SB3's
`QNetwork` (q_net.0.weight, q_net.0.bias, ...), and `to_sb3_qnetwork(i, ...)` builds that
SB3 module. Gradients never mix across agents: the loss is a sum of per-agent losses and
Adam is elementwise, so the stack is exactly N separate learners.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}


def stacked_mlp(
    x: torch.Tensor, weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], act: nn.Module
) -> torch.Tensor:
    """G stacked MLPs: x [G, M, D] -> [G, M, out], layer l computing act(x @ weights[l] + biases[l])
    (weights [G, in, out], biases [G, 1, out]; no activation after the last layer)."""
    last = len(weights) - 1
    for layer, (w, b) in enumerate(zip(weights, biases)):
        x = torch.baddbmm(b, x, w)
        if layer != last:
            x = act(x)
    return x


class StackedQNetwork(nn.Module):
    """obs [N, M, obs_dim] -> Q-values [N, M, n_options], one MLP per agent."""

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        n_options: int,
        hidden_sizes: Sequence[int] = (15,),
        activation: str = "relu",
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        sizes = self._set_shape(n_agents, obs_dim, n_options, hidden_sizes, activation)
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / fan_in**0.5  # torch.nn.Linear's default init, per agent
            w = (torch.rand(n_agents, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            b = (torch.rand(n_agents, 1, fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def _set_shape(
        self, n_agents: int, obs_dim: int, n_options: int, hidden_sizes: Sequence[int], activation: str
    ) -> list[int]:
        """Sizes, activation and empty parameter lists; returns the layer sizes [obs_dim, *hidden, n_options]."""
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation={activation!r}: must be one of {sorted(ACTIVATIONS)}")
        self.n_agents, self.obs_dim, self.n_options = n_agents, obs_dim, n_options
        self.hidden_sizes = list(hidden_sizes)
        self.activation = activation
        self._act = ACTIVATIONS[activation]()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        return [obs_dim, *hidden_sizes, n_options]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return stacked_mlp(obs, list(self.weights), list(self.biases), self._act)

    # ------------------------------------------------------------------ SB3 QNetwork layout
    def agent_state_dict(self, agent: int) -> dict[str, torch.Tensor]:
        """Agent `agent`'s parameters under SB3 QNetwork's names (Linear layers at 0, 2, 4 ...)."""
        out = {}
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            out[f"q_net.{2 * layer}.weight"] = w[agent].detach().T.clone()
            out[f"q_net.{2 * layer}.bias"] = b[agent, 0].detach().clone()
        return out

    def load_agent_state_dict(self, agent: int, state: dict[str, torch.Tensor]) -> None:
        expected = {f"q_net.{2 * layer}.{kind}" for layer in range(len(self.weights)) for kind in ("weight", "bias")}
        if set(state) != expected:
            raise ValueError(f"agent {agent}: state dict keys {sorted(state)} do not match {sorted(expected)}")
        with torch.no_grad():
            for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
                weight, bias = state[f"q_net.{2 * layer}.weight"], state[f"q_net.{2 * layer}.bias"]
                if tuple(weight.T.shape) != tuple(w[agent].shape):
                    raise ValueError(
                        f"agent {agent}: layer {layer} weight has shape {tuple(weight.shape)}, "
                        f"expected {tuple(w[agent].T.shape)}"
                    )
                if tuple(bias.shape) != (b.shape[-1],):
                    raise ValueError(
                        f"agent {agent}: layer {layer} bias has shape {tuple(bias.shape)}, expected {(b.shape[-1],)}"
                    )
                w[agent].copy_(weight.T)
                b[agent, 0].copy_(bias)

    def to_sb3_qnetwork(self, agent: int, observation_space, action_space):
        """Agent `agent` as a stable_baselines3 QNetwork (for inspection or reuse with SB3)."""
        from stable_baselines3.common.torch_layers import FlattenExtractor
        from stable_baselines3.dqn.policies import QNetwork

        extractor = FlattenExtractor(observation_space)
        net = QNetwork(
            observation_space,
            action_space,
            extractor,
            features_dim=extractor.features_dim,
            net_arch=self.hidden_sizes,
            activation_fn=ACTIVATIONS[self.activation],
        )
        # SB3's QNetwork also holds its (parameter-free) features extractor: nothing else may differ.
        result = net.load_state_dict(self.agent_state_dict(agent), strict=False)
        if result.missing_keys or result.unexpected_keys:
            raise ValueError(
                f"agent {agent}: SB3 QNetwork layout differs (missing {result.missing_keys}, "
                f"unexpected {result.unexpected_keys})"
            )
        return net


SHARING = ("none", "full", "trunk")


class SharedQNetwork(StackedQNetwork):
    """obs [N, M, obs_dim] -> Q-values [N, M, n_options] with parameters shared across agents,
    as PyMARL/EPyMARL learners default to: every update learns from every agent's decisions.

    `sharing="full"`: one MLP for all agents whose input is the observation and the agent's
    one-hot index (the index's weights are `agent_input` [N, 1, H1], added after the first
    layer: the same as concatenating the one-hot), so agents with the same observation can
    still hold different Q-values. `sharing="trunk"`: the hidden layers are shared and each
    agent has its own output layer (head). Agent i's function is still an ordinary MLP of its
    observation: `agent_state_dict(i)` folds the index into the first layer's bias, so the SB3
    `QNetwork` export, decision boundaries and rerun logs work per agent unchanged.
    """

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        n_options: int,
        hidden_sizes: Sequence[int] = (15,),
        activation: str = "relu",
        generator: torch.Generator | None = None,
        sharing: str = "full",
    ) -> None:
        if sharing not in ("full", "trunk"):
            raise ValueError(f"sharing={sharing!r}: must be 'full' or 'trunk' (StackedQNetwork shares nothing)")
        if sharing == "trunk" and not hidden_sizes:
            raise ValueError("sharing='trunk' needs at least one hidden layer to share")
        nn.Module.__init__(self)
        sizes = self._set_shape(n_agents, obs_dim, n_options, hidden_sizes, activation)
        self.sharing = sharing
        last = len(sizes) - 2
        for layer, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            copies = n_agents if (sharing == "trunk" and layer == last) else 1
            inputs = fan_in + (n_agents if sharing == "full" and layer == 0 else 0)
            bound = 1.0 / inputs**0.5  # torch.nn.Linear's default init over the layer's real inputs
            w = (torch.rand(copies, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            b = (torch.rand(copies, 1, fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))
            if layer == 0:
                index_weights = (torch.rand(n_agents, 1, fan_out, generator=generator) * 2 - 1) * bound
                self.agent_input = nn.Parameter(index_weights if sharing == "full" else torch.zeros(0))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs
        last = len(self.weights) - 1
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w) if w.shape[0] == self.n_agents else torch.matmul(x, w) + b
            if layer == 0 and self.sharing == "full":
                x = x + self.agent_input
            if layer != last:
                x = self._act(x)
        return x

    def agent_state_dict(self, agent: int) -> dict[str, torch.Tensor]:
        """Agent `agent`'s function as SB3 QNetwork parameters (its index folded into the first bias)."""
        out = {}
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            k = agent if w.shape[0] == self.n_agents else 0
            bias = b[k, 0].detach().clone()
            if layer == 0 and self.sharing == "full":
                bias = bias + self.agent_input[agent, 0].detach()
            out[f"q_net.{2 * layer}.weight"] = w[k].detach().T.clone()
            out[f"q_net.{2 * layer}.bias"] = bias
        return out

    def load_agent_state_dict(self, agent: int, state: dict[str, torch.Tensor]) -> None:
        raise ValueError(
            "a shared Q-network cannot be rebuilt from per-agent exports (they share parameters): "
            "load its own state dict (the model's 'shared_q_net' entry)"
        )


def make_q_network(
    n_agents: int,
    obs_dim: int,
    n_options: int,
    hidden_sizes: Sequence[int],
    activation: str,
    generator: torch.Generator | None,
    sharing: str = "none",
) -> StackedQNetwork:
    """Per-agent networks (the thesis' design, `sharing="none"`) or a shared one ('full', 'trunk')."""
    if sharing == "none":
        return StackedQNetwork(n_agents, obs_dim, n_options, hidden_sizes, activation, generator=generator)
    return SharedQNetwork(n_agents, obs_dim, n_options, hidden_sizes, activation, generator=generator, sharing=sharing)
