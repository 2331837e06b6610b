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
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation={activation!r}: must be one of {sorted(ACTIVATIONS)}")
        self.n_agents, self.obs_dim, self.n_options = n_agents, obs_dim, n_options
        self.hidden_sizes = list(hidden_sizes)
        self.activation = activation
        self._act = ACTIVATIONS[activation]()
        sizes = [obs_dim, *hidden_sizes, n_options]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / fan_in**0.5  # torch.nn.Linear's default init, per agent
            w = (torch.rand(n_agents, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            b = (torch.rand(n_agents, 1, fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs
        last = len(self.weights) - 1
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if layer != last:
                x = self._act(x)
        return x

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
