"""An SB3 MLP (Linear layers, each hidden one followed by tanh or ReLU, then a linear head) as one flat
float32 array, and its forward pass as a compiled loop.

The layout (:func:`pack`): for each layer in order, its weight transposed, ``W^T`` [in, out]
(row-major), then its bias [out]. ``dims`` [n_layers + 1] holds the widths, the input's
first. Transposed, so that a layer's loop runs over its outputs innermost::

    for k in inputs:            # the sum's terms, in order
        for j in outputs:       # independent: vectorizes, and the bits stay the same
            y[j] += x[k] * W^T[k, j]
    y[j] = y[j] + b[j]; y[j] = act(y[j])

Every output's sum is accumulated in float32 over k = 0, 1, ... in that order whatever the
vector width (the rules of :mod:`slimebot.agents.kernels`); torch's ``addmm`` sums in an
order MKL picks, so the two agree to float32 rounding, not bit for bit.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

from slimebot.agents.kernels.numerics import tanh_rows
from slimebot.envs.jit import compiled

TANH, RELU = 0, 1
#: The hidden layers' activations the kernels compute, by torch class.
ACTIVATION_CODES: dict[type, int] = {nn.Tanh: TANH, nn.ReLU: RELU}


def linear_layers(hidden: nn.Module, head: nn.Module) -> list[nn.Linear]:
    """The Linear layers of one SB3 network (``mlp_extractor.policy_net`` or ``value_net``) and its head."""
    if not isinstance(head, nn.Linear):
        raise ValueError(f"the compiled learner needs a Linear head, got {type(head).__name__}")
    return [m for m in hidden.children() if isinstance(m, nn.Linear)] + [head]


def activation_code(hidden: nn.Module) -> int:
    """The one activation of the hidden layers' (all alike, as SB3's MlpExtractor builds them)."""
    kinds = {type(m) for m in hidden.children() if not isinstance(m, nn.Linear)}
    if len(kinds) > 1 or not kinds <= set(ACTIVATION_CODES):
        raise ValueError(f"the compiled learner runs tanh or ReLU MLPs, got {sorted(k.__name__ for k in kinds)}")
    return ACTIVATION_CODES[kinds.pop()] if kinds else TANH


def dims_of(layers: Sequence[nn.Linear]) -> np.ndarray:
    return np.array([layers[0].in_features] + [m.out_features for m in layers], dtype=np.int64)


def size_of(dims: np.ndarray) -> int:
    """The flat array's length for layers of widths ``dims``."""
    return int(sum(dims[i] * dims[i + 1] + dims[i + 1] for i in range(len(dims) - 1)))


@torch.no_grad()
def pack(layers: Sequence[nn.Linear], out: np.ndarray | None = None) -> np.ndarray:
    """The layers' parameters in the kernels' layout (a new array, or written into ``out``)."""
    dims = dims_of(layers)
    flat = np.empty(size_of(dims), dtype=np.float32) if out is None else out
    at = 0
    for m in layers:
        n_in, n_out = m.in_features, m.out_features
        flat[at:at + n_in * n_out] = m.weight.detach().numpy().T.ravel()
        at += n_in * n_out
        flat[at:at + n_out] = m.bias.detach().numpy()
        at += n_out
    return flat


@torch.no_grad()
def unpack(flat: np.ndarray, layers: Sequence[nn.Linear]) -> None:
    """Write a flat array back into the layers' parameters (the inverse of :func:`pack`)."""
    at = 0
    for m in layers:
        n_in, n_out = m.in_features, m.out_features
        m.weight.copy_(torch.from_numpy(flat[at:at + n_in * n_out].reshape(n_in, n_out).T.copy()))
        at += n_in * n_out
        m.bias.copy_(torch.from_numpy(flat[at:at + n_out].copy()))
        at += n_out


@compiled
def matmul(x, w, y, rows, n_in, n_out):
    """y[i, :n_out] = x[i, :n_in] @ w for the first ``rows`` rows, w [n_in, n_out] row-major:
    each output summed over k = 0, 1, ... in order. x and y may be wider than the product (the
    rows of a buffer sized for the widest layer): only their first n_in and n_out columns are
    read and written. The one matrix product of the kernels: the forward passes here, and the
    update's gradients (:mod:`~slimebot.agents.kernels.update`).

    Four rows share each pass over w (one load of w's row serves four products), which
    changes no sum's order, so no bit either. Arrays are indexed by loop counters only, never
    by a computed flat offset, which numba would check for a negative index and LLVM then
    not vectorize."""
    for i in range(rows):
        for j in range(n_out):
            y[i, j] = np.float32(0.0)
    i = 0
    while i + 4 <= rows:
        for k in range(n_in):
            x0, x1, x2, x3 = x[i, k], x[i + 1, k], x[i + 2, k], x[i + 3, k]
            for j in range(n_out):
                wj = w[k, j]
                y[i, j] += x0 * wj
                y[i + 1, j] += x1 * wj
                y[i + 2, j] += x2 * wj
                y[i + 3, j] += x3 * wj
        i += 4
    for i in range(i, rows):
        for k in range(n_in):
            xk = x[i, k]
            for j in range(n_out):
                y[i, j] += xk * w[k, j]


@compiled
def dense(x, params, at, n_in, n_out, act, y, rows):
    """y[:rows, :n_out] = act(x[:rows, :n_in] @ W + b), W^T and b read from ``params`` at
    ``at``; ``act`` < 0 for none (the head). Returns where the next layer's parameters start."""
    matmul(x, params[at:at + n_in * n_out].reshape((n_in, n_out)), y, rows, n_in, n_out)
    b = params[at + n_in * n_out:at + n_in * n_out + n_out]
    for i in range(rows):
        for j in range(n_out):
            y[i, j] = y[i, j] + b[j]
    if act == TANH:
        tanh_rows(y, rows, n_out)
    elif act == RELU:
        for i in range(rows):
            for j in range(n_out):
                y[i, j] = y[i, j] if y[i, j] > np.float32(0.0) else np.float32(0.0)
    return at + n_in * n_out + n_out


@compiled
def forward(x, params, dims, act, hidden, out):
    """The network's output [B, dims[-1]] into ``out`` from inputs x [B, dims[0]].

    ``hidden`` [n_layers - 1, >= B, >= the widest hidden layer] receives each hidden layer's
    output (after its activation) in its first columns: the update's gradient reads them."""
    n_layers = dims.shape[0] - 1
    b = x.shape[0]
    at = 0
    h = x
    for layer in range(n_layers - 1):
        y = hidden[layer, :b]
        at = dense(h, params, at, dims[layer], dims[layer + 1], act, y, b)
        h = y
    dense(h, params, at, dims[n_layers - 1], dims[n_layers], -1, out, b)
