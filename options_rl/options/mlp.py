"""Frozen MLP policies (numpy, no gradients): the form evolved skills take inside an Option."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from options_rl.options.dense import flat_parameters, mlp_forward

ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "identity": lambda x: x,
    "relu": lambda x: np.maximum(x, 0.0),
}


def _activation(name: str):
    if name not in ACTIVATIONS:
        raise ValueError(f"activation={name!r}: must be one of {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[name]


class MLPPolicy:
    """obs [..., obs_dim] -> action [..., out]: a fully connected net on obs[..., input_indices].

    `weights[l]` has shape [in_l, out_l] and `biases[l]` shape [out_l]. Hidden layers use
    `activation`, the last layer `output_activation`. Works on one observation or any batch;
    a row's action depends on that row alone, whatever rows share the call (options.dense).

    Args:
        weights: the layers' weight matrices [in_l, out_l].
        biases: the layers' biases [out_l].
        activation: the hidden layers' activation ("tanh", "relu", ...).
        output_activation: the last layer's.
        input_indices: the observation entries the net reads (None: all of them).
    """

    batched = True

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[np.ndarray],
        *,
        activation: str = "tanh",
        output_activation: str = "tanh",
        input_indices: Sequence[int] | None = None,
    ) -> None:
        if len(weights) == 0 or len(weights) != len(biases):
            raise ValueError(f"MLPPolicy: {len(weights)} weight matrices for {len(biases)} bias vectors")
        self.weights = [np.array(w, dtype=np.float32) for w in weights]
        self.biases = [np.array(b, dtype=np.float32) for b in biases]
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[1],):
                raise ValueError(f"MLPPolicy layer {layer}: weight {w.shape} and bias {b.shape} do not fit")
            if layer > 0 and w.shape[0] != self.weights[layer - 1].shape[1]:
                raise ValueError(
                    f"MLPPolicy layer {layer}: input {w.shape[0]} != previous output {self.weights[layer - 1].shape[1]}"
                )
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"MLPPolicy layer {layer}: weights contain NaN or inf")
        self.activation = activation
        self.output_activation = output_activation
        # The kernel's form of the (frozen) weights: one flat float32 row [1, P] and the widths.
        self._params = flat_parameters(self.weights, self.biases)[None]
        self._sizes = np.asarray(self.layer_sizes, dtype=np.int64)
        _activation(activation), _activation(output_activation)  # refuse an unknown name here, not at the first call
        self.input_indices = None if input_indices is None else np.asarray(input_indices, dtype=np.int64)
        if self.input_indices is not None and len(self.input_indices) != self.weights[0].shape[0]:
            raise ValueError(
                f"MLPPolicy: {len(self.input_indices)} input indices for a first layer of "
                f"{self.weights[0].shape[0]} inputs"
            )

    @property
    def layer_sizes(self) -> list[int]:
        """[inputs, hidden..., outputs]: the width of each layer."""
        return [self.weights[0].shape[0]] + [w.shape[1] for w in self.weights]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """obs [..., obs_dim] -> actions [..., out] (float32)."""
        x = np.asarray(obs, dtype=np.float32)
        n_inputs = x.shape[-1] if self.input_indices is None else len(self.input_indices)
        if n_inputs != self.weights[0].shape[0]:
            raise ValueError(
                f"MLPPolicy: observation has {n_inputs} inputs, the net expects {self.weights[0].shape[0]}"
            )
        if self.input_indices is not None and x.shape[-1] <= int(self.input_indices.max()):
            raise ValueError(
                f"MLPPolicy: reads observation entry {int(self.input_indices.max())}, the observation has {x.shape[-1]}"
            )
        lead = x.shape[:-1]
        out = mlp_forward(
            x.reshape(1, -1, x.shape[-1]),
            self._params,
            self._sizes,
            self.activation,
            self.output_activation,
            input_indices=self.input_indices,
        )
        return out.reshape(*lead, out.shape[-1])

    @classmethod
    def from_flat(cls, params: np.ndarray, layer_sizes: Sequence[int], **kwargs: Any) -> MLPPolicy:
        """Build from a flat parameter vector laid out as [W0, b0, W1, b1, ...] (row-major).

        Args:
            params: the flat vector [n_params] (an evolved individual).
            layer_sizes: [inputs, hidden..., outputs]; n_params must match it.
            **kwargs: MLPPolicy's other arguments (activations, input_indices).

        Returns:
            The policy.
        """
        weights, biases = unflatten(np.asarray(params), layer_sizes)
        return cls(weights, biases, **kwargs)


def n_params(layer_sizes: Sequence[int]) -> int:
    return sum(a * b + b for a, b in zip(layer_sizes[:-1], layer_sizes[1:]))


def unflatten(params: np.ndarray, layer_sizes: Sequence[int]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Split params [..., n_params] into weights [..., in, out] and biases [..., out] (views)."""
    expected = n_params(layer_sizes)
    if params.shape[-1] != expected:
        raise ValueError(f"{params.shape[-1]} parameters for layer sizes {list(layer_sizes)} (need {expected})")
    lead = params.shape[:-1]
    weights, biases, at = [], [], 0
    for a, b in zip(layer_sizes[:-1], layer_sizes[1:]):
        weights.append(params[..., at : at + a * b].reshape(*lead, a, b))
        at += a * b
        biases.append(params[..., at : at + b])
        at += b
    return weights, biases
