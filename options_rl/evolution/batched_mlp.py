"""Forward passes of many MLPs at once, from flat parameter vectors (see options.mlp.unflatten)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from options_rl.options.mlp import ACTIVATIONS, unflatten


def population_forward(
    params: np.ndarray,
    obs: np.ndarray,
    layer_sizes: Sequence[int],
    activation: str = "tanh",
    output_activation: str = "tanh",
) -> np.ndarray:
    """params [P, n_params], obs [P, M, in] -> out [P, M, out]: individual p acts on obs[p]."""
    weights, biases = unflatten(params.astype(np.float32, copy=False), layer_sizes)
    hidden_fn, out_fn = ACTIVATIONS[activation], ACTIVATIONS[output_activation]
    x = obs.astype(np.float32, copy=False)
    last = len(weights) - 1
    for layer, (w, b) in enumerate(zip(weights, biases)):
        x = x @ w + b[:, None, :]
        x = out_fn(x) if layer == last else hidden_fn(x)
    return x


def per_agent_forward(
    params: np.ndarray,
    obs: np.ndarray,
    layer_sizes: Sequence[int],
    activation: str = "tanh",
    output_activation: str = "tanh",
) -> np.ndarray:
    """params [B, N, n_params], obs [B, N, in] -> out [B, N, out]: a different net per (env, agent)."""
    weights, biases = unflatten(params.astype(np.float32, copy=False), layer_sizes)
    hidden_fn, out_fn = ACTIVATIONS[activation], ACTIVATIONS[output_activation]
    x = obs.astype(np.float32, copy=False)[..., None, :]  # [B, N, 1, in]
    last = len(weights) - 1
    for layer, (w, b) in enumerate(zip(weights, biases)):
        x = x @ w + b[..., None, :]
        x = out_fn(x) if layer == last else hidden_fn(x)
    return x[..., 0, :]
