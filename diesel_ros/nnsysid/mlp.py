"""The one-hidden-layer perceptron used by every sub-model, in normalised units.

A network maps a regressor ``x`` (n values) to ``y = w2[:H] . tanh(W1[:, :n] x + W1[:, n]) + w2[H]``
(tanh hidden units, linear output, as in the paper and NNSYSID). Parameters travel as one
flat vector ``theta = [W1.ravel(), w2]`` because Levenberg-Marquardt works on a vector;
:func:`unpack` gives views, never copies. Everything here is vectorised over time: the
only sequential code of the output-error model lives in :mod:`.nnoe`.
"""

from __future__ import annotations

import numpy as np


def n_params(n_inputs: int, hidden: int) -> int:
    """Number of weights and biases: ``H (n + 1) + H + 1``."""
    return hidden * (n_inputs + 1) + hidden + 1


def unpack(theta: np.ndarray, n_inputs: int, hidden: int) -> tuple[np.ndarray, np.ndarray]:
    """Views ``W1`` (H x (n+1), bias last) and ``w2`` (H+1, bias last) into ``theta``."""
    split = hidden * (n_inputs + 1)
    return theta[:split].reshape(hidden, n_inputs + 1), theta[split:]


def init_params(rng: np.random.Generator, n_inputs: int, hidden: int) -> np.ndarray:
    """Random starting weights, uniform in +-0.5 as NNSYSID draws them.

    With normalised regressors this keeps the tanh units out of saturation at the start.
    """
    return rng.uniform(-0.5, 0.5, size=n_params(n_inputs, hidden))


def hidden_activations(theta: np.ndarray, X: np.ndarray, hidden: int) -> np.ndarray:
    """``tanh(X W1[:, :n]^T + W1[:, n])`` for all rows of ``X`` (M x n) -> (M x H)."""
    W1, _ = unpack(theta, X.shape[1], hidden)
    Hh: np.ndarray = np.tanh(X @ W1[:, :-1].T + W1[:, -1])
    return Hh


def forward(theta: np.ndarray, X: np.ndarray, hidden: int) -> tuple[np.ndarray, np.ndarray]:
    """Network output for every row of ``X``; also returns the hidden activations."""
    Hh = hidden_activations(theta, X, hidden)
    _, w2 = unpack(theta, X.shape[1], hidden)
    return Hh @ w2[:-1] + w2[-1], Hh


def param_gradient_t(theta: np.ndarray, X: np.ndarray, Hh: np.ndarray) -> np.ndarray:
    """dF/dtheta for every row, returned transposed as a C-ordered (p x M) array.

    dF/dW1[j, k] = w2[j] (1 - h_j^2) x_k (x_n = 1 for the bias), dF/dw2[j] = h_j,
    dF/dw2[H] = 1. The transposed layout is the Fortran-ordered (M x p) matrix LAPACK's
    banded solver wants, so the sensitivity solve needs no copy.
    """
    M, n = X.shape
    hidden = Hh.shape[1]
    _, w2 = unpack(theta, n, hidden)
    delta = (1.0 - Hh * Hh) * w2[:-1]  # (M x H): dF/da_j
    out = np.empty((n_params(n, hidden), M))
    split = hidden * (n + 1)
    block = out[:split].reshape(hidden, n + 1, M)
    np.multiply(delta.T[:, None, :], X.T[None, :, :], out=block[:, :n, :])
    block[:, n, :] = delta.T
    out[split : split + hidden] = Hh.T
    out[-1] = 1.0
    return out


def input_gradient(theta: np.ndarray, Hh: np.ndarray, n_inputs: int) -> np.ndarray:
    """dF/dx for every row: ``(w2 (1 - h^2)) W1[:, :n]`` -> (M x n)."""
    W1, w2 = unpack(theta, n_inputs, Hh.shape[1])
    grad: np.ndarray = ((1.0 - Hh * Hh) * w2[:-1]) @ W1[:, :-1]
    return grad
