"""Forward passes of many MLPs at once, from flat parameter vectors (see options.mlp.unflatten)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from options_rl.options.dense import mlp_forward
from options_rl.options.mlp import ACTIVATIONS, n_params, unflatten


def population_forward(
    params: np.ndarray,
    obs: np.ndarray,
    layer_sizes: Sequence[int],
    activation: str = "tanh",
    output_activation: str = "tanh",
) -> np.ndarray:
    """Individual p acts on obs[p], through the same fixed-order kernel as MLPPolicy
    (options.dense), so an evolved skill acts in evolution exactly as it does once frozen
    into an option.

    Args:
        params: [P, n_params] flat parameters.
        obs: [P, M, in] observations.
        layer_sizes: [in, hidden..., out].
        activation: of the hidden layers.
        output_activation: of the last layer.

    Returns:
        [P, M, out].
    """
    if params.shape[-1] != n_params(layer_sizes):
        raise ValueError(f"{params.shape[-1]} parameters for layer sizes {list(layer_sizes)}")
    return mlp_forward(obs, params, np.asarray(layer_sizes, dtype=np.int64), activation, output_activation)


class PerAgentMLPs:
    """A different MLP per (team, agent), each team playing `envs_per_team` consecutive envs:
    params [T, N, n_params] converted to float32 and split into layers once, for the many
    forward passes of a rollout (converting every parameter at every step was most of a CCEA
    rollout's time). A team's weights are broadcast over its envs, not copied: each (env,
    agent) product is the same one as with the weights repeated per env, in less memory."""

    def __init__(
        self,
        params: np.ndarray,
        layer_sizes: Sequence[int],
        activation: str = "tanh",
        output_activation: str = "tanh",
        envs_per_team: int = 1,
    ) -> None:
        weights, biases = unflatten(params.astype(np.float32, copy=False), layer_sizes)
        self.weights = [w[:, None] for w in weights]  # [T, 1, N, in, out]
        self.biases = [b[:, None, :, None, :] for b in biases]  # [T, 1, N, 1, out]
        self.hidden_fn, self.out_fn = ACTIVATIONS[activation], ACTIVATIONS[output_activation]
        self.n_teams, self.envs_per_team = len(params), int(envs_per_team)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """obs [T * envs_per_team, N, in] -> out [T * envs_per_team, N, out]."""
        b, n, d = obs.shape
        if b != self.n_teams * self.envs_per_team:
            raise ValueError(
                f"obs for {b} envs; {self.n_teams} teams x {self.envs_per_team} envs need {self.n_teams * self.envs_per_team}"
            )
        x = obs.astype(np.float32, copy=False).reshape(self.n_teams, self.envs_per_team, n, 1, d)
        last = len(self.weights) - 1
        for layer, (w, bias) in enumerate(zip(self.weights, self.biases)):
            x = x @ w + bias
            x = self.out_fn(x) if layer == last else self.hidden_fn(x)
        return x.reshape(b, n, -1)


def per_agent_forward(
    params: np.ndarray,
    obs: np.ndarray,
    layer_sizes: Sequence[int],
    activation: str = "tanh",
    output_activation: str = "tanh",
) -> np.ndarray:
    """A different net per (env, agent), through the kernel MLPPolicy uses.

    Args:
        params: [B, N, n_params] flat parameters.
        obs: [B, N, in] observations.
        layer_sizes: [in, hidden..., out].
        activation: of the hidden layers ("tanh", "relu", ...).
        output_activation: of the last layer.

    Returns:
        [B, N, out].
    """
    return PerAgentMLPs(params, layer_sizes, activation, output_activation)(obs)
