"""MLP forward passes in a fixed order of operations: a row's output never depends on the rows beside it.

BLAS libraries choose their blocking (and so their order of additions) from the shape of the
whole call and from the CPU: OpenBLAS's Haswell kernel gives the first 80 rows of an MLP's
product other bits alone than inside 4,000 rows. Seeds trained as one batch, replayed
checkpoints and resumed runs all need a row's action to be a function of that row alone.

`mlp_forward_kernel` computes each unit as `(sum_i x[i] * w[i, o]) + b[o]`, summed in index
order with separate multiplies and adds (numba without fastmath: no reassociation, no fused
multiply-add; numpy's error model, so that no division check stops the loops from
vectorising), then its activation. The activations are held transposed ([units, rows]), so
the inner loops run over rows and vectorise without changing any
element's sequence of operations: AVX2 and AVX-512 builds give the same bits. tanh is a
rational approximation (the one Eigen uses for float32, within 4e-7 of the true tanh), written
out in multiplies, adds, a division and clamps, so it vectorises and is the same on every CPU
(libm's and numpy's SIMD tanh are neither).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

ACTIVATION_CODES = {"identity": 0, "tanh": 1, "relu": 2}

_CLAMP = np.float32(7.90531110763549805)
_TINY = np.float32(0.0004)
_A13, _A11, _A9 = np.float32(-2.76076847742355e-16), np.float32(2.00018790482477e-13), np.float32(-8.60467152213735e-11)
_A7, _A5, _A3 = np.float32(5.12229709037114e-08), np.float32(1.48572235717979e-05), np.float32(6.37261928875436e-04)
_A1 = np.float32(4.89352455891786e-03)
_B6, _B4, _B2 = np.float32(1.19825839466702e-06), np.float32(1.18534705686654e-04), np.float32(2.26843463243900e-03)
_B0 = np.float32(4.89352518554385e-03)


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def tanh32(a):  # pragma: no cover - compiled
    """float32 tanh from +, *, / and clamps (Eigen's rational approximation)."""
    x = a if a < _CLAMP else _CLAMP  # plain selects (numba's min/max branch on NaN)
    x = x if x > -_CLAMP else -_CLAMP
    x2 = x * x
    p = x2 * _A13 + _A11
    p = p * x2 + _A9
    p = p * x2 + _A7
    p = p * x2 + _A5
    p = p * x2 + _A3
    p = p * x2 + _A1
    p = p * x
    q = x2 * _B6 + _B4
    q = q * x2 + _B2
    q = q * x2 + _B0
    r = p / q
    return a if (a < _TINY and a > -_TINY) else r


@njit(cache=True, fastmath=False, error_model="numpy")
def _tanh_flat(flat):  # pragma: no cover - compiled
    out = np.empty_like(flat)
    for k in range(flat.size):
        out[k] = tanh32(flat[k])
    return out


def tanh32_array(x: np.ndarray) -> np.ndarray:
    """The kernels' tanh elementwise: float32 [...] -> float32 [...] (for tests and plots)."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    return _tanh_flat(x.reshape(-1)).reshape(x.shape)


@njit(cache=True, fastmath=False, error_model="numpy")
def mlp_forward_kernel(x, indices, params, sizes, hidden_code, out_code):  # pragma: no cover - compiled
    """G MLPs: x [G, R, D] float32, indices [I] (the inputs read from D), params [G, P] float32
    laid out [W0, b0, W1, b1, ...] (options.mlp.unflatten), sizes [L + 1] -> [G, R, sizes[-1]].
    Activations are held transposed, [units, R]."""
    n_groups, rows = x.shape[0], x.shape[1]
    n_layers = sizes.shape[0] - 1
    out = np.empty((n_groups, rows, sizes[n_layers]), dtype=np.float32)
    for g in range(n_groups):
        n_in = indices.shape[0]
        cur = np.empty((n_in, rows), dtype=np.float32)
        for r in range(rows):
            for i in range(n_in):
                cur[i, r] = x[g, r, indices[i]]
        at = 0
        for layer in range(n_layers):
            n_out = sizes[layer + 1]
            w = params[g, at : at + n_in * n_out].reshape(n_in, n_out)
            b = params[g, at + n_in * n_out : at + n_in * n_out + n_out]
            at += n_in * n_out + n_out
            code = out_code if layer == n_layers - 1 else hidden_code
            nxt = np.empty((n_out, rows), dtype=np.float32)
            for o in range(n_out):
                acc = nxt[o]
                for r in range(rows):
                    acc[r] = np.float32(0.0)
                for i in range(n_in):
                    wi = w[i, o]
                    src = cur[i]
                    for r in range(rows):
                        acc[r] += src[r] * wi
                bo = b[o]
                if code == 1:
                    for r in range(rows):
                        acc[r] = tanh32(acc[r] + bo)
                elif code == 2:
                    for r in range(rows):
                        v = acc[r] + bo
                        acc[r] = v if v > np.float32(0.0) else np.float32(0.0)
                else:
                    for r in range(rows):
                        acc[r] += bo
            cur = nxt
            n_in = n_out
        for r in range(rows):
            for o in range(n_in):
                out[g, r, o] = cur[o, r]
    return out


def flat_parameters(weights: Sequence[np.ndarray], biases: Sequence[np.ndarray]) -> np.ndarray:
    """[W0, b0, W1, b1, ...] as one float32 vector [P] (the layout of options.mlp.unflatten)."""
    parts = []
    for w, b in zip(weights, biases):
        parts += [np.asarray(w, dtype=np.float32).reshape(-1), np.asarray(b, dtype=np.float32).reshape(-1)]
    return np.concatenate(parts)


def mlp_forward(
    x: np.ndarray,
    params: np.ndarray,
    layer_sizes: np.ndarray,
    activation: str = "tanh",
    output_activation: str = "tanh",
    input_indices: np.ndarray | None = None,
) -> np.ndarray:
    """G MLPs `out_act(... act(x[..., input_indices] @ W0 + b0) ... @ WL + bL)`, row by row in a fixed order.

    Args:
        x: observations [G, R, D] (group g's rows go through net g), converted to float32.
        params: float32 [G, P], each net's parameters laid out [W0, b0, W1, b1, ...] (row-major).
        layer_sizes: int64 [L + 1], the layers' widths; layer_sizes[0] inputs are read.
        activation: the hidden layers' activation, a key of ACTIVATION_CODES.
        output_activation: the last layer's.
        input_indices: int64 [layer_sizes[0]], the observation entries the first layer reads
            (None: the first layer_sizes[0] entries).

    Returns:
        float32 outputs [G, R, layer_sizes[-1]]; row r's values are a function of x[g, r] and
        net g's parameters alone.
    """
    for name in (activation, output_activation):
        if name not in ACTIVATION_CODES:
            raise ValueError(f"activation={name!r}: must be one of {sorted(ACTIVATION_CODES)}")
    x = np.asarray(x, dtype=np.float32)
    if x.ndim != 3 or params.ndim != 2 or params.shape[0] != x.shape[0]:
        raise ValueError(f"mlp_forward: observations {x.shape} need [G, R, D] and params [G, P], got {params.shape}")
    indices = np.arange(int(layer_sizes[0]), dtype=np.int64) if input_indices is None else input_indices
    return mlp_forward_kernel(
        np.ascontiguousarray(x),
        indices,
        np.ascontiguousarray(params, dtype=np.float32),
        np.asarray(layer_sizes, dtype=np.int64),
        ACTIVATION_CODES[activation],
        ACTIVATION_CODES[output_activation],
    )
